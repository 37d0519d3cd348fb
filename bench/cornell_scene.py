"""The benchmark Cornell box as plain arrays, written out as a USD stage for Tessera and
as PLY meshes plus a scene dictionary for Mitsuba 3: one description, two renderers.

Materials are pure Lambertian on both sides (UsdPreviewSurface in the specular workflow
with a black specularColor has no specular lobe in Tessera; Mitsuba's `diffuse`), the
light is a one-sided emissive quad, the pixel filter a box on both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.common import look_at_matrix, mitsuba_sensor, write_usd_camera_and_settings

WHITE = (0.725, 0.71, 0.68)
RED = (0.63, 0.065, 0.05)
GREEN = (0.14, 0.45, 0.091)
LIGHT_RADIANCE = (17.0, 12.0, 4.0)
CAMERA_ORIGIN = (0.0, 1.0, 3.9)
CAMERA_TARGET = (0.0, 1.0, 0.0)
FOV_DEGREES = 39.3  # horizontal


@dataclass
class Shape:
    name: str
    points: np.ndarray  # (N, 3) float32
    triangles: np.ndarray  # (T, 3) int32, counter-clockwise seen from the front
    albedo: tuple[float, float, float] = WHITE
    emission: tuple[float, float, float] | None = None


def _quad(corners) -> tuple[np.ndarray, np.ndarray]:
    return np.array(corners, np.float32), np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def _box(center, size, angle_deg) -> tuple[np.ndarray, np.ndarray]:
    sx, sy, sz = (s / 2 for s in size)
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    corners = []
    for x, y, z in [(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1),
                    (-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)]:
        px, pz = x * sx, z * sz
        corners.append((center[0] + c * px + s * pz, center[1] + y * sy, center[2] - s * px + c * pz))
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (3, 7, 6, 2), (0, 4, 7, 3), (1, 2, 6, 5)]
    tris = []
    for a, b, cc, d in faces:
        tris += [(a, b, cc), (a, cc, d)]
    return np.array(corners, np.float32), np.array(tris, np.int32)


def cornell_box() -> list[Shape]:
    shapes = [
        Shape("floor", *_quad([(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)])),
        Shape("ceiling", *_quad([(-1, 2, 1), (-1, 2, -1), (1, 2, -1), (1, 2, 1)])),
        Shape("back", *_quad([(-1, 0, -1), (1, 0, -1), (1, 2, -1), (-1, 2, -1)])),
        Shape("left", *_quad([(-1, 0, 1), (-1, 0, -1), (-1, 2, -1), (-1, 2, 1)]), albedo=RED),
        Shape("right", *_quad([(1, 0, -1), (1, 0, 1), (1, 2, 1), (1, 2, -1)]), albedo=GREEN),
        Shape("short_block", *_box((0.33, 0.3, 0.37), (0.6, 0.6, 0.6), -17)),
        Shape("tall_block", *_box((-0.33, 0.6, -0.28), (0.6, 1.2, 0.6), 17)),
        Shape("light", *_quad([(-0.24, 1.98, -0.22), (0.24, 1.98, -0.22), (0.24, 1.98, 0.22), (-0.24, 1.98, 0.22)]),
              albedo=(0.0, 0.0, 0.0), emission=LIGHT_RADIANCE),
    ]
    return shapes


def _camera_matrix() -> np.ndarray:
    """USD camera-to-world (row vectors) looking from CAMERA_ORIGIN at CAMERA_TARGET."""
    return look_at_matrix(CAMERA_ORIGIN, CAMERA_TARGET)


@dataclass
class RenderConfig:
    width: int = 128
    height: int = 128
    samples: int = 64
    max_depth: int = 8  # Tessera bounces; Mitsuba's max_depth is this + 1
    seed: int = 0
    extra: dict = field(default_factory=dict)


def write_usd(path: Path, shapes: list[Shape], config: RenderConfig) -> Path:
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    for shape in shapes:
        mesh = UsdGeom.Mesh.Define(stage, f"/World/{shape.name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(shape.points))
        mesh.CreateFaceVertexCountsAttr([3] * len(shape.triangles))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(shape.triangles.reshape(-1)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mat = UsdShade.Material.Define(stage, f"/World/Looks/{shape.name}")
        shader = UsdShade.Shader.Define(stage, f"/World/Looks/{shape.name}/Surface")
        shader.CreateIdAttr("UsdPreviewSurface")
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*shape.albedo))
        shader.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
        shader.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0, 0, 0))
        if shape.emission:
            shader.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*shape.emission))
        mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    write_usd_camera_and_settings(stage, _camera_matrix(), FOV_DEGREES, config)
    return path


def _write_ply(path: Path, shape: Shape) -> None:
    lines = ["ply", "format ascii 1.0", f"element vertex {len(shape.points)}",
             "property float x", "property float y", "property float z",
             f"element face {len(shape.triangles)}", "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(f"{v:.7g}" for v in p) for p in shape.points]
    lines += ["3 " + " ".join(str(int(i)) for i in t) for t in shape.triangles]
    path.write_text("\n".join(lines) + "\n")


def mitsuba_scene_dict(folder: Path, shapes: list[Shape], config: RenderConfig, sampler: str = "independent") -> dict:

    scene: dict = {"type": "scene"}
    scene["integrator"] = {"type": "path", "max_depth": config.max_depth + 1, "rr_depth": 3}
    scene["sensor"] = mitsuba_sensor(CAMERA_ORIGIN, CAMERA_TARGET, FOV_DEGREES, config, sampler)
    for shape in shapes:
        ply = folder / f"{shape.name}.ply"
        _write_ply(ply, shape)
        # face_normals: Mitsuba would otherwise smooth the boxes with averaged vertex normals.
        entry = {"type": "ply", "filename": str(ply), "face_normals": True,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": shape.albedo}}}
        if shape.emission:
            entry["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": shape.emission}}
        scene[shape.name] = entry
    return scene
