"""Volumes rendered through the whole pipeline (USD -> delegate -> core -> EXR) against
analytic values and an independent numerical integration.

Every check is a Monte Carlo estimate compared with its expected value within Z standard
errors. The standard error comes from the image itself: with the box filter of one pixel
each pixel is an independent estimate of the mean of its footprint, so the spread of the
pixels (after removing the known per-pixel expectation) gives the error of their mean.
Z = 4.5 makes a false failure rarer than 1e-5 per check. Where the expectation is exact
(a pixel that sees no volume), the check is exact.

VDB files are written by the tests with `_core.write_vdb` (voxel (i, j, k) centred at
origin + voxel_size * (i, j, k), zeros inactive; the core samples trilinearly).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from stagekit import bind, new_stage, preview_material, quad, render_settings
from volkit import volume, volume_material

from tessera.renderer import _core as core
from tessera.renderer._usd import Gf, UsdGeom, UsdLux
from tessera.renderer.output import read_exr
from tessera.renderer.session import RenderSession

Z = 4.5
PIXELS = 16


def _down_camera(stage, width: float, height: float = 5.0, x: float = 0.0, z: float = 0.0):
    """An orthographic camera above the origin looking down -Y, `width` units across."""
    cam = UsdGeom.Camera.Define(stage, "/Camera")
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    cam.CreateHorizontalApertureAttr(width * 10)  # tenths of a scene unit
    cam.CreateVerticalApertureAttr(width * 10)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.001, 100.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(x, height, z))
    cam.AddRotateXOp().Set(-90.0)
    return cam


def _emitter(stage, path="/World/Emitter", radiance=1.0, y=0.0, size=8.0):
    """A black quad facing +Y that emits `radiance` (seen by the camera above)."""
    q = quad(stage, path, size=size, y=y)
    bind(q.GetPrim(), preview_material(
        stage, f"/Looks/{path.rsplit('/', 1)[-1]}", diffuseColor=(0.0, 0.0, 0.0),
        emissiveColor=(radiance,) * 3, useSpecularWorkflow=1, specularColor=(0.0, 0.0, 0.0)))
    return q


def _render(tmp_path, stage, *, samples=64, max_depth=8, frame=1.0, aovs=("color",),
            tile=None, name="out", session=None, pixels=PIXELS):
    render_settings(stage, resolution=(pixels, pixels), samples=samples, maxDepth=max_depth,
                    pixelFilter="box", pixelFilterWidth=1.0,
                    products=[("P", str(tmp_path / f"{name}.$F4.exr"),
                               [(a, a, "color4f" if a == "color" else "color3f") for a in aovs])])
    UsdRenderSettings(stage).CreateRenderingColorSpaceAttr("lin_rec709_scene")
    stage.GetRootLayer().Save()
    own = session is None
    session = session or RenderSession(stage.GetRootLayer().realPath)
    try:
        result = session.render_frame(frame, tile=tile)
    finally:
        if own:
            session.close()
    spec, data = read_exr(result.outputs[0])
    return result, spec, data


def UsdRenderSettings(stage):
    from tessera.renderer._usd import UsdRender

    return UsdRender.Settings(stage.GetPrimAtPath("/Render/Settings"))


def _channel(spec, data, name="G"):
    return data[..., list(spec.channelnames).index(name)].astype(np.float64)


def _check_mean(values: np.ndarray, expected: np.ndarray | float, what: str) -> None:
    """Pixels are independent estimates of `expected` (per pixel or one value)."""
    residual = values - expected
    sem = float(residual.std(ddof=1)) / math.sqrt(residual.size)
    mean = float(np.mean(expected))
    assert abs(float(residual.mean())) <= Z * sem + 1e-6 * max(mean, 1e-6), \
        f"{what}: mean {float(values.mean()):.6f} vs {mean:.6f} (standard error {sem:.2e})"


# -- homogeneous slab ---------------------------------------------------------------------


def _slab_stage(tmp_path, sigma: float, thickness: float, *, grid: bool = False):
    """A back-lit absorbing slab: an emitter at y=0, the slab over y in [1, 1+d]."""
    stage = new_stage(tmp_path / "slab.usda")
    _emitter(stage)
    _down_camera(stage, width=1.0)
    if grid:
        # The same slab as a VDB: voxels of 0.05, constant 1, with the slab's faces at
        # voxel centres so trilinear interpolation is constant inside. The trilinear
        # ramp to 0 beyond the outer centres adds half a voxel of density per face
        # (integral of the ramp: voxel/2), so the effective thickness is d + voxel.
        voxel = 0.05
        n = int(round(thickness / voxel)) + 1
        dense = np.ones((60, n, 60), dtype=np.float32)
        core.write_vdb(str(tmp_path / "slab.vdb"),
                       [("density", dense, voxel, (-1.5, 1.0, -1.5))])
        vol = volume(stage, "/World/Slab", {"density": "./slab.vdb"})
        effective = thickness + voxel
    else:
        vol = volume(stage, "/World/Slab", {}, extent=((-3, 1.0, -3), (3, 1.0 + thickness, 3)))
        effective = thickness
    bind(vol.GetPrim(), volume_material(
        stage, "/Looks/Slab", densityField="density" if grid else "", densityScale=sigma,
        scatteringColor=(0.0, 0.0, 0.0), absorptionColor=(1.0, 1.0, 1.0)))
    return stage, effective


@pytest.mark.parametrize("grid", [False, True], ids=["constant", "vdb"])
def test_homogeneous_slab_transmittance_is_exp_minus_sigma_t_d(tmp_path, grid):
    sigma, thickness = 1.5, 0.6
    stage, d = _slab_stage(tmp_path, sigma, thickness, grid=grid)
    result, spec, data = _render(tmp_path, stage, samples=64)
    assert result.stats.errors == [] and result.stats.nan_count == 0
    _check_mean(_channel(spec, data), math.exp(-sigma * d), "slab transmittance")


def test_scattering_slab_attenuates_by_sigma_t(tmp_path):
    """Scattering removes light from the camera ray as absorption does: sigma_t = sigma_s
    + sigma_a. With a black world and max depth 0 scattering, nothing is added back."""
    stage = new_stage(tmp_path / "slab.usda")
    _emitter(stage)
    _down_camera(stage, width=1.0)
    vol = volume(stage, "/World/Slab", {}, extent=((-3, 1.0, -3), (3, 1.5, 3)))
    bind(vol.GetPrim(), volume_material(
        stage, "/Looks/Slab", densityField="", densityScale=2.0,
        scatteringColor=(0.5, 0.5, 0.5), absorptionColor=(0.25, 0.25, 0.25)))
    result, spec, data = _render(tmp_path, stage, samples=64, max_depth=0)
    _check_mean(_channel(spec, data), math.exp(-2.0 * 0.75 * 0.5), "sigma_t slab")


# -- heterogeneous grid -------------------------------------------------------------------


def _trilinear(dense: np.ndarray, voxel: float, origin, points: np.ndarray) -> np.ndarray:
    """Trilinear interpolation between voxel centres, zero outside the array (what the
    core's NanoVDB sampler does with inactive background voxels)."""
    padded = np.pad(dense, 1)
    idx = (points - np.asarray(origin)) / voxel + 1.0
    i0 = np.floor(idx).astype(np.int64)
    f = idx - i0
    out = np.zeros(len(points))
    for corner in range(8):
        o = np.array([(corner >> a) & 1 for a in range(3)])
        ii = i0 + o
        inside = np.all((ii >= 0) & (ii < np.array(padded.shape)), axis=1)
        w = np.prod(np.where(o, f, 1.0 - f), axis=1)
        v = np.zeros(len(points))
        v[inside] = padded[ii[inside, 0], ii[inside, 1], ii[inside, 2]]
        out += w * v
    return out


def test_heterogeneous_grid_transmittance_matches_a_fine_ray_march(tmp_path):
    voxel, origin = 0.05, (-0.5, 1.0, -0.5)
    i, j, k = np.meshgrid(np.arange(21), np.arange(12), np.arange(21), indexing="ij")
    x, y, z = (origin[0] + voxel * i, origin[1] + voxel * j, origin[2] + voxel * k)
    # A lumpy cloud: a blob with a hole and a gradient, clipped to non-negative.
    dense = (1.5 * np.exp(-((x - 0.1) ** 2 + (z + 0.05) ** 2) / 0.08) * (1 + y - 1.0)
             + 0.6 * np.sin(6 * x) ** 2 * np.cos(5 * z) ** 2).astype(np.float32)
    dense[dense < 0.05] = 0.0
    sigma = 3.0
    stage = new_stage(tmp_path / "cloud.usda")
    _emitter(stage)
    _down_camera(stage, width=0.8)
    core.write_vdb(str(tmp_path / "cloud.vdb"), [("density", dense, voxel, origin)])
    vol = volume(stage, "/World/Cloud", {"density": "./cloud.vdb"})
    bind(vol.GetPrim(), volume_material(stage, "/Looks/Cloud", densityScale=sigma,
                                        scatteringColor=(0.0, 0.0, 0.0),
                                        absorptionColor=(1.0, 1.0, 1.0)))
    result, spec, data = _render(tmp_path, stage, samples=128)
    values = _channel(spec, data)
    # Expected per pixel: T averaged over the pixel (box filter), by 8x8 sub-pixel rays
    # marched in steps of voxel/20 (midpoint rule; the error is far below the noise).
    sub = 8
    width = 0.8
    edges = (np.arange(PIXELS * sub) + 0.5) / (PIXELS * sub) * width - width / 2
    # Looking down -Y with the camera rotated -90 about X: image right is +X, image up
    # is -Z, so rows (top to bottom) go towards +Z.
    px, pz = np.meshgrid(edges, edges, indexing="xy")
    ys = np.arange(1.0 - 2 * voxel, 1.0 + voxel * 14, voxel / 20) + voxel / 40
    pts = np.stack([np.repeat(px.reshape(-1), len(ys)), np.tile(ys, px.size),
                    np.repeat(pz.reshape(-1), len(ys))], axis=1)
    optical = _trilinear(dense, voxel, origin, pts).reshape(px.size, len(ys)).sum(1) * voxel / 20
    t = np.exp(-sigma * optical).reshape(PIXELS * sub, PIXELS * sub)
    expected = t.reshape(PIXELS, sub, PIXELS, sub).mean(axis=(1, 3))
    assert expected.min() < 0.5 < expected.max()  # the test sees real structure
    _check_mean(values, expected, "heterogeneous transmittance")
    # Per-pixel agreement too, so a structured error (e.g. a flipped axis) fails: each
    # sample passes or stops (delta tracking), so a pixel's estimate is binomial with the
    # variance e (1 - e) / n, and the pixels' squared z-scores sum to a chi-square with one
    # degree of freedom per pixel. One-sided at significance 1e-5, like Z = 4.5.
    n = result.stats.samples
    per_pixel_variance = np.maximum(expected * (1 - expected), 1e-4) / n
    chi2 = float(((values - expected) ** 2 / per_pixel_variance).sum())
    assert stats.chi2.sf(chi2, values.size) > 1e-5, (chi2, values.size)


# -- furnace ------------------------------------------------------------------------------


def test_volume_furnace_albedo_one_leaves_a_uniform_dome_unchanged(tmp_path):
    stage = new_stage(tmp_path / "furnace.usda")
    dome = UsdLux.DomeLight.Define(stage, "/World/Dome")
    dome.CreateIntensityAttr(1.0)
    _down_camera(stage, width=2.0)
    voxel = 0.1
    i, j, k = np.meshgrid(np.arange(12), np.arange(12), np.arange(12), indexing="ij")
    dense = (1.0 + 0.5 * np.sin(i) * np.cos(k)).astype(np.float32)
    core.write_vdb(str(tmp_path / "fog.vdb"), [("density", dense, voxel, (-0.55, -0.55, -0.55))])
    vol = volume(stage, "/World/Fog", {"density": "./fog.vdb"})
    bind(vol.GetPrim(), volume_material(stage, "/Looks/Fog", densityScale=4.0,
                                        scatteringColor=(1.0, 1.0, 1.0), anisotropy=0.3))
    result, spec, data = _render(tmp_path, stage, samples=64, max_depth=256)
    assert result.stats.nan_count == 0
    _check_mean(_channel(spec, data), 1.0, "furnace")


# -- emission -----------------------------------------------------------------------------


def test_emission_only_volume_matches_the_analytic_integral(tmp_path):
    """A box of absorbing, emitting medium over black: L = Le (1 - exp(-sigma_a d)) (the
    medium emits sigma_a Le per unit length, attenuated by exp(-sigma_a s))."""
    sigma_a, d, le = 2.0, 0.5, 3.0
    stage = new_stage(tmp_path / "glow.usda")
    _down_camera(stage, width=1.0)
    vol = volume(stage, "/World/Glow", {}, extent=((-3, 0.0, -3), (3, d, 3)))
    bind(vol.GetPrim(), volume_material(
        stage, "/Looks/Glow", densityField="", densityScale=sigma_a,
        scatteringColor=(0.0, 0.0, 0.0), absorptionColor=(1.0, 1.0, 1.0),
        emissionColor=(1.0, 1.0, 1.0), emissionScale=le))
    result, spec, data = _render(tmp_path, stage, samples=64, aovs=("color", "volume"))
    expected = le * (1 - math.exp(-sigma_a * d))
    _check_mean(_channel(spec, data), expected, "emission")
    # All of it is volume light (AOV `volume`).
    volume_aov = data[..., list(spec.channelnames).index("volume.G")]
    np.testing.assert_array_equal(volume_aov, data[..., list(spec.channelnames).index("G")])


def test_emission_field_scales_emission(tmp_path):
    """An emission grid of 0.5 halves the emitted radiance of the same medium."""
    sigma_a, le = 2.0, 3.0
    voxel = 0.05
    n = 11  # slab of 0.5 between voxel centres, + one voxel of trilinear ramp
    ones = np.ones((60, n, 60), dtype=np.float32)
    core.write_vdb(str(tmp_path / "fire.vdb"), [("density", ones, voxel, (-1.5, 0.0, -1.5)),
                                                 ("flame", 0.5 * ones, voxel, (-1.5, 0.0, -1.5))])
    stage = new_stage(tmp_path / "fire.usda")
    _down_camera(stage, width=1.0)
    vol = volume(stage, "/World/Fire", {"density": "./fire.vdb", "flame": "./fire.vdb"})
    bind(vol.GetPrim(), volume_material(
        stage, "/Looks/Fire", densityScale=sigma_a, scatteringColor=(0.0, 0.0, 0.0),
        absorptionColor=(1.0, 1.0, 1.0), emissionColor=(1.0, 1.0, 1.0), emissionScale=le))
    result, spec, data = _render(tmp_path, stage, samples=64)
    # Density and flame ramp together at the faces: the product sigma_a(s) Le(s) is
    # quadratic in the ramp, so integrate the exact profile along y numerically.
    ys = np.linspace(-voxel, (n - 1) * voxel + voxel, 20001)
    ramp = np.clip(np.minimum((ys + voxel) / voxel, ((n - 1) * voxel + voxel - ys) / voxel), 0, 1)
    dens = sigma_a * ramp
    flame = 0.5 * ramp
    dy = ys[1] - ys[0]
    tau_from_top = np.cumsum(dens[::-1])[::-1] * dy
    expected = float(np.sum(dens * le * flame * np.exp(-tau_from_top)) * dy)
    _check_mean(_channel(spec, data), expected, "emission field")


# -- tiles, sequences, motion ---------------------------------------------------------------


def _lit_cloud(tmp_path, name="cloud"):
    stage = new_stage(tmp_path / f"{name}.usda")
    q = quad(stage, "/World/Ground", size=6.0, y=-0.6)
    bind(q.GetPrim(), preview_material(stage, "/Looks/Ground", diffuseColor=(0.5, 0.5, 0.5)))
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(3.0)
    sun.AddRotateXOp().Set(-60.0)
    UsdLux.DomeLight.Define(stage, "/World/Sky").CreateIntensityAttr(0.3)
    _down_camera(stage, width=2.0)
    i, j, k = np.meshgrid(np.arange(16), np.arange(16), np.arange(16), indexing="ij")
    r2 = ((i - 7.5) ** 2 + (j - 7.5) ** 2 + (k - 7.5) ** 2) / 7.5 ** 2
    dense = np.clip(1 - r2, 0, None).astype(np.float32)
    core.write_vdb(str(tmp_path / f"{name}.vdb"), [("density", dense, 0.06, (-0.45, -0.45, -0.45))])
    vol = volume(stage, "/World/Cloud", {"density": f"./{name}.vdb"})
    bind(vol.GetPrim(), volume_material(stage, "/Looks/Cloud", densityScale=8.0,
                                        scatteringColor=(0.9, 0.8, 0.7),
                                        absorptionColor=(0.05, 0.05, 0.05), anisotropy=0.5))
    return stage


def test_tiles_are_bit_identical_to_the_full_frame_with_volumes(tmp_path):
    stage = _lit_cloud(tmp_path)
    aovs = ("color", "volume", "alpha")
    _, spec, full = _render(tmp_path, stage, samples=8, aovs=aovs, name="full")
    assert float(_channel(spec, full, "volume.G").max()) > 0  # the cloud is seen
    assembled = np.zeros_like(full)
    path = stage.GetRootLayer().realPath
    with RenderSession(path) as session:
        for index in range(4):
            result = session.render_frame(1.0, tile=(2, 2, index))
            tspec, tile = read_exr(result.outputs[0])
            x0, y0 = tspec.x, tspec.y
            assembled[y0:y0 + tspec.height, x0:x0 + tspec.width] = tile
    np.testing.assert_array_equal(assembled, full)


def test_vdb_sequence_by_frame_tokens_renders_each_frame_from_its_file(tmp_path):
    voxel, n = 0.05, 13
    for frame, value in ((1, 0.5), (2, 1.5)):
        dense = np.full((60, n, 60), value, dtype=np.float32)
        core.write_vdb(str(tmp_path / f"slab.{frame:04d}.vdb"),
                       [("density", dense, voxel, (-1.5, 1.0, -1.5))])
    stage = new_stage(tmp_path / "seq.usda")
    _emitter(stage)
    _down_camera(stage, width=1.0)
    vol = volume(stage, "/World/Slab", {"density": "./slab.$F4.vdb"})
    bind(vol.GetPrim(), volume_material(stage, "/Looks/Slab", scatteringColor=(0.0, 0.0, 0.0),
                                        absorptionColor=(1.0, 1.0, 1.0)))
    d = (n - 1) * voxel + voxel
    with RenderSession(_save(stage, tmp_path)) as session:
        for frame, value in ((1, 0.5), (2, 1.5)):
            result, spec, data = _render(tmp_path, stage, frame=frame, session=session)
            assert result.stats.errors == []
            _check_mean(_channel(spec, data), math.exp(-value * d), f"frame {frame}")


def _save(stage, tmp_path):
    render_settings(stage, resolution=(PIXELS, PIXELS), samples=64, maxDepth=8,
                    pixelFilter="box", pixelFilterWidth=1.0,
                    products=[("P", str(tmp_path / "out.$F4.exr"), [("color", "color", "color4f")])])
    UsdRenderSettings(stage).CreateRenderingColorSpaceAttr("lin_rec709_scene")
    stage.GetRootLayer().Save()
    return stage.GetRootLayer().realPath


def test_moving_volume_follows_its_transform(tmp_path):
    sigma, thickness = 1.5, 0.6
    stage, d = _slab_stage(tmp_path, sigma, thickness)
    slab = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Slab"))
    op = slab.AddTranslateOp()
    op.Set(Gf.Vec3d(0, 0, 0), 1.0)
    op.Set(Gf.Vec3d(10, 0, 0), 2.0)  # out of the camera's view
    with RenderSession(_save(stage, tmp_path)) as session:
        result, spec, data = _render(tmp_path, stage, frame=1, session=session)
        _check_mean(_channel(spec, data), math.exp(-sigma * d), "frame 1")
        result, spec, data = _render(tmp_path, stage, frame=2, session=session)
        assert not result.stats.rebuilt
        np.testing.assert_array_equal(_channel(spec, data), 1.0)  # nothing in the way


# -- bad input ----------------------------------------------------------------------------


def test_every_bad_volume_is_reported_and_the_rest_renders(tmp_path):
    good = np.ones((8, 8, 8), dtype=np.float32)
    nan = good.copy()
    nan[4, 4, 4] = np.nan
    core.write_vdb(str(tmp_path / "good.vdb"), [("density", good, 0.1, (0, 0, 0)),
                                                 ("Cd", np.ones((8, 8, 8, 3), np.float32),
                                                  0.1, (0, 0, 0)),
                                                 ("hollow", np.zeros((4, 4, 4), np.float32),
                                                  0.1, (0, 0, 0))])
    core.write_vdb(str(tmp_path / "nan.vdb"), [("density", nan, 0.1, (0, 0, 0))])
    stage = new_stage(tmp_path / "bad.usda")
    _emitter(stage)
    _down_camera(stage, width=1.0)
    volume(stage, "/World/Missing", {"density": "./missing.vdb"})
    volume(stage, "/World/NoGrid", {"density": {"filePath": "./good.vdb", "fieldName": "smoke"}})
    volume(stage, "/World/WrongType", {"density": {"filePath": "./good.vdb", "fieldName": "Cd"}})
    volume(stage, "/World/Empty", {"density": {"filePath": "./good.vdb", "fieldName": "hollow"}})
    volume(stage, "/World/Nan", {"density": "./nan.vdb"}, translate=(10, 0, 0))
    result, spec, data = _render(tmp_path, stage, samples=4)
    errors = "\n".join(result.stats.errors)
    warnings = "\n".join(result.stats.warnings)
    for prim, needle, file in (
            ("/World/Missing", "does not exist", "missing.vdb"),
            ("/World/NoGrid", "no such grid in the file", "good.vdb"),
            ("/World/WrongType", "holds vec3 values", "good.vdb"),
            ("/World/Empty", "empty", "good.vdb")):
        line = next((e for e in result.stats.errors if prim + ":" in e and needle in e), None)
        assert line is not None, (prim, needle, errors)
        assert "field:density" in line and file in line and "volume skipped" in line
    assert "(it has: Cd, density, hollow)" in errors  # the core's list of grids
    nan_line = next(w for w in result.stats.warnings if "/World/Nan" in w)
    assert "1 NaN voxel(s) are treated as empty" in nan_line and "nan.vdb" in nan_line, warnings
    assert result.stats.partial and result.stats.nan_count == 0
    # The rest of the frame rendered: the emitter is seen, unobstructed (the NaN volume
    # is off to the side), exactly.
    np.testing.assert_array_equal(_channel(spec, data), 1.0)


# docs/volumes.md: the blackbody's luminance relative to 6500 K, as printed (so known to
# half a unit of its last digit).
DOCUMENTED_BLACKBODY_LUMINANCE = {6500.0: (1.0, 0.0), 4000.0: (0.082, 0.0005)}


@pytest.mark.parametrize("kelvin", sorted(DOCUMENTED_BLACKBODY_LUMINANCE))
def test_blackbody_emission_is_usds_tint_times_the_documented_luminance(tmp_path, kelvin):
    """A slab at a constant temperature (x temperatureScale 1000 = kelvin) emits
    blackbodyScale x tint(T) x luminance(T) per unit sigma_a, with UsdLux's colorTemperature
    tint (usd-core's own function, in the lin_rec709 rendering space) and the luminance
    relative to 6500 K that docs/volumes.md states: L = that x (1 - exp(-tau)). The
    temperature grid extends beyond the density so the temperature is constant wherever
    there is medium."""
    voxel, n, sigma_a, scale = 0.05, 11, 1.0, 2.0
    density = np.ones((40, n, 40), dtype=np.float32)
    temperature = np.full((44, n + 4, 44), kelvin / 1000.0, dtype=np.float32)
    core.write_vdb(str(tmp_path / "fire.vdb"), [
        ("density", density, voxel, (-1.0, 0.0, -1.0)),
        ("temperature", temperature, voxel, (-1.1, -0.1, -1.1))])
    stage = new_stage(tmp_path / "fire.usda")
    _down_camera(stage, width=1.0)
    vol = volume(stage, "/World/Fire", {"density": "./fire.vdb", "temperature": "./fire.vdb"})
    bind(vol.GetPrim(), volume_material(
        stage, "/Looks/Fire", densityScale=sigma_a, scatteringColor=(0.0, 0.0, 0.0),
        absorptionColor=(1.0, 1.0, 1.0), blackbodyScale=scale, temperatureScale=1000.0))
    result, spec, data = _render(tmp_path, stage, samples=64)
    luminance, rounding = DOCUMENTED_BLACKBODY_LUMINANCE[kelvin]
    tau = sigma_a * (n * voxel)  # (n - 1) voxels between centres + a half-voxel ramp per face
    # The core interpolates a table 11.7 K apart linearly: off by under 1e-5 relative here.
    for channel, tint in zip("RGB", UsdLux.BlackbodyTemperatureAsRgb(kelvin)):
        values = _channel(spec, data, channel)
        expected = scale * tint * luminance * (1 - math.exp(-tau))
        sem = float(values.std(ddof=1)) / math.sqrt(values.size)
        assert abs(values.mean() - expected) <= Z * sem + expected * (rounding / luminance + 1e-5), \
            (channel, values.mean(), expected, sem)


def test_overlapping_volumes_add_their_extinction(tmp_path):
    """Two slabs overlapping over half their thickness, and a third volume beside them:
    transmittance exp(-(sigma1 d1 + sigma2 d2)) where both are in the way."""
    stage = new_stage(tmp_path / "overlap.usda")
    _emitter(stage)
    _down_camera(stage, width=1.0)
    for name, sigma, (y0, y1) in (("A", 1.0, (1.0, 1.6)), ("B", 2.0, (1.3, 1.5))):
        vol = volume(stage, f"/World/{name}", {}, extent=((-3, y0, -3), (3, y1, 3)))
        bind(vol.GetPrim(), volume_material(
            stage, f"/Looks/{name}", densityField="", densityScale=sigma,
            scatteringColor=(0.0, 0.0, 0.0), absorptionColor=(1.0, 1.0, 1.0)))
    result, spec, data = _render(tmp_path, stage, samples=64)
    _check_mean(_channel(spec, data), math.exp(-(1.0 * 0.6 + 2.0 * 0.2)), "overlap")


def test_cli_render_with_a_missing_vdb_exits_partial(tmp_path):
    """`tessera render` of a stage whose only volume has a missing VDB: exit 6 (partial),
    the message on stderr names the prim and the file, and the EXR is written."""
    import subprocess
    import sys

    stage = new_stage(tmp_path / "cli.usda")
    _emitter(stage)
    _down_camera(stage, width=1.0)
    volume(stage, "/World/Smoke", {"density": "./gone.vdb"})
    _save(stage, tmp_path)
    out = tmp_path / "cli.exr"
    proc = subprocess.run([sys.executable, "-m", "tessera.renderer.cli.main", "render", str(tmp_path / "cli.usda"),
                           "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 6, proc.stderr
    assert "/World/Smoke" in proc.stderr and "gone.vdb" in proc.stderr
    assert out.exists()


def _sun_down(stage, irradiance: float):
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(irradiance)
    sun.CreateAngleAttr(0.0)  # a delta light: its irradiance is its intensity
    sun.AddRotateXOp().Set(-90.0)  # emits along -Y
    return sun


def test_surface_inside_fog_is_lit_and_seen_through_it(tmp_path):
    """A Lambertian floor inside an absorbing fog box, lit by a sun straight down:
    L = rho / pi x E x exp(-sigma h_light) x exp(-sigma h_camera) (shadow ray by ratio
    tracking, camera ray by delta tracking)."""
    rho, irradiance, sigma = 0.8, math.pi, 0.5
    stage = new_stage(tmp_path / "room.usda")
    floor = quad(stage, "/World/Floor", size=8.0, y=0.0)
    bind(floor.GetPrim(), preview_material(stage, "/Looks/Floor", diffuseColor=(rho,) * 3,
                                           useSpecularWorkflow=1, specularColor=(0.0, 0.0, 0.0),
                                           roughness=1.0))
    _sun_down(stage, irradiance)
    _down_camera(stage, width=1.0)
    fog = volume(stage, "/World/Fog", {}, extent=((-3, -1.0, -3), (3, 1.0, 3)))
    bind(fog.GetPrim(), volume_material(stage, "/Looks/Fog", densityField="", densityScale=sigma,
                                        scatteringColor=(0.0, 0.0, 0.0),
                                        absorptionColor=(1.0, 1.0, 1.0)))
    result, spec, data = _render(tmp_path, stage, samples=64, max_depth=1)
    _check_mean(_channel(spec, data), rho * math.exp(-2 * sigma * 1.0), "floor in fog")


def test_single_scattering_of_a_sunlit_slab_matches_the_analytic_integral(tmp_path):
    """An isotropic scattering slab over black, sun straight down, camera straight down,
    single scattering only (max depth 1): L = E p sigma_s / (2 sigma_t) (1 - exp(-2
    sigma_t d)) with p = 1 / (4 pi)."""
    irradiance, d = 2.0, 0.4
    sigma_s, sigma_a = 1.5, 0.5
    stage = new_stage(tmp_path / "ss.usda")
    _sun_down(stage, irradiance)
    _down_camera(stage, width=1.0)
    slab = volume(stage, "/World/Slab", {}, extent=((-4, 0.0, -4), (4, d, 4)))
    bind(slab.GetPrim(), volume_material(stage, "/Looks/Slab", densityField="", densityScale=1.0,
                                         scatteringColor=(sigma_s,) * 3,
                                         absorptionColor=(sigma_a,) * 3))
    result, spec, data = _render(tmp_path, stage, samples=128, max_depth=1)
    sigma_t = sigma_s + sigma_a
    expected = irradiance / (4 * math.pi) * sigma_s / (2 * sigma_t) * (1 - math.exp(-2 * sigma_t * d))
    _check_mean(_channel(spec, data), expected, "single scattering")


@pytest.mark.parametrize("from_below", [True, False], ids=["forward", "backward"])
def test_henyey_greenstein_anisotropy_scatters_forward_for_positive_g(tmp_path, from_below):
    """Single scattering with g = 0.6. Sun from below, camera above: the light scatters
    by 0 degrees and every path is d long, L = E p(0) sigma_s d exp(-sigma_t d) with
    p(0) = (1 + g) / (4 pi (1 - g)^2). Sun from above: 180 degrees, p(180) = (1 - g) /
    (4 pi (1 + g)^2), and the integral of the backscattering slab."""
    irradiance, d, g = 2.0, 0.4, 0.6
    sigma_s, sigma_a = 1.5, 0.5
    stage = new_stage(tmp_path / "hg.usda")
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(irradiance)
    sun.CreateAngleAttr(0.0)
    sun.AddRotateXOp().Set(90.0 if from_below else -90.0)  # emits along +Y / -Y
    _down_camera(stage, width=1.0)
    slab = volume(stage, "/World/Slab", {}, extent=((-4, 0.0, -4), (4, d, 4)))
    bind(slab.GetPrim(), volume_material(stage, "/Looks/Slab", densityField="", densityScale=1.0,
                                         scatteringColor=(sigma_s,) * 3,
                                         absorptionColor=(sigma_a,) * 3, anisotropy=g))
    result, spec, data = _render(tmp_path, stage, samples=128, max_depth=1)
    sigma_t = sigma_s + sigma_a
    if from_below:
        p = (1 + g) / (4 * math.pi * (1 - g) ** 2)
        expected = irradiance * p * sigma_s * d * math.exp(-sigma_t * d)
    else:
        p = (1 - g) / (4 * math.pi * (1 + g) ** 2)
        expected = irradiance * p * sigma_s / (2 * sigma_t) * (1 - math.exp(-2 * sigma_t * d))
    _check_mean(_channel(spec, data), expected, "forward" if from_below else "backward")
