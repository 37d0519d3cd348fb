"""A procedural cloud lit by a sun and a dome: Tessera against Mitsuba 3 in the same run.

The cloud is one dense float array written twice: as an OpenVDB file through
`_core.write_vdb` for Tessera (a UsdVol Volume with the TesseraVolume shader) and as a
Mitsuba `.vol` grid (its binary format: "VOL", version 3, float32 encoding, x-fastest
data) for a `heterogeneous` medium rendered by `volpath` (llvm_ad_rgb). Both renderers
interpolate the grid trilinearly between voxel centres with zero outside: the `.vol` grid
gets one layer of zero voxels on each side, so Mitsuba's clamp-to-edge lookups are zero
beyond the data, as NanoVDB's background is.

Same coefficients (sigma_t = scale x density, a warm albedo, Henyey-Greenstein g), a
delta sun of the same irradiance (UsdLux DistantLight with angle 0 / Mitsuba
`directional`), a constant dome (DomeLight / `constant`), a Lambertian ground, the same
camera, resolution, box pixel filter and path depth (Mitsuba's max_depth counts the
emitter vertex: Tessera's + 1). Prints time, samples per second and their ratio, the
relative MSE of each against a high-sample reference of itself, the two references'
agreement, and the time each needs to reach the same error. Asserts nothing.

    .venv/bin/python -m bench.volume_cloud [--quick] [--resolution 160]
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.common import (
    MitsubaRenderer,
    best_of,
    print_equal_error,
    print_table,
    relative_mse,
    render_tessera,
    save_png,
)

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")


@dataclass
class CloudScene:
    width: int = 160
    height: int = 120
    max_depth: int = 32  # scattering events (Tessera's maxDepth)
    voxels: int = 64
    voxel_size: float = 2.0 / 64
    center: tuple[float, float, float] = (0.0, 1.3, 0.0)
    density_scale: float = 8.0  # sigma_t per unit density (scattering + absorption = 1)
    albedo: tuple[float, float, float] = (0.97, 0.96, 0.93)
    anisotropy: float = 0.6
    sun_direction: tuple[float, float, float] = (-0.45, -0.8, -0.4)  # direction of travel
    sun_irradiance: float = 3.0
    sky_radiance: tuple[float, float, float] = (0.25, 0.33, 0.5)
    ground_albedo: float = 0.35
    eye: tuple[float, float, float] = (0.0, 1.6, 4.6)
    target: tuple[float, float, float] = (0.0, 1.2, 0.0)
    fov_degrees: float = 36.0  # horizontal

    @property
    def origin(self) -> np.ndarray:
        """World position of voxel (0, 0, 0)'s centre."""
        half = (self.voxels - 1) / 2 * self.voxel_size
        return np.array(self.center) - half


def cloud_density(n: int, seed: int = 7) -> np.ndarray:
    """A cumulus-like density in [0, 1]: a few Gaussian puffs, flattened at the base,
    eroded by fractal value noise. float32 (n, n, n) indexed [x, y, z]."""
    rng = np.random.default_rng(seed)
    u = (np.arange(n) + 0.5) / n * 2 - 1
    x, y, z = np.meshgrid(u, u, u, indexing="ij")
    puffs = [((0.0, -0.15, 0.0), 0.55), ((-0.38, -0.25, 0.1), 0.38), ((0.4, -0.22, -0.05), 0.4),
             ((0.1, 0.2, -0.1), 0.38), ((-0.15, 0.1, 0.3), 0.32)]
    shape = np.zeros_like(x)
    for (cx, cy, cz), r in puffs:
        shape = np.maximum(shape, np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / (r * r)))
    shape *= np.clip((y + 0.55) / 0.15, 0, 1)  # a flat base
    noise = np.zeros_like(x)
    amplitude, total = 1.0, 0.0
    for octave in range(4):
        cells = 4 * 2 ** octave
        lattice = rng.random((cells + 1,) * 3)
        idx = (u + 1) / 2 * cells
        i0 = np.minimum(idx.astype(int), cells - 1)
        f = idx - i0
        f = f * f * (3 - 2 * f)
        layer = np.zeros_like(x)
        for corner in range(8):
            ox, oy, oz = corner & 1, (corner >> 1) & 1, (corner >> 2) & 1
            w = (np.where(ox, f, 1 - f)[:, None, None] * np.where(oy, f, 1 - f)[None, :, None]
                 * np.where(oz, f, 1 - f)[None, None, :])
            layer += w * lattice[np.ix_(i0 + ox, i0 + oy, i0 + oz)]
        noise += amplitude * layer
        total += amplitude
        amplitude *= 0.5
    noise /= total
    density = np.clip((shape - 0.35 * noise - 0.12) * 2.2, 0, 1)
    density[density < 1e-3] = 0.0
    return density.astype(np.float32)


# -- Tessera ----------------------------------------------------------------------------


def write_usd(folder: Path, scene: CloudScene, density: np.ndarray, samples: int) -> Path:
    from tessera.renderer import _core
    from tessera.renderer._usd import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade, UsdVol

    _core.write_vdb(str(folder / "cloud.vdb"),
                    [("density", density, scene.voxel_size, tuple(map(float, scene.origin)))])
    path = folder / "cloud.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")

    vol = UsdVol.Volume.Define(stage, "/World/Cloud")
    asset = UsdVol.OpenVDBAsset.Define(stage, "/World/Cloud/density")
    asset.CreateFilePathAttr(Sdf.AssetPath("./cloud.vdb"))
    asset.CreateFieldNameAttr("density")
    asset.CreateFieldDataTypeAttr("float")
    vol.CreateFieldRelationship("density", asset.GetPath())
    material = UsdShade.Material.Define(stage, "/Looks/Cloud")
    shader = UsdShade.Shader.Define(stage, "/Looks/Cloud/Volume")
    shader.CreateIdAttr("TesseraVolume")
    c3 = Sdf.ValueTypeNames.Color3f
    shader.CreateInput("densityScale", Sdf.ValueTypeNames.Float).Set(scene.density_scale)
    shader.CreateInput("scatteringColor", c3).Set(Gf.Vec3f(*scene.albedo))
    shader.CreateInput("absorptionColor", c3).Set(Gf.Vec3f(*(1 - a for a in scene.albedo)))
    shader.CreateInput("anisotropy", Sdf.ValueTypeNames.Float).Set(scene.anisotropy)
    material.CreateVolumeOutput().ConnectToSource(shader.ConnectableAPI(), "volume")
    UsdShade.MaterialBindingAPI.Apply(vol.GetPrim()).Bind(material)

    ground = UsdGeom.Mesh.Define(stage, "/World/Ground")
    ground.CreatePointsAttr([(-20, 0, 20), (20, 0, 20), (20, 0, -20), (-20, 0, -20)])
    ground.CreateFaceVertexCountsAttr([4])
    ground.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    ground.CreateSubdivisionSchemeAttr("none")
    grey = UsdShade.Material.Define(stage, "/Looks/Ground")
    surface = UsdShade.Shader.Define(stage, "/Looks/Ground/Surface")
    surface.CreateIdAttr("UsdPreviewSurface")
    surface.CreateInput("diffuseColor", c3).Set(Gf.Vec3f(scene.ground_albedo))
    surface.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
    surface.CreateInput("specularColor", c3).Set(Gf.Vec3f(0.0))
    grey.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(ground.GetPrim()).Bind(grey)

    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(scene.sun_irradiance)
    sun.CreateAngleAttr(0.0)  # a delta light whose irradiance is its intensity
    d = np.array(scene.sun_direction) / np.linalg.norm(scene.sun_direction)
    # Row-vector layout: row i is the image of local axis i; local -Z must become d.
    z = -d
    x = np.cross((0.0, 1.0, 0.0), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = Gf.Matrix4d(*x, 0, *y, 0, *z, 0, 0, 0, 0, 1)
    sun.AddTransformOp().Set(m)
    dome = UsdLux.DomeLight.Define(stage, "/World/Sky")
    dome.CreateIntensityAttr(1.0)
    dome.CreateColorAttr(Gf.Vec3f(*scene.sky_radiance))

    cam = UsdGeom.Camera.Define(stage, "/Camera")
    aperture = 20.955
    cam.CreateHorizontalApertureAttr(aperture)
    cam.CreateVerticalApertureAttr(aperture * scene.height / scene.width)
    cam.CreateFocalLengthAttr(aperture / (2 * math.tan(math.radians(scene.fov_degrees) / 2)))
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 1000.0))
    view = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*scene.eye), Gf.Vec3d(*scene.target), Gf.Vec3d(0, 1, 0))
    cam.AddTransformOp().Set(view.GetInverse())

    settings = UsdRender.Settings.Define(stage, "/Render/Settings")
    settings.CreateResolutionAttr(Gf.Vec2i(scene.width, scene.height))
    settings.CreateCameraRel().SetTargets(["/Camera"])
    settings.CreateRenderingColorSpaceAttr("lin_rec709_scene")
    prim = settings.GetPrim()
    prim.GetAttribute("tessera:samples").Set(samples)
    prim.GetAttribute("tessera:maxDepth").Set(scene.max_depth)
    prim.GetAttribute("tessera:pixelFilter").Set("box")
    prim.GetAttribute("tessera:pixelFilterWidth").Set(1.0)
    product = UsdRender.Product.Define(stage, "/Render/Beauty")
    product.CreateProductNameAttr(str(folder / "tessera.exr"))
    var = UsdRender.Var.Define(stage, "/Render/Vars/color")
    var.CreateSourceNameAttr("color")
    var.CreateDataTypeAttr("color4f")
    product.CreateOrderedVarsRel().SetTargets([var.GetPath()])
    settings.CreateProductsRel().SetTargets([product.GetPath()])
    stage.GetRootLayer().Save()
    return path


# -- Mitsuba ----------------------------------------------------------------------------


def write_mitsuba_vol(path: Path, density: np.ndarray) -> None:
    """Mitsuba's binary grid (grid.cpp, "Volume file format"): 'VOL', version 3, encoding
    1 (float32), X, Y, Z cell counts, channel count, a bounding box (unused here: the
    medium places the unit cube with to_world), then data[((z*Y + y)*X + x)*C + c]."""
    padded = np.pad(density, 1)  # zeros beyond the data, as a VDB's background
    nx, ny, nz = padded.shape
    header = b"VOL" + bytes([3]) + struct.pack("<iiiii", 1, nx, ny, nz, 1)
    header += struct.pack("<6f", 0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    # [x, y, z] -> z-major, x fastest
    path.write_bytes(header + np.ascontiguousarray(padded.transpose(2, 1, 0), dtype="<f4").tobytes())


def mitsuba_scene(folder: Path, scene: CloudScene, density: np.ndarray) -> dict:
    import mitsuba as mi

    vol = folder / "cloud.vol"
    write_mitsuba_vol(vol, density)
    n = scene.voxels + 2
    # Texel i of the padded grid has its centre at (i + 0.5) / n of the unit cube, and must
    # sit where voxel i - 1 of the VDB does: origin + voxel_size * (i - 1).
    lo = scene.origin - 1.5 * scene.voxel_size
    extent = n * scene.voxel_size
    grid_to_world = mi.ScalarTransform4f().translate(list(map(float, lo))).scale(extent)
    box_to_world = (mi.ScalarTransform4f().translate(list(map(float, lo + extent / 2)))
                    .scale(extent / 2))
    d = np.array(scene.sun_direction) / np.linalg.norm(scene.sun_direction)
    return {
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": scene.max_depth + 1, "rr_depth": 5},
        "sensor": {
            "type": "perspective", "fov": scene.fov_degrees, "fov_axis": "x",
            "near_clip": 0.01, "far_clip": 1000.0,
            "to_world": mi.ScalarTransform4f().look_at(origin=scene.eye, target=scene.target,
                                                       up=(0, 1, 0)),
            "sampler": {"type": "independent", "sample_count": 16},
            "film": {"type": "hdrfilm", "width": scene.width, "height": scene.height,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
        },
        "cloud": {
            "type": "cube", "to_world": box_to_world, "bsdf": {"type": "null"},
            "interior": {
                "type": "heterogeneous",
                "sigma_t": {"type": "gridvolume", "filename": str(vol),
                            "to_world": grid_to_world, "filter_type": "trilinear"},
                "scale": scene.density_scale,
                "albedo": {"type": "rgb", "value": list(scene.albedo)},
                "phase": {"type": "hg", "g": scene.anisotropy},
            },
        },
        "ground": {
            "type": "rectangle",
            "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(20),
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [scene.ground_albedo] * 3}},
        },
        "sun": {"type": "directional", "direction": list(map(float, d)),
                "irradiance": {"type": "rgb", "value": [scene.sun_irradiance] * 3}},
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": list(scene.sky_radiance)}},
    }


# -- the run -----------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="smaller references, fewer points")
    parser.add_argument("--resolution", type=int, default=160, help="image width")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per point; the fastest counts")
    args = parser.parse_args()
    scene = CloudScene(width=args.resolution, height=args.resolution * 3 // 4)
    ref_spp, ref_passes = (256, 2) if args.quick else (512, 4)
    ladder = [4, 8, 16] if args.quick else [4, 8, 16, 32, 64]
    measure_spp = 16

    work = Path(tempfile.mkdtemp(prefix="tessera-cloud-"))
    density = cloud_density(scene.voxels)
    usd = write_usd(work, scene, density, measure_spp)
    pixels = scene.width * scene.height
    from tessera.renderer import _core

    grid = _core.load_vdb_grid(str(work / "cloud.vdb"), "density")
    print(f"cloud: {scene.voxels}^3 dense voxels, {grid.active_voxels} active, "
          f"{grid.memory_bytes / 1e6:.2f} MB held by the core "
          f"({grid.memory_bytes / max(grid.active_voxels, 1):.1f} bytes per active voxel)")

    tess_ref = np.mean([render_tessera(usd, work / f"tref{i}.exr", ref_spp, seed=100 + i)[0]
                        for i in range(ref_passes)], axis=0)
    mitsuba = MitsubaRenderer("llvm_ad_rgb", lambda: mitsuba_scene(work, scene, density))
    mi_ref = np.mean([mitsuba.render(ref_spp, seed=100 + i)[0] for i in range(ref_passes)], axis=0)
    save_png(work / "reference_tessera.png", tess_ref)
    save_png(work / "reference_mitsuba.png", mi_ref)
    agreement = relative_mse(tess_ref, mi_ref)
    mean_ratio = float(tess_ref.mean() / mi_ref.mean())

    rows, curves = [], {}
    for name, render, reference in (("tessera", lambda s: render_tessera(usd, work / f"t{s}.exr", s, seed=1), tess_ref),
                                    ("mitsuba llvm_ad_rgb volpath", lambda s: mitsuba.render(s, seed=1), mi_ref)):
        curve = []
        for spp in ladder:
            image, seconds = best_of(args.repeat, render, spp)
            curve.append((seconds, relative_mse(image, reference)))
            if spp == measure_spp:
                rows.append([name, spp, seconds, pixels * spp / seconds / 1e6, curve[-1][1]])
        curves[name] = curve

    print(f"Cloud {scene.width}x{scene.height}, sun + dome + ground, max depth {scene.max_depth} "
          f"(Mitsuba max_depth {scene.max_depth + 1}), box filter, {os.cpu_count()} cores")
    print_table("Throughput and error at equal samples",
                ["renderer", "spp", "seconds", "Msamples/s", "relMSE"], rows)
    print(f"samples/s ratio tessera / mitsuba: {rows[0][3] / rows[1][3]:.2f}x")
    mi_name = "mitsuba llvm_ad_rgb volpath"
    print_equal_error(curves, mi_name, ladder, measure_spp, agreement, mean_ratio)
    print(f"references: {ref_passes} x {ref_spp} spp each; mean radiance tessera {tess_ref.mean():.4f}, "
          f"mitsuba {mi_ref.mean():.4f}")
    print(f"images in {work}")


if __name__ == "__main__":
    main()
