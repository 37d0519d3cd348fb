"""The Cornell box written the way production stages are (issue 15): UsdLux lights instead
of an emissive quad, UsdPreviewSurface's default specular lobe, glossy metals. Each
variant is one description written as a USD stage for Tessera and as a scene dictionary
for Mitsuba 3, as bench/cornell_scene.py does for the Lambert box.

How the two are matched:
- RectLight (0.48 x 0.44, where the quad was, radiance 17 12 4, visible to the camera:
  `tessera:light:cameraVisible`) <-> Mitsuba `rectangle` with an `area` emitter.
- UsdPreviewSurface with nothing but diffuseColor authored (metallic workflow, roughness
  0.5, ior 1.5: GGX with Schlick F0 0.04 over a diffuse base) <-> Mitsuba `principled`
  with the same base colour, roughness 0.5 and `specular` 0.5 (its F0 = 0.08 specular =
  0.04). Mitsuba's principled diffuse is Disney's (retro-reflection at grazing angles)
  and its energy split is not Tessera's albedo-scaled coupling, so the means agree to a
  few percent, not exactly; the bench prints the ratio.
- Metals: metallic 1, roughness 0.3 (Schlick F0 = base colour on both) <-> `principled`
  metallic 1.
- SphereLight (radius 0.1, intensity as radiance, `normalize` off) <-> Mitsuba `sphere`
  with an `area` emitter; DistantLight with angle 0 (a delta light, irradiance =
  intensity) <-> Mitsuba `directional`.
- DomeLight with `inputs:texture:file` an HDR lat-long EXR (a sky with a small bright sun,
  written by write_sky; visible to the camera, as a dome is by default) <-> Mitsuba
  `envmap` of the same file: Mitsuba's u = atan2(x, -z) / 2 pi (mod 1), v = acos(y) / pi
  is UsdLux's (OpenEXR's) lat-long, so no turn is needed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.common import look_at_matrix, mitsuba_sensor, write_usd_camera_and_settings
from bench.cornell_scene import (
    CAMERA_ORIGIN,
    CAMERA_TARGET,
    FOV_DEGREES,
    LIGHT_RADIANCE,
    RenderConfig,
    Shape,
    _write_ply,
    cornell_box,
)

GOLD = (1.0, 0.766, 0.336)
COPPER = (0.955, 0.638, 0.538)
RECT_CENTER = (0.0, 1.98, 0.0)
RECT_SIZE = (0.48, 0.44)  # x, z
SPHERE_CENTER = (0.0, 1.55, 0.3)
SPHERE_RADIUS = 0.1
SPHERE_RADIANCE = (30.0, 24.0, 16.0)
DISTANT_DIRECTION = (-0.4, -1.0, -0.6)  # the direction light travels
DISTANT_IRRADIANCE = (3.0, 2.8, 2.4)
SKY_SIZE = (512, 256)
SUN_DIRECTION = (-0.55, 0.75, 0.35)  # towards the sun: in through the open ceiling and side
SUN_RADIANCE = (3000.0, 2700.0, 2200.0)


@dataclass(frozen=True)
class Variant:
    name: str
    light: str  # "quad" (emissive mesh), "rect", "sphere", "distant" or "dome" (a textured HDR sky)
    surface: str  # "lambert" (black specularColor) or "default" (nothing authored)
    metal_blocks: bool = False
    open_box: bool = False  # no ceiling and no front-facing walls: a distant light gets in


VARIANTS = {
    "lambert_quad": Variant("lambert_quad", "quad", "lambert"),
    "lambert_rect": Variant("lambert_rect", "rect", "lambert"),
    "default_quad": Variant("default_quad", "quad", "default"),
    "default_rect": Variant("default_rect", "rect", "default"),
    "metal_sphere": Variant("metal_sphere", "sphere", "default", metal_blocks=True),
    "metal_distant": Variant("metal_distant", "distant", "default", metal_blocks=True, open_box=True),
    "lambert_dome": Variant("lambert_dome", "dome", "lambert", open_box=True),
    "default_dome": Variant("default_dome", "dome", "default", open_box=True),
}


def write_sky(path: Path) -> Path:
    """The dome's HDR map, a float EXR lat-long (UsdLux orientation): a sky from blue at
    the zenith to white at the horizon, a grey-brown ground, and a sun of 3 x 3 texels."""
    import OpenImageIO as oiio

    if path.exists():
        return path
    w, h = SKY_SIZE
    t = (np.arange(h) + 0.5) / h
    up = np.cos(np.pi * t)[:, None]  # y of each row
    sky = np.array([0.35, 0.55, 1.0]) * up + np.array([1.0, 1.0, 1.0]) * (1 - up)
    ground = np.array([0.12, 0.1, 0.08])
    img = np.where(up[..., None] > 0, sky[:, None, :], ground) * np.ones((h, w, 1))
    d = np.asarray(SUN_DIRECTION, float) / np.linalg.norm(SUN_DIRECTION)
    s_sun = (0.5 - np.arctan2(d[0], d[2]) / (2 * np.pi)) % 1.0
    i, j = int(s_sun * w), int(np.arccos(d[1]) / np.pi * h)
    img[j - 1:j + 2, i - 1:i + 2] = SUN_RADIANCE
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(w, h, 3, "float"))
    out.write_image(img.astype(np.float32))
    out.close()
    return path


def shapes(v: Variant) -> list[tuple[Shape, dict]]:
    """The box's meshes with each one's material: {"base": rgb, "metallic": 0|1, ...}."""
    out = []
    for s in cornell_box():
        if s.emission and v.light != "quad":
            continue
        if v.open_box and s.name in ("ceiling", "left"):
            continue
        mat = {"base": s.albedo, "metallic": 0.0, "roughness": 0.5}
        if v.metal_blocks and s.name in ("short_block", "tall_block"):
            mat = {"base": GOLD if s.name == "tall_block" else COPPER, "metallic": 1.0, "roughness": 0.3}
        out.append((s, mat))
    return out


def write_usd(path: Path, v: Variant, config: RenderConfig) -> Path:
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    for shape, m in shapes(v):
        mesh = UsdGeom.Mesh.Define(stage, f"/World/{shape.name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(shape.points))
        mesh.CreateFaceVertexCountsAttr([3] * len(shape.triangles))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(shape.triangles.reshape(-1)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mat = UsdShade.Material.Define(stage, f"/World/Looks/{shape.name}")
        shader = UsdShade.Shader.Define(stage, f"/World/Looks/{shape.name}/Surface")
        shader.CreateIdAttr("UsdPreviewSurface")
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*m["base"]))
        if v.surface == "lambert" or shape.emission:
            shader.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
            shader.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0, 0, 0))
        elif m["metallic"] > 0:
            shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(m["metallic"])
            shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(m["roughness"])
        if shape.emission:
            shader.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*shape.emission))
        mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    if v.light == "rect":
        light = UsdLux.RectLight.Define(stage, "/World/Light")
        light.CreateWidthAttr(RECT_SIZE[0])
        light.CreateHeightAttr(RECT_SIZE[1])
        # Emits along its -Z: turned to face down (-Y), its Y along world -Z.
        xf = UsdGeom.Xformable(light.GetPrim())
        xf.AddTranslateOp().Set(Gf.Vec3d(*RECT_CENTER))
        xf.AddRotateXOp().Set(-90.0)
        _set_radiance(light, LIGHT_RADIANCE)
        light.GetPrim().CreateAttribute("tessera:light:cameraVisible", Sdf.ValueTypeNames.Bool).Set(True)
    elif v.light == "sphere":
        light = UsdLux.SphereLight.Define(stage, "/World/Light")
        light.CreateRadiusAttr(SPHERE_RADIUS)
        UsdGeom.Xformable(light.GetPrim()).AddTranslateOp().Set(Gf.Vec3d(*SPHERE_CENTER))
        _set_radiance(light, SPHERE_RADIANCE)
        light.GetPrim().CreateAttribute("tessera:light:cameraVisible", Sdf.ValueTypeNames.Bool).Set(True)
    elif v.light == "dome":
        light = UsdLux.DomeLight.Define(stage, "/World/Light")
        light.CreateTextureFileAttr(Sdf.AssetPath(str(write_sky(path.parent / "sky.exr"))))
        light.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
    elif v.light == "distant":
        light = UsdLux.DistantLight.Define(stage, "/World/Light")
        light.CreateAngleAttr(0.0)
        _set_radiance(light, DISTANT_IRRADIANCE)
        # A DistantLight shines along its -Z.
        d = np.asarray(DISTANT_DIRECTION, float)
        m = look_at_matrix((0, 0, 0), d)
        UsdGeom.Xformable(light.GetPrim()).AddTransformOp().Set(Gf.Matrix4d(*m.reshape(-1).tolist()))
    write_usd_camera_and_settings(stage, look_at_matrix(CAMERA_ORIGIN, CAMERA_TARGET), FOV_DEGREES, config)
    return path


def _set_radiance(light, rgb) -> None:
    from pxr import Gf

    peak = max(rgb)
    light.CreateIntensityAttr(peak)
    light.CreateColorAttr(Gf.Vec3f(*(c / peak for c in rgb)))


def mitsuba_scene_dict(folder: Path, v: Variant, config: RenderConfig) -> dict:
    import mitsuba as mi

    T = mi.ScalarTransform4f
    scene: dict = {"type": "scene"}
    scene["integrator"] = {"type": "path", "max_depth": config.max_depth + 1, "rr_depth": 3}
    scene["sensor"] = mitsuba_sensor(CAMERA_ORIGIN, CAMERA_TARGET, FOV_DEGREES, config)
    for shape, m in shapes(v):
        ply = folder / f"{v.name}_{shape.name}.ply"
        _write_ply(ply, shape)
        rgb = {"type": "rgb", "value": m["base"]}
        if v.surface == "lambert" or shape.emission:
            bsdf = {"type": "diffuse", "reflectance": rgb}
        else:
            bsdf = {"type": "principled", "base_color": rgb, "roughness": m["roughness"],
                    "metallic": m["metallic"], "specular": 0.5}
        entry = {"type": "ply", "filename": str(ply), "face_normals": True, "bsdf": bsdf}
        if shape.emission:
            entry["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": shape.emission}}
        scene[shape.name] = entry
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": (0, 0, 0)}}
    if v.light == "rect":
        # Mitsuba's rectangle is [-1, 1]^2 in XY facing +Z: scaled, turned to face -Y.
        scene["light"] = {
            "type": "rectangle", "bsdf": black,
            "to_world": T().translate(RECT_CENTER).rotate((1, 0, 0), 90).scale((RECT_SIZE[0] / 2, RECT_SIZE[1] / 2, 1)),
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": LIGHT_RADIANCE}}}
    elif v.light == "sphere":
        scene["light"] = {"type": "sphere", "center": SPHERE_CENTER, "radius": SPHERE_RADIUS, "bsdf": black,
                          "emitter": {"type": "area", "radiance": {"type": "rgb", "value": SPHERE_RADIANCE}}}
    elif v.light == "dome":
        scene["light"] = {"type": "envmap", "filename": str(write_sky(folder / "sky.exr"))}
    elif v.light == "distant":
        scene["light"] = {"type": "directional", "direction": DISTANT_DIRECTION,
                          "irradiance": {"type": "rgb", "value": DISTANT_IRRADIANCE}}
    return scene


def mitsuba_whole_process(variant: str, samples: int, width: int, out: str) -> None:
    """What `python -m bench.production_scene VARIANT SPP WIDTH OUT.exr` runs: a Mitsuba
    process from import to written EXR, for the whole-process comparison."""
    import tempfile

    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    config = RenderConfig(width=width, height=width, samples=samples, max_depth=8)
    folder = Path(tempfile.mkdtemp(prefix="mitsuba-"))
    scene = mi.load_dict(mitsuba_scene_dict(folder, VARIANTS[variant], config))
    mi.util.write_bitmap(out, mi.render(scene, spp=samples))


if __name__ == "__main__":
    import os
    import sys

    os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
    mitsuba_whole_process(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
