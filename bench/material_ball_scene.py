"""The material-ball benchmark scene (issue 17), described once and written three ways: a
USD stage for Tessera (UsdShade shaders with `info:id = ND_open_pbr_surface_surfaceshader`
in the `mtlx` render context, a UsdLux RectLight and a constant DomeLight), a scene
dictionary for Mitsuba 3 (`principled`, a `rectangle` area emitter, a `constant` emitter)
and a JSON description bench/cycles_peer.py builds in Blender (Principled BSDF, an emissive
quad, a world colour).

What it holds: three balls on a grey ground, lit by a large RectLight up and to the left
of the camera (out of frame, seen in the balls' reflections) and a dim bluish sky:
- "coated": red dielectric under a clear coat (coat_weight 1, coat_roughness 0.1,
  coat_ior 1.5) over a rougher base specular (specular_roughness 0.5);
- "metal": plain gold metal (base_metalness 1, specular_roughness 0.3, specular_color
  white, so no F82 tint: Mitsuba's principled metal is Schlick from base_color alone, so
  only Cycles could match a tint);
- "glass": smooth solid glass (transmission_weight 1, specular_ior 1.5, roughness 0);
- "ground": grey dielectric, specular_roughness 0.6.
Geometry is one set of triangle meshes (UV spheres, a quad) given to all three.

How each parameter is matched (OpenPBR 1.1 -> Mitsuba `principled` -> Cycles Principled):
- base_color, base_weight 1 -> base_color -> Base Color. Diffuse: OpenPBR's EON with
  base_diffuse_roughness 0 is Lambert; Cycles' Diffuse Roughness 0 is Lambert; Mitsuba's
  is Disney's diffuse (retro-reflection and the (1 - F/2) grazing terms: not Lambert).
- specular_weight 1, specular_ior 1.5 (F0 0.04) -> `specular` 0.5 (F0 = 0.08 x 0.5, eta
  1.5) or `eta` 1.5 for the glass -> IOR 1.5, Specular IOR Level 0.5. specular_color white
  -> spec_tint 0 -> Specular Tint white.
- specular_roughness r -> roughness r -> Roughness r: all three GGX with alpha = r^2.
  Cycles' distribution is set to single-scattering GGX (its default, multiscatter GGX,
  adds the energy the other two lose between microfacets).
- base_metalness 1 -> metallic 1 -> Metallic 1: Schlick from base_color in all three
  (OpenPBR's and Cycles' F82-tint models reduce to Schlick with a white tint).
- coat_weight 1, coat_roughness rc, coat_ior 1.5 -> `clearcoat` 4, `clearcoat_gloss` g
  -> Coat Weight 1, Coat Roughness rc, Coat IOR 1.5, Coat Tint white. Mitsuba's clearcoat
  is Disney's: a GTR1 lobe with alpha = lerp(0.1, 0.001, g), Schlick F0 0.04 scaled by
  0.25 x clearcoat, added on top without taking energy from the base. clearcoat 4 undoes
  the 0.25 (F0 0.04, as a coat of IOR 1.5) and g is chosen so GTR1's alpha is the coat's
  GGX alpha rc^2; the lobe shapes still differ (GTR1 has longer tails) and the base is not
  dimmed by the coat. coat_darkening is 0 on Tessera's side: neither peer models the
  darkening of the base by light trapped under the coat.
- transmission_weight 1 (transmission_color white) -> spec_trans 1, eta 1.5 (Mitsuba's
  transmission is tinted by sqrt(base_color): base white; its GGX alpha is clamped to
  0.001, so its "smooth" glass is very slightly rough) -> Transmission Weight 1,
  Base Color white. All three: exact dielectric Fresnel, radiance scaled by 1/eta^2 on
  refraction.
- RectLight (width x height, intensity x color = radiance, normalize off, emitting along
  its -Z) -> `rectangle` with an `area` emitter of that radiance (one-sided) -> a quad with
  an Emission shader of that strength, invisible to the camera (Cycles' mesh lights emit
  from both faces; the back one faces the empty sky).
- DomeLight without a texture (radiance intensity x color, visible as the background) ->
  `constant` emitter -> the world's Background colour.
The means differ where the models do (Mitsuba's diffuse and clearcoat above, Tessera's
albedo-scaled layering against Cycles' and Mitsuba's), so each renderer's error is
measured against its own reference and the mean radiances are printed beside each other,
per material region (the pixels whose primary ray meets that object first, computed from
the geometry here).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.common import look_at_matrix, mitsuba_sensor, write_usd_camera_and_settings
from bench.textured_scene import _plane, _sphere

CAMERA_ORIGIN = (0.0, 1.45, 4.6)
CAMERA_TARGET = (0.0, 0.5, 0.0)
FOV_DEGREES = 45.0  # horizontal
BALL_RADIUS = 0.55
RECT_CENTER = (-2.2, 3.6, 2.4)
RECT_TARGET = (0.0, 0.4, 0.0)
RECT_SIZE = (2.4, 1.6)  # width along the light's X, height along its Y
RECT_RADIANCE = (14.0, 13.0, 11.5)
SKY_RADIANCE = (0.16, 0.2, 0.28)
GROUND_SIZE = 14.0


@dataclass
class Ball:
    name: str
    center: tuple[float, float, float]
    openpbr: dict  # OpenPBR inputs authored on the USD shader (the rest are defaults)
    mitsuba: dict  # the `principled` parameters matching them
    cycles: dict  # cycles_peer's material description
    points: np.ndarray = field(default=None, repr=False)
    normals: np.ndarray = field(default=None, repr=False)
    uvs: np.ndarray = field(default=None, repr=False)
    triangles: np.ndarray = field(default=None, repr=False)


def _gtr1_gloss(coat_roughness: float) -> float:
    """Mitsuba's clearcoat_gloss g whose GTR1 alpha, lerp(0.1, 0.001, g), is the coat's
    GGX alpha coat_roughness^2."""
    return min(1.0, max(0.0, (0.1 - coat_roughness**2) / (0.1 - 0.001)))


def material_ball_scene() -> list[Ball]:
    coat_roughness = 0.1
    red, gold, grey = (0.7, 0.07, 0.05), (1.0, 0.766, 0.336), (0.45, 0.45, 0.45)
    balls = [
        Ball("coated", (-1.3, BALL_RADIUS, 0.0),
             {"base_color": red, "specular_roughness": 0.5, "coat_weight": 1.0,
              "coat_roughness": coat_roughness, "coat_ior": 1.5, "coat_darkening": 0.0},
             {"base_color": red, "roughness": 0.5, "specular": 0.5, "clearcoat": 4.0,
              "clearcoat_gloss": _gtr1_gloss(coat_roughness)},
             {"base_color": red, "roughness": 0.5, "coat_weight": 1.0, "coat_roughness": coat_roughness,
              "coat_ior": 1.5}),
        Ball("metal", (0.0, BALL_RADIUS, -0.35),
             {"base_color": gold, "base_metalness": 1.0, "specular_roughness": 0.3},
             {"base_color": gold, "roughness": 0.3, "metallic": 1.0, "specular": 0.5},
             {"base_color": gold, "roughness": 0.3, "metallic": 1.0}),
        Ball("glass", (1.3, BALL_RADIUS, 0.0),
             {"base_color": (1.0, 1.0, 1.0), "transmission_weight": 1.0, "specular_roughness": 0.0,
              "specular_ior": 1.5},
             {"base_color": (1.0, 1.0, 1.0), "roughness": 0.0, "spec_trans": 1.0, "eta": 1.5},
             {"base_color": (1.0, 1.0, 1.0), "roughness": 0.0, "transmission": 1.0}),
    ]
    for b in balls:
        b.points, b.normals, b.uvs, b.triangles = _sphere(b.center, BALL_RADIUS, rings=64, segments=128)
    ground = Ball("ground", (0.0, 0.0, 0.0),
                  {"base_color": grey, "specular_roughness": 0.6},
                  {"base_color": grey, "roughness": 0.6, "specular": 0.5},
                  {"base_color": grey, "roughness": 0.6})
    ground.points, ground.normals, ground.uvs, ground.triangles = _plane(GROUND_SIZE, 1.0)
    return [ground, *balls]


@dataclass
class RenderConfig:
    width: int = 192
    height: int = 128
    samples: int = 64
    max_depth: int = 8  # Tessera bounces; Mitsuba's max_depth is this + 1
    seed: int = 0


def camera_matrix() -> np.ndarray:
    return look_at_matrix(CAMERA_ORIGIN, CAMERA_TARGET)


def rect_light_matrix() -> np.ndarray:
    """The RectLight's local-to-world (USD row vectors): its -Z faces RECT_TARGET."""
    return look_at_matrix(RECT_CENTER, RECT_TARGET)


def rect_corners() -> np.ndarray:
    """The light's four corners in world space, counter-clockwise seen from the lit side."""
    w, h = RECT_SIZE[0] / 2, RECT_SIZE[1] / 2
    local = np.array([(-w, -h, 0, 1), (-w, h, 0, 1), (w, h, 0, 1), (w, -h, 0, 1)], float)
    return (local @ rect_light_matrix())[:, :3]


def write_usd(path: Path, objects: list[Ball], config: RenderConfig) -> Path:
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    for b in objects:
        mesh = UsdGeom.Mesh.Define(stage, f"/World/{b.name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(b.points))
        mesh.CreateFaceVertexCountsAttr([3] * len(b.triangles))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(b.triangles.reshape(-1)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(b.normals))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        look = f"/World/Looks/{b.name}"
        material = UsdShade.Material.Define(stage, look)
        shader = UsdShade.Shader.Define(stage, f"{look}/OpenPBR")
        shader.CreateIdAttr("ND_open_pbr_surface_surfaceshader")
        for name, value in b.openpbr.items():
            if isinstance(value, tuple):
                shader.CreateInput(name, Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*value))
            else:
                shader.CreateInput(name, Sdf.ValueTypeNames.Float).Set(float(value))
        out = shader.CreateOutput("out", Sdf.ValueTypeNames.Token)
        material.CreateSurfaceOutput("mtlx").ConnectToSource(out)
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    rect = UsdLux.RectLight.Define(stage, "/World/Key")
    rect.CreateWidthAttr(RECT_SIZE[0])
    rect.CreateHeightAttr(RECT_SIZE[1])
    _set_radiance(rect, RECT_RADIANCE)
    rect.AddTransformOp().Set(Gf.Matrix4d(*rect_light_matrix().reshape(-1).tolist()))
    sky = UsdLux.DomeLight.Define(stage, "/World/Sky")
    _set_radiance(sky, SKY_RADIANCE)
    write_usd_camera_and_settings(stage, camera_matrix(), FOV_DEGREES, config)
    return path


def _set_radiance(light, rgb) -> None:
    from pxr import Gf

    peak = max(rgb)
    light.CreateIntensityAttr(peak)
    light.CreateColorAttr(Gf.Vec3f(*(c / peak for c in rgb)))


def _write_ply(path: Path, b: Ball) -> None:
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(b.points)}",
              *(f"property float {p}" for p in ("x", "y", "z", "nx", "ny", "nz")),
              f"element face {len(b.triangles)}", "property list uchar int vertex_indices", "end_header"]
    vertices = np.hstack([b.points, b.normals]).astype("<f4")
    faces = np.zeros(len(b.triangles), dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"], faces["i"] = 3, b.triangles
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode())
        f.write(vertices.tobytes())
        f.write(faces.tobytes())


def mitsuba_scene_dict(folder: Path, objects: list[Ball], config: RenderConfig) -> dict:
    import mitsuba as mi

    scene: dict = {"type": "scene"}
    scene["integrator"] = {"type": "path", "max_depth": config.max_depth + 1, "rr_depth": 3}
    scene["sensor"] = mitsuba_sensor(CAMERA_ORIGIN, CAMERA_TARGET, FOV_DEGREES, config)
    scene["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": SKY_RADIANCE}}
    for b in objects:
        ply = folder / f"{b.name}.ply"
        _write_ply(ply, b)
        params = dict(b.mitsuba)
        params["base_color"] = {"type": "rgb", "value": params["base_color"]}
        scene[b.name] = {"type": "ply", "filename": str(ply), "bsdf": {"type": "principled", **params}}
    # Mitsuba's rectangle is [-1, 1]^2 in its XY plane facing +Z; look_at turns +Z to the target.
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": (0, 0, 0)}}
    scene["key"] = {
        "type": "rectangle", "bsdf": black,
        "to_world": mi.ScalarTransform4f().look_at(origin=RECT_CENTER, target=RECT_TARGET, up=(0, 1, 0))
        @ mi.ScalarTransform4f().scale((RECT_SIZE[0] / 2, RECT_SIZE[1] / 2, 1)),
        "emitter": {"type": "area", "radiance": {"type": "rgb", "value": RECT_RADIANCE}}}
    return scene


def write_cycles_json(path: Path, folder: Path, objects: list[Ball], config: RenderConfig) -> Path:
    """What bench/cycles_peer.py needs, in USD's (Y-up) coordinates: it converts."""
    arrays, entries = {}, []
    for b in objects:
        for key in ("points", "normals", "uvs", "triangles"):
            arrays[f"{b.name}_{key}"] = getattr(b, key)
        entries.append({"name": b.name, "material": {"distribution": "GGX", **b.cycles}})
    corners = rect_corners().astype(np.float32)
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= np.linalg.norm(normal)
    arrays["key_points"] = corners
    arrays["key_normals"] = np.tile(normal.astype(np.float32), (4, 1))
    arrays["key_uvs"] = np.array([(0, 0), (0, 1), (1, 1), (1, 0)], np.float32)
    arrays["key_triangles"] = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    entries.append({"name": "key", "camera_visible": False, "material": {"emission": list(RECT_RADIANCE)}})
    np.savez(folder / "cycles_meshes.npz", **arrays)
    path.write_text(json.dumps({
        "meshes": entries, "arrays": str(folder / "cycles_meshes.npz"), "sky_color": list(SKY_RADIANCE),
        "camera_matrix": camera_matrix().tolist(), "fov_degrees": FOV_DEGREES,
        "width": config.width, "height": config.height, "max_depth": config.max_depth,
    }, indent=1))
    return path


def region_masks(objects: list[Ball], config: RenderConfig) -> dict[str, np.ndarray]:
    """Per object, the pixels (image rows top first) whose centre's camera ray meets it
    first: analytic spheres and the ground plane, the same camera as the renders."""
    w, h = config.width, config.height
    m = camera_matrix()
    tan_x = math.tan(math.radians(FOV_DEGREES) / 2)
    tan_y = tan_x * h / w
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    local = np.stack([(2 * xx / w - 1) * tan_x, (1 - 2 * yy / h) * tan_y, -np.ones_like(xx)], -1)
    d = local @ m[:3, :3]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = m[3, :3]
    hits = {}
    for b in objects:
        if b.name == "ground":
            t = np.where(d[..., 1] < 0, -o[1] / np.minimum(d[..., 1], -1e-9), np.inf)
            x, z = o[0] + t * d[..., 0], o[2] + t * d[..., 2]
            t = np.where((np.abs(x) < GROUND_SIZE / 2) & (np.abs(z) < GROUND_SIZE / 2), t, np.inf)
        else:
            oc = o - np.asarray(b.center)
            bq = (d * oc).sum(-1)
            disc = bq**2 - (oc @ oc - BALL_RADIUS**2)
            t = np.where(disc > 0, -bq - np.sqrt(np.maximum(disc, 0)), np.inf)
            t = np.where(t > 0, t, np.inf)
        hits[b.name] = t
    names = list(hits)
    stack = np.stack([hits[n] for n in names])
    nearest = np.argmin(stack, axis=0)
    covered = np.isfinite(stack.min(axis=0))
    masks = {n: (nearest == i) & covered for i, n in enumerate(names)}
    masks["sky"] = ~covered
    return masks
