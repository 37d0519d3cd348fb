"""What the delegate hands the core: flat arrays and small records.

These dataclasses mirror renderer/core/README.md field for field; `CoreSink` turns them
into `renderer._core` objects, `RecordingSink` keeps them for tests and tools. The
delegate never imports the core itself, so every adapter can be tested without it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class MeshData:
    """A triangulated mesh in object space (renderer/core/README.md, `add_mesh`)."""

    points: np.ndarray  # float32 (N, 3)
    triangles: np.ndarray  # uint32 (T, 3), counter-clockwise seen from the front
    material_ids: np.ndarray  # uint32 (T,)
    normals: np.ndarray | None = None  # float32 (T, 3, 3) per corner
    uvs: np.ndarray | None = None  # float32 (T, 3, 2) per corner
    colors: np.ndarray | None = None  # float32 (T, 3, 3) per-corner displayColor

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
        from renderer._usd import Gf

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


class SceneSink(Protocol):
    """What the delegate calls; `renderer._core.Scene`'s interface in dataclass form."""

    def add_mesh(self, mesh: MeshData) -> int: ...
    def set_mesh_points(self, geometry: int, points: np.ndarray, normals: np.ndarray | None) -> None: ...
    def add_material(self, material: MaterialDesc) -> int: ...
    def add_instance(self, geometry: int, xform: np.ndarray, prim_id: int, instance_id: int,
                     double_sided: bool, left_handed: bool) -> int: ...
    def set_instance_transform(self, instance: int, xform: np.ndarray) -> None: ...
    def add_light(self, light: LightDesc) -> int: ...
    def set_light(self, light_id: int, light: LightDesc) -> None: ...
    def set_camera(self, camera: CameraDesc) -> None: ...
    def commit(self) -> None: ...


@dataclass
class InstanceRecord:
    geometry: int
    xform: np.ndarray
    prim_id: int
    instance_id: int
    double_sided: bool
    left_handed: bool


@dataclass
class RecordingSink:
    """A SceneSink that keeps everything it is given, and counts the updates: the
    delegate's tests check change tracking against it."""

    meshes: list[MeshData] = field(default_factory=list)
    materials: list[MaterialDesc] = field(default_factory=list)
    instances: list[InstanceRecord] = field(default_factory=list)
    lights: list[LightDesc] = field(default_factory=list)
    camera: CameraDesc | None = None
    commits: int = 0
    calls: list[tuple[str, int]] = field(default_factory=list)

    def add_mesh(self, mesh: MeshData) -> int:
        self.meshes.append(mesh)
        self.calls.append(("add_mesh", len(self.meshes) - 1))
        return len(self.meshes) - 1

    def set_mesh_points(self, geometry, points, normals=None) -> None:
        mesh = self.meshes[geometry]
        mesh.points = points
        if normals is not None:
            mesh.normals = normals
        self.calls.append(("set_mesh_points", geometry))

    def add_material(self, material: MaterialDesc) -> int:
        self.materials.append(material)
        return len(self.materials) - 1

    def add_instance(self, geometry, xform, prim_id, instance_id, double_sided=True,
                     left_handed=False) -> int:
        self.instances.append(InstanceRecord(geometry, np.array(xform), prim_id, instance_id,
                                             double_sided, left_handed))
        self.calls.append(("add_instance", len(self.instances) - 1))
        return len(self.instances) - 1

    def set_instance_transform(self, instance, xform) -> None:
        self.instances[instance].xform = np.array(xform)
        self.calls.append(("set_instance_transform", instance))

    def add_light(self, light: LightDesc) -> int:
        self.lights.append(light)
        self.calls.append(("add_light", len(self.lights) - 1))
        return len(self.lights) - 1

    def set_light(self, light_id, light) -> None:
        self.lights[light_id] = light
        self.calls.append(("set_light", light_id))

    def set_camera(self, camera: CameraDesc) -> None:
        self.camera = camera

    def commit(self) -> None:
        self.commits += 1

    def updates(self) -> list[tuple[str, int]]:
        """Calls other than the initial adds."""
        return [c for c in self.calls if c[0].startswith("set_")]
