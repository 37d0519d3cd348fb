"""What the delegate hands the core: flat arrays and small records.

These dataclasses mirror renderer/core/README.md field for field; the scene sink
(renderer/delegate/sink.py) takes them, and `CoreSink` turns them into `renderer._core`
objects. The adapters never import the core themselves, so each can be tested without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tessera.renderer._usd import Gf


@dataclass
class MeshData:
    """A triangulated mesh in object space (renderer/core/README.md, `add_mesh`)."""

    points: np.ndarray  # float32 (N, 3)
    triangles: np.ndarray  # uint32 (T, 3), counter-clockwise seen from the front
    material_ids: np.ndarray  # uint32 (T,)
    normals: np.ndarray | None = None  # float32 (T, 3, 3) per corner
    uvs: np.ndarray | None = None  # float32 (T, 3, 2) per corner
    colors: np.ndarray | None = None  # float32 (T, 3, 3) per-corner displayColor
    # The primvars the mesh's shading programs read: name -> float32 (T, 3, k), k = 1..4.
    primvars: dict[str, np.ndarray] | None = None
    # Per-corner tangent (xyz) and handedness (w = +-1) for materials that bind `normal`.
    tangents: np.ndarray | None = None  # float32 (T, 3, 4)

    def bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        if len(self.points) == 0:
            return None
        return self.points.min(axis=0), self.points.max(axis=0)


@dataclass
class MaterialDesc:
    """UsdPreviewSurface inputs as constants, in the rendering color space. Defaults are
    the UsdPreviewSurface specification's."""

    diffuse_color: tuple[float, float, float] = (0.18, 0.18, 0.18)
    emissive_color: tuple[float, float, float] = (0.0, 0.0, 0.0)
    use_specular_workflow: bool = False
    specular_color: tuple[float, float, float] = (0.0, 0.0, 0.0)
    metallic: float = 0.0
    roughness: float = 0.5
    clearcoat: float = 0.0
    clearcoat_roughness: float = 0.01
    opacity: float = 1.0
    opacity_threshold: float = 0.0
    ior: float = 1.5
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    use_vertex_color: bool = False


LIGHT_KINDS = ("distant", "sphere", "rect", "disk", "cylinder", "dome")


@dataclass
class LightDesc:
    """A UsdLux light (renderer/core/README.md, `Light`)."""

    kind: str  # one of LIGHT_KINDS
    xform: np.ndarray  # float64 (4, 4), light to world, USD row-vector layout
    radiance: tuple[float, float, float]  # color x intensity x 2^exposure x temperature
    normalize: bool = False
    radius: float = 0.5
    width: float = 1.0
    height: float = 1.0
    length: float = 1.0
    angle: float = 0.53
    treat_as_point: bool = False
    diffuse: float = 1.0
    specular: float = 1.0
    camera_visible: bool = False
    prim_id: int = 0
    # inputs:texture:file, float32 (H, W, 3) in the rendering space (a dome's lat-long),
    # or None; shared, never modified (renderer/delegate/light_textures.py)
    texture: np.ndarray | None = None


@dataclass
class CameraDesc:
    """A camera (renderer/core/README.md, `Camera`): lens fields in USD's units (tenths
    of a scene unit), apertures already conformed to the image's aspect ratio."""

    xform: np.ndarray  # float64 (4, 4), camera to world
    projection: str = "perspective"
    focal_length: float = 50.0
    horizontal_aperture: float = 20.955
    vertical_aperture: float = 15.2908
    horizontal_aperture_offset: float = 0.0
    vertical_aperture_offset: float = 0.0
    near: float = 1.0
    far: float = 1_000_000.0
    f_stop: float = 0.0
    focus_distance: float = 0.0
    path: str | None = None  # the USD camera prim; None for the default camera

    def world_to_camera(self) -> np.ndarray:
        return np.linalg.inv(self.xform)

    def gf_camera(self):
        """The same camera as a Gf.Camera (for its frustum and projection matrix)."""
        projection = (Gf.Camera.Orthographic if self.projection == "orthographic"
                      else Gf.Camera.Perspective)
        return Gf.Camera(
            Gf.Matrix4d(self.xform.tolist()), projection,
            self.horizontal_aperture, self.vertical_aperture,
            self.horizontal_aperture_offset, self.vertical_aperture_offset,
            self.focal_length, Gf.Range1f(self.near, self.far),
        )

    def projection_matrix(self) -> np.ndarray:
        """Camera space to clip space (row vectors, OpenGL clip cube [-1, 1]) as
        Gf.Frustum computes it."""
        return np.array(self.gf_camera().frustum.ComputeProjectionMatrix())


@dataclass
class VolumeShaderDesc:
    """`_core.VolumeShader` (renderer/core/README.md, Volumes) field for field; colors in
    the rendering space."""

    density: float = 1.0
    scattering: tuple[float, float, float] = (1.0, 1.0, 1.0)
    absorption: tuple[float, float, float] = (0.0, 0.0, 0.0)
    emission: tuple[float, float, float] = (0.0, 0.0, 0.0)
    blackbody: float = 0.0
    temperature_scale: float = 1.0
    anisotropy: float = 0.0


@dataclass
class VolumeDesc:
    """One `scene.add_volume` call. Grids are the handles `sink.load_grid` returned
    (renderer/delegate/sink.py, VolumeGrid)."""

    shader: VolumeShaderDesc
    xform: np.ndarray  # float64 (4, 4) volume to world, USD layout
    density: Any = None
    temperature: Any = None
    emission: Any = None
    color: Any = None
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    prim_id: int = -1
