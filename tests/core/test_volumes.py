"""Volumes in the core: transmittance, emission and scattering against analytic answers,
VDB grids written by the test (nothing downloaded), tile identity with volumes.

Means are checked within Z = 5 standard errors from the pixels' spread (a false failure
is rarer than 6e-7 per check)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes


def _backlit_scene(add_volume, samples=256, size=8, max_depth=0, backdrop=1.0, filter_width=1e-3):
    """Orthographic camera looking down (-Y) through the volume at an emissive plane; the
    box filter's default width of 1e-3 pixel puts every sample at its pixel's centre."""
    scene = core.Scene()
    glow = scene.add_material(core.PreviewSurface(diffuse_color=(0, 0, 0), emissive_color=(backdrop,) * 3))
    points, tris = scenes.quad(20.0)
    scenes.add_mesh(scene, points, tris, glow)
    add_volume(scene)
    scene.set_camera(scenes.looking_down_camera(5.0, aperture=10.0))  # 1 x 1 scene units
    scene.commit()
    s = scenes.settings(size, size, samples=samples, max_depth=max_depth, filter="box", filter_width=filter_width)
    return scenes.render(scene, s, ["color", "volume"])


def _binomial_check(values: np.ndarray, expected: np.ndarray, n: int) -> None:
    """Pixel estimates of a probability (delta tracking passes or stops each sample)."""
    sigma = np.sqrt(np.maximum(expected * (1 - expected), 1e-4) / n)
    z = np.abs(values - expected) / sigma
    # The largest of 64 pixels' |z| under 5.5: a false failure is rarer than 3e-6.
    assert z.max() < 5.5, (z.max(), values.ravel()[:8], expected.ravel()[:8])
    # and on average, far tighter
    assert abs((values - expected).mean()) < 5 * sigma.mean() / math.sqrt(values.size)


def test_homogeneous_slab_transmittance_is_beer_lambert():
    sigma, depth = 1.3, 0.8
    box = ((-2.0, 0.5, -2.0), (2.0, 0.5 + depth, 2.0))
    shader = core.VolumeShader(density=sigma, scattering=(0, 0, 0), absorption=(1, 1, 1))
    r = _backlit_scene(lambda s: s.add_volume(shader, np.eye(4), bounds=box), samples=512)
    t = r.aovs["color"][..., 0]
    _binomial_check(t, np.full_like(t, math.exp(-sigma * depth)), 512)


def test_chromatic_absorption_is_unbiased_per_channel():
    depth = 1.0
    sigma = np.array([0.3, 1.0, 2.5])
    box = ((-2.0, 0.5, -2.0), (2.0, 0.5 + depth, 2.0))
    shader = core.VolumeShader(density=1.0, scattering=(0, 0, 0), absorption=tuple(sigma))
    n = 1024
    r = _backlit_scene(lambda s: s.add_volume(shader, np.eye(4), bounds=box), samples=n)
    rgb = r.aovs["color"][..., :3].reshape(-1, 3).mean(axis=0)
    expected = np.exp(-sigma * depth)
    # Spectral tracking's estimates are weighted, not binary: compare means with a
    # tolerance from the spread over pixels.
    per_pixel = r.aovs["color"][..., :3].reshape(-1, 3)
    stderr = per_pixel.std(axis=0, ddof=1) / math.sqrt(per_pixel.shape[0])
    assert np.all(np.abs(rgb - expected) < 5 * stderr), (rgb, expected, stderr)


def _smooth_density(n=24, seed=3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, n)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    d = np.zeros_like(X)
    for _ in range(4):
        c = rng.uniform(0.3, 0.7, 3)
        d += 2.0 * np.exp(-((X - c[0]) ** 2 + (Y - c[1]) ** 2 + (Z - c[2]) ** 2) / 0.03)
    d[d < 0.05] = 0
    return d.astype(np.float32)


def _trilinear(dense, p):
    """Trilinear lookup at index positions p (N, 3), zero outside: OpenVDB's BoxSampler."""
    i0 = np.floor(p).astype(int)
    f = p - i0
    out = np.zeros(len(p))
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                idx = i0 + (dx, dy, dz)
                ok = np.all((idx >= 0) & (idx < dense.shape), axis=1)
                w = ((f[:, 0] if dx else 1 - f[:, 0]) * (f[:, 1] if dy else 1 - f[:, 1])
                     * (f[:, 2] if dz else 1 - f[:, 2]))
                vals = np.zeros(len(p))
                vals[ok] = dense[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
                out += w * vals
    return out


def test_heterogeneous_vdb_transmittance_matches_numerical_ray_march(tmp_path):
    dense = _smooth_density()
    voxel, origin = 0.05, np.array([-0.6, 0.3, -0.6])
    path = str(tmp_path / "blob.vdb")
    core.write_vdb(path, [("density", dense, voxel, tuple(origin))])
    grid = core.load_vdb_grid(path, "density")
    assert grid.active_voxels == int((dense != 0).sum())
    scale = 3.0
    shader = core.VolumeShader(density=scale, scattering=(0, 0, 0), absorption=(1, 1, 1))
    n, size = 512, 8
    r = _backlit_scene(lambda s: s.add_volume(shader, np.eye(4), density=grid), samples=n, size=size)
    # Pixel centres of the 1x1 orthographic view, rays straight down.
    xs = (np.arange(size) + 0.5) / size - 0.5
    expected = np.zeros((size, size))
    ys = np.linspace(0, 3, 6001)
    for row in range(size):
        for col in range(size):
            x, z = xs[col], xs[row]  # image up is world -Z for this camera, so rows run along +Z
            pts = np.stack([np.full_like(ys, x), ys, np.full_like(ys, z)], 1)
            density = _trilinear(dense, (pts - origin) / voxel)
            expected[row, col] = math.exp(-scale * np.trapezoid(density, ys))
    assert expected.min() < 0.6  # the test sees real attenuation
    _binomial_check(r.aovs["color"][..., 0], expected, n)


def test_volume_furnace_albedo_one_leaves_dome_radiance_unchanged(tmp_path):
    dense = _smooth_density(seed=5)
    path = str(tmp_path / "cloud.vdb")
    core.write_vdb(path, [("density", dense, 0.08, (-1.0, -1.0, -1.0))])
    grid = core.load_vdb_grid(path, "density")
    scene = core.Scene()
    scene.add_volume(core.VolumeShader(density=8.0, scattering=(1, 1, 1), anisotropy=0.4), np.eye(4), density=grid)
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(0.6, 0.6, 0.6), camera_visible=True))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 0, 4), focal_length=50))
    scene.commit()
    r = scenes.render(scene, scenes.settings(24, 24, samples=64, max_depth=256), ["color", "volume"])
    rgb = r.aovs["color"][..., :3]
    stderr = rgb.std(ddof=1) / math.sqrt(rgb.size)
    assert abs(rgb.mean() - 0.6) < 5 * stderr, (rgb.mean(), stderr)
    assert r.aovs["volume"][..., 0].max() > 0.3  # the volume was really seen
    assert r.aovs["color"][..., 3].max() > 0.5


def test_emission_only_volume_matches_analytic_integral():
    sigma_a, depth, Le = 0.9, 1.2, 2.0
    box = ((-2.0, 0.5, -2.0), (2.0, 0.5 + depth, 2.0))
    shader = core.VolumeShader(density=sigma_a, scattering=(0, 0, 0), absorption=(1, 1, 1), emission=(Le, Le, Le))
    r = _backlit_scene(lambda s: s.add_volume(shader, np.eye(4), bounds=box), samples=512, backdrop=0.0)
    L = r.aovs["color"][..., 0]
    expected = Le * (1 - math.exp(-sigma_a * depth))
    stderr = L.std(ddof=1) / math.sqrt(L.size)
    assert abs(L.mean() - expected) < 5 * stderr, (L.mean(), expected, stderr)
    np.testing.assert_allclose(r.aovs["volume"][..., 0], L)  # all of it is volume light


def test_blackbody_emission_from_a_temperature_field(tmp_path):
    n, voxel, density_scale = 8, 0.5, 0.5
    dens = np.full((n, n, n), 1.0, np.float32)
    # The temperature grid reaches a voxel beyond the density's on every side, so the
    # temperature is a constant 2 (x1000 K by temperature_scale) wherever there is medium.
    temp = np.full((n + 2, n + 2, n + 2), 2.0, np.float32)
    path = str(tmp_path / "fire.vdb")
    core.write_vdb(path, [("density", dens, voxel, (-2.0, 0.5, -2.0)),
                          ("temperature", temp, voxel, (-2.5, 0.0, -2.5))])
    table = np.array([[0, 0, 0], [1.0, 0.5, 0.25]], np.float32)  # 0 K .. 4000 K, linear
    shader = core.VolumeShader(density=density_scale, scattering=(0, 0, 0), absorption=(1, 1, 1),
                               blackbody=2.0, temperature_scale=1000.0)

    def add(s):
        s.set_blackbody_table(table, 4000.0)
        s.add_volume(shader, np.eye(4), density=core.load_vdb_grid(path, "density"),
                     temperature=core.load_vdb_grid(path, "temperature"))

    r = _backlit_scene(add, samples=64, backdrop=0.0)
    per_pixel = r.aovs["color"][..., :3].reshape(-1, 3).astype(np.float64)
    # Le = blackbody x table(2000 K) = 2 x (0.5, 0.25, 0.125), emitted sigma_a Le per unit
    # length: L = Le (1 - exp(-tau)). The ray crosses 7 voxel spacings of density 1 plus
    # the trilinear ramp of half a voxel on each face: tau = 0.5 x 0.5 x (7 + 1) = 2.
    tau = density_scale * voxel * (n - 1 + 1)
    expected = 2.0 * table[1] * 0.5 * (1 - math.exp(-tau))
    stderr = per_pixel.std(axis=0, ddof=1) / math.sqrt(per_pixel.shape[0])
    # Z = 5 over the three channels: a false failure is rarer than 2e-6.
    assert np.all(np.abs(per_pixel.mean(axis=0) - expected) <= 5 * stderr + 1e-6), \
        (per_pixel.mean(axis=0), expected, stderr)


def _lit_cloud(tmp_path, floor: bool = False) -> core.Scene:
    dense = _smooth_density(seed=9)
    path = str(tmp_path / "c.vdb")
    core.write_vdb(path, [("density", dense, 0.08, (-1.0, -1.0, -1.0))])
    scene = core.Scene()
    scene.add_volume(core.VolumeShader(density=5.0, scattering=(0.8, 0.7, 0.6), absorption=(0.1, 0.2, 0.3)),
                     scenes.translate(0.2, 0, 0), density=core.load_vdb_grid(path, "density"))
    if floor:  # a Lambert floor under the cloud: surfaces and media on one path
        points, tris = scenes.quad(6.0)
        scenes.add_mesh(scene, points, tris, scene.add_material(scenes.lambert(0.6)),
                        xform=scenes.translate(0, -0.6, 0))
    scene.add_light(core.Light(kind=core.LightKind.distant, xform=scenes.rotate_x(-40), radiance=(3, 3, 3),
                               angle=2.0, normalize=True))
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(0.2, 0.25, 0.3), camera_visible=True))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 0, 4), focal_length=50))
    scene.commit()
    return scene


def test_the_path_stream_gives_the_bits_of_one_path_at_a_time_with_volumes(tmp_path):
    # By default such a scene renders one path at a time (the stream has no lane vertices
    # for it); forced, the stream takes every vertex lane by lane, with the same bits.
    scene = _lit_cloud(tmp_path, floor=True)
    aovs = ["color", "volume", "depth", "albedo"]
    runs = [scenes.render(scene, scenes.settings(24, 18, samples=6, max_depth=6, path_stream=ps), aovs)
            for ps in (-1, 0, 1)]
    assert np.any(runs[0].aovs["volume"] > 0) and np.any(np.isfinite(runs[0].aovs["depth"]))  # cloud and floor
    for r in runs[1:]:
        for aov in aovs:
            np.testing.assert_array_equal(r.aovs[aov], runs[0].aovs[aov], err_msg=aov)


def test_tiles_with_volumes_are_bit_identical(tmp_path):
    scene = _lit_cloud(tmp_path)
    s = scenes.settings(30, 22, samples=4, max_depth=8)
    full = scenes.render(scene, s, ["color", "volume"])
    for window in [(0, 0, 13, 22), (13, 0, 30, 9), (13, 9, 30, 22)]:
        x0, y0, x1, y1 = window
        tile = scenes.render(scene, s, ["color", "volume"], window=window)
        for aov in ("color", "volume"):
            np.testing.assert_array_equal(tile.aovs[aov], full.aovs[aov][y0:y1, x0:x1])


def test_bad_grids_are_reported(tmp_path):
    path = str(tmp_path / "g.vdb")
    core.write_vdb(path, [("density", np.ones((2, 2, 2), np.float32), 1.0, (0, 0, 0)),
                          ("vel", np.ones((2, 2, 2, 3), np.float32), 1.0, (0, 0, 0))])
    with pytest.raises(FileNotFoundError, match="missing.vdb"):
        core.load_vdb_grid(str(tmp_path / "missing.vdb"), "density")
    with pytest.raises(KeyError, match="it has: density, vel"):
        core.load_vdb_grid(path, "temperature")
    scene = core.Scene()
    with pytest.raises(ValueError, match="must hold floats"):
        scene.add_volume(core.VolumeShader(), np.eye(4), density=core.load_vdb_grid(path, "vel"))
    empty = str(tmp_path / "empty.vdb")
    core.write_vdb(empty, [("density", np.zeros((2, 2, 2), np.float32), 1.0, (0, 0, 0))])
    with pytest.raises(ValueError, match="empty"):
        core.load_vdb_grid(empty, "density")


def test_nan_voxels_are_counted_and_emptied(tmp_path):
    """NaN voxels on screen are empty (density 0), so the backdrop shows through them."""
    voxel, origin = 0.125, np.array([-0.6875, 1.0, -0.6875])  # voxel centres over pixel centres
    d = np.ones((12, 4, 12), np.float32)
    d[2, :, 9] = np.nan  # a column through the slab: its pixel sees no medium at all
    d[8, 1, 4] = np.nan  # one voxel: its pixel's ray loses one voxel of optical depth
    path = str(tmp_path / "nan.vdb")
    core.write_vdb(path, [("density", d, voxel, tuple(origin))])
    grid = core.load_vdb_grid(path, "density")
    assert grid.nan_voxels == 5
    assert grid.max_value == 1.0
    scale, n, size = 6.0, 512, 8
    shader = core.VolumeShader(density=scale, scattering=(0, 0, 0), absorption=(1, 1, 1))
    # A box filter one pixel wide: each sample is a Bernoulli trial of the transmittance
    # at a uniform point of its pixel, so the pixel estimates the footprint's mean.
    r = _backlit_scene(lambda s: s.add_volume(shader, np.eye(4), density=grid), samples=n, size=size,
                       filter_width=1.0)
    assert r.nan_count == 0
    # Expected: the grid with its NaN voxels set to 0, integrated along each ray and
    # averaged over 8 x 8 rays of each pixel. Along a vertical ray trilinear density is
    # piecewise linear between voxel centres, so the trapezoid rule on those is exact.
    emptied = np.nan_to_num(d, nan=0.0)
    sub = 8
    xs = (np.arange(size * sub) + 0.5) / (size * sub) - 0.5
    ys = origin[1] + voxel * np.arange(-1, d.shape[1] + 1)
    t = np.zeros((size * sub, size * sub))
    for row in range(size * sub):
        pts = np.stack([np.repeat(xs, len(ys)), np.tile(ys, len(xs)), np.full(len(xs) * len(ys), xs[row])], 1)
        optical = np.trapezoid(_trilinear(emptied, (pts - origin) / voxel).reshape(len(xs), len(ys)), ys, axis=1)
        t[row] = np.exp(-scale * optical)
    expected = t.reshape(size, sub, size, sub).mean(axis=(1, 3))
    # The emptied voxels decide the pixels: the clear column's is far brighter than the
    # slab's, the single voxel's brighter too.
    slab = expected[4, 4]
    assert expected[7, 0] > 0.25 > 0.06 > slab and expected[2, 6] > slab + 0.02
    _binomial_check(r.aovs["color"][..., 0], expected, n)


def test_set_volume_replaces_and_empties_a_volume_in_place():
    sigma, depth = 1.0, 0.8
    box = ((-2.0, 0.5, -2.0), (2.0, 0.5 + depth, 2.0))
    absorbing = core.VolumeShader(density=sigma, scattering=(0, 0, 0), absorption=(1, 1, 1))
    scene = core.Scene()
    glow = scene.add_material(core.PreviewSurface(diffuse_color=(0, 0, 0), emissive_color=(1, 1, 1)))
    points, tris = scenes.quad(20.0)
    scenes.add_mesh(scene, points, tris, glow)
    v = scene.add_volume(absorbing, np.eye(4), bounds=box)
    scene.set_camera(scenes.looking_down_camera(5.0, aperture=10.0))
    scene.commit()
    s = scenes.settings(8, 8, samples=256, max_depth=0, filter="box", filter_width=1e-3)
    before = scenes.render(scene, s).aovs["color"][..., 0]
    _binomial_check(before, np.full_like(before, math.exp(-sigma * depth)), 256)
    thicker = core.VolumeShader(density=2 * sigma, scattering=(0, 0, 0), absorption=(1, 1, 1))
    scene.set_volume(v, thicker, np.eye(4), bounds=box)
    after = scenes.render(scene, s).aovs["color"][..., 0]
    _binomial_check(after, np.full_like(after, math.exp(-2 * sigma * depth)), 256)
    scene.set_volume(v, core.VolumeShader(), np.eye(4))  # neither grid nor bounds: empty
    assert np.all(scenes.render(scene, s).aovs["color"][..., 0] == 1.0)
    assert scene.volume_count == 1


def test_a_truncated_vdb_file_is_a_value_error_at_every_cut(tmp_path):
    """Cut a real file at many lengths: each cut is reported as an unreadable file
    (ValueError naming it), never as out of memory or as a grid the file does not have,
    unless the cut took nothing the grid needs (it then reads whole: its last byte, here)."""
    whole = tmp_path / "whole.vdb"
    core.write_vdb(str(whole), [("density", _smooth_density(seed=3), 0.08, (-1.0, -1.0, -1.0))])
    expected = core.load_vdb_grid(str(whole), "density").active_voxels
    data = whole.read_bytes()
    read_whole = []
    for i, length in enumerate(sorted({*np.linspace(0, len(data) - 1, 40).astype(int), 8, 64, 256})):
        cut = tmp_path / f"cut{i}.vdb"
        cut.write_bytes(data[:length])
        try:
            grid = core.load_vdb_grid(str(cut), "density")
        except ValueError as e:
            assert f"cut{i}.vdb" in str(e)
            continue
        assert grid.active_voxels == expected, (length, grid.active_voxels)
        read_whole.append(length)
    assert read_whole in ([], [len(data) - 1]), read_whole
