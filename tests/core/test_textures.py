"""Textures through the core's OpenImageIO TextureSystem (shading/textures.cpp): lookups
routed exactly (channels, scale and bias, wrap modes, transform2d, UDIM tiles), filtered
by the ray cone's footprint, bounded in memory, and falling back on files that cannot be
read. Scenes: a textured quad seen straight down (tests/core/textures.py), its emission
bound to the texture so that each pixel is the lookup itself."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes
from . import textures as tx

REPO = Path(__file__).resolve().parents[2]


def _quadrants(size: int, values) -> np.ndarray:
    """A (size, size, 4) image of four constant quadrants: values[0] top-left, [1]
    top-right, [2] bottom-left, [3] bottom-right (rows from the top)."""
    img = np.zeros((size, size, 4), np.float32)
    h = size // 2
    img[:h, :h], img[:h, h:], img[h:, :h], img[h:, h:] = values
    return img


QUADRANT_VALUES = [(0.25, 0.5, 0.75, 1.0), (1.0, 0.0, 0.5, 0.5), (0.0, 0.25, 1.0, 0.75), (0.5, 1.0, 0.0, 0.25)]


def _expected_quadrants(s: np.ndarray, t: np.ndarray, wrap: str) -> tuple[np.ndarray, np.ndarray]:
    """The quadrant texture's value at USD st under a wrap mode, and where it is defined
    away from region borders (a footprint there sees one value)."""
    if wrap == "repeat":
        u, v = s % 1.0, t % 1.0
    elif wrap == "mirror":
        u, v = (1 - np.abs(s % 2.0 - 1)), (1 - np.abs(t % 2.0 - 1))
    elif wrap == "clamp":
        u, v = np.clip(s, 0, 1), np.clip(t, 0, 1)
    else:
        u, v = s, t
    top = v >= 0.5  # USD t up: the image's top rows
    right = u >= 0.5
    index = np.where(top, np.where(right, 1, 0), np.where(right, 3, 2))
    out = np.array(QUADRANT_VALUES, np.float32)[index]
    if wrap == "black":
        outside = (s < 0) | (s > 1) | (t < 0) | (t > 1)
        out[outside] = 0
    return out, index


def _pixel_st(size: int, s_range, t_range):
    i = (np.arange(size) + 0.5) / size
    s = s_range[0] + i * (s_range[1] - s_range[0])
    t = t_range[0] + (1 - i) * (t_range[1] - t_range[0])
    return np.meshgrid(s, t)  # [row, column]


def _interior(st: np.ndarray, step: float) -> np.ndarray:
    """Pixels whose centre is at least two pixels from every region border (multiples of
    0.5 in st)."""
    d = np.abs(st / 0.5 - np.round(st / 0.5)) * 0.5
    return d >= 2 * step


@pytest.fixture
def point_lookups():
    """Every lookup a point lookup at the finest level (closest texel): the routing tests
    then compare texel values exactly. (Filtered lookups sum weighted texels: a constant
    comes back within an ulp.)"""
    limit = core.texture_stats()["cache_memory_limit_mb"]
    core.configure_textures(limit, filtering=False)
    yield
    core.configure_textures(limit, filtering=True)


@pytest.fixture(scope="module")
def quadrant_tx(tmp_path_factory) -> Path:
    return tx.write_texture(tmp_path_factory.mktemp("tex") / "quadrants.tx", _quadrants(64, QUADRANT_VALUES))


def _rgba(color: np.ndarray) -> np.ndarray:
    return color[..., :3]


def test_a_constant_texture_gives_the_pixels_of_the_constant_input(tmp_path):
    # Lit diffuse colour, through the full path tracer: every pixel, every bounce.
    value = (0.5, 0.25, 0.75)
    path = tx.write_texture(tmp_path / "constant.tx", np.broadcast_to(np.array(value + (1.0,), np.float32),
                                                                     (32, 32, 4)))

    def scene_with(program):
        scene = core.Scene()
        surface = scenes.lambert(value)
        m = scene.add_material(surface, program)
        floor = scene.add_material(scenes.lambert(0.5))
        points, tris, uvs = tx.uv_quad()
        mesh = scene.add_mesh(points, tris, np.full(2, m, np.uint32), uvs=uvs, primvars={"st": uvs})
        scene.add_instance(mesh, np.eye(4))
        wall = scene.add_mesh(*scenes.quad(4.0), np.full(2, floor, np.uint32))
        scene.add_instance(wall, scenes.rotate_x(90) @ scenes.translate(0, 0, -1))
        scene.add_light(core.Light(kind=core.LightKind.sphere, xform=scenes.translate(0.5, 2, 1), radius=0.2,
                                   radiance=(20, 20, 20)))
        scene.set_camera(core.Camera(xform=scenes.rotate_x(-30) @ scenes.translate(0, 1.5, 3), focal_length=35))
        scene.commit()
        return scene

    prog = tx.st_texture_program(path, "repeat", "repeat", input_name="diffuseColor")
    s = scenes.settings(24, 24, samples=4, max_depth=3, path_stream=0)
    textured = tx.render_color(scene_with(prog), s)
    constant = tx.render_color(scene_with(None), s)
    assert np.count_nonzero(textured[..., 0] > 0) > 100
    # OIIO's filters sum weighted texels, so a constant comes back within a rounding
    # (seen: 1 ulp) wherever the footprint is not a single texel; the paths are the same.
    rel = np.abs(textured - constant) / np.maximum(np.abs(constant), 1e-30)
    print(f"largest relative difference {rel.max():.2g}, pixels that differ {np.mean(rel > 0):.2%}")
    assert rel.max() < 1e-5


def test_a_constant_texture_gives_exactly_the_constant_on_texel_aligned_lookups(tmp_path, point_lookups):
    value = (0.5, 0.25, 0.75)
    path = tx.write_texture(tmp_path / "constant.tx", np.broadcast_to(np.array(value, np.float32), (32, 32, 3)))
    prog = tx.st_texture_program(path, "repeat", "repeat", input_name="diffuseColor")

    for scene_pair in [(tx.textured_quad_scene(prog, scenes.lambert(value)),
                        tx.textured_quad_scene(None, scenes.lambert(value)))]:
        for sc in scene_pair:
            sc.add_light(core.Light(kind=core.LightKind.distant, radiance=(3, 3, 3), angle=0,
                                       xform=scenes.rotate_x(-70)))
            sc.commit()
        a, b = (tx.render_color(sc, tx.point_settings(32, samples=2, max_depth=2)) for sc in scene_pair)
        assert a[..., 0].min() > 0
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("wrap", ["black", "clamp", "repeat", "mirror"])
def test_wrap_modes_route_each_lookup_to_its_texel(quadrant_tx, wrap, point_lookups):
    size, s_range, t_range = 48, (-1.0, 2.0), (-1.0, 2.0)
    scene = tx.textured_quad_scene(tx.st_texture_program(quadrant_tx, wrap, wrap), s_range=s_range, t_range=t_range)
    got = _rgba(tx.render_color(scene, tx.point_settings(size)))
    s, t = _pixel_st(size, s_range, t_range)
    want, _ = _expected_quadrants(s, t, wrap)
    step = 3.0 / size
    inside = _interior(s, step) & _interior(t, step)
    # Near the quad's st borders at 0 and 1 the black wrap's footprint sees black too.
    assert inside.sum() >= size * size // 4
    err = np.abs(got - want[..., :3])[inside]
    print(f"{wrap}: {inside.sum()} pixels, max |error| {err.max():.3g}")
    assert err.max() == 0


def test_metadata_wrap_takes_the_files_own_modes(tmp_path, point_lookups):
    # maketx wrote "black" into the file (tests/core/textures.py): outside [0, 1] is black.
    path = tx.write_texture(tmp_path / "q.tx", _quadrants(64, QUADRANT_VALUES))
    size, s_range = 48, (-1.0, 2.0)
    scene = tx.textured_quad_scene(tx.st_texture_program(path, "metadata", "metadata"), s_range=s_range,
                                   t_range=s_range)
    got = _rgba(tx.render_color(scene, tx.point_settings(size)))
    s, t = _pixel_st(size, s_range, s_range)
    want, _ = _expected_quadrants(s, t, "black")
    inside = _interior(s, 3.0 / size) & _interior(t, 3.0 / size)
    assert np.abs(got - want[..., :3])[inside].max() == 0


def test_scale_bias_and_channel_rules(tmp_path, point_lookups):
    size = 16
    scale, bias = (2.0, 0.5, -1.0, 1.0), (-0.25, 0.125, 1.0, 0.0)
    for channels in (1, 2, 3, 4):
        img = np.broadcast_to(np.array([0.5, 0.25, 0.75, 1.0][:channels], np.float32), (16, 16, channels))
        path = tx.write_texture(tmp_path / f"c{channels}.tx", img)
        # The rgb and the alpha both, through two bindings: emission from rgb, and alpha
        # as opacity would be invisible, so a second texture op feeds a's scaled value
        # into the emission's blue instead (component 3 -> bound at 1).
        prog = core.ShadingProgram()
        tex = prog.add_texture(str(path), "clamp", "clamp")
        prog.primvar(0, "st", (0, 0, 0, 0))
        prog.texture(1, 0, tex, scale, bias, (9, 9, 9, 9))
        prog.bind("emissiveColor", 1, 0)
        got_rgb = _rgba(tx.render_color(tx.textured_quad_scene(prog), tx.point_settings(size)))
        prog2 = core.ShadingProgram()
        tex2 = prog2.add_texture(str(path), "clamp", "clamp")
        prog2.primvar(0, "st", (0, 0, 0, 0))
        prog2.texture(1, 0, tex2, scale, bias, (9, 9, 9, 9))
        prog2.bind("emissiveColor", 1, 1)  # (g, b, a)
        got_gba = _rgba(tx.render_color(tx.textured_quad_scene(prog2), tx.point_settings(size)))
        v = [0.5, 0.25, 0.75, 1.0]
        rgba = {1: (v[0], v[0], v[0], 1.0), 2: (v[0], v[0], v[0], v[1]), 3: (v[0], v[1], v[2], 1.0),
                4: tuple(v)}[channels]
        want = np.array(rgba, np.float32) * np.array(scale, np.float32) + np.array(bias, np.float32)
        assert np.all(got_rgb == want[:3]), (channels, got_rgb[0, 0], want)
        assert np.all(got_gba == want[1:]), (channels, got_gba[0, 0], want)


def test_transform2d_rotates_scales_and_translates_st(quadrant_tx, point_lookups):
    # st' = translation + R(90) (scale * st): a quarter turn about the origin, halved,
    # then moved by (0.75, 0.25): st' = (0.75 - 0.5 t, 0.25 + 0.5 s).
    size = 48
    prog = tx.st_texture_program(quadrant_tx, "black", "black", transform=(90.0, (0.5, 0.5), (0.75, 0.25)))
    got = _rgba(tx.render_color(tx.textured_quad_scene(prog), tx.point_settings(size)))
    s, t = _pixel_st(size, (0, 1), (0, 1))
    s2, t2 = 0.75 - 0.5 * t, 0.25 + 0.5 * s
    want, _ = _expected_quadrants(s2, t2, "black")
    inside = _interior(s2, 0.5 / size * 2) & _interior(t2, 0.5 / size * 2)
    assert inside.sum() > 200
    assert np.abs(got - want[..., :3])[inside].max() == 0


def test_udim_tiles_route_by_st(tmp_path, point_lookups):
    # Tiles 1001 (s 0..1, t 0..1), 1002 (s 1..2) and 1011 (t 1..2); 1012 is missing and
    # gives the fallback.
    colours = {1001: (1.0, 0.0, 0.0), 1002: (0.0, 1.0, 0.0), 1011: (0.0, 0.0, 1.0)}
    for tile, c in colours.items():
        tx.write_texture(tmp_path / f"albedo.{tile}.tx", np.broadcast_to(np.array(c, np.float32), (16, 16, 3)))
    prog = tx.st_texture_program(tmp_path / "albedo.<UDIM>.tx", fallback=(0.5, 0.5, 0.5, 1))
    size = 16
    scene = tx.textured_quad_scene(prog, s_range=(0, 2), t_range=(0, 2))
    got = _rgba(tx.render_color(scene, tx.point_settings(size)))
    h = size // 2
    # Image rows from the top: t 2..1 is the top half.
    assert np.all(got[h:, :h] == colours[1001])
    assert np.all(got[h:, h:] == colours[1002])
    assert np.all(got[:h, :h] == colours[1011])
    assert np.all(got[:h, h:] == 0.5)


def _checker(size: int, squares: int) -> np.ndarray:
    i = np.arange(size) * squares // size
    c = ((i[:, None] + i[None, :]) % 2).astype(np.float32)
    return np.repeat(c[:, :, None], 3, axis=2)


def test_a_checker_floor_at_grazing_angles_converges_with_filtering(tmp_path):
    # A 256-square checker over a floor running to the horizon. The reference integrates
    # each pixel with 256 point lookups (filtering off); 4 filtered samples per pixel
    # should be close to it, 4 point-sampled ones (what the renderer did without ray
    # cones) measurably further.
    path = tx.write_texture(tmp_path / "checker.tx", _checker(1024, 256))
    scene = core.Scene()
    m = scene.add_material(tx.emissive_black(), tx.st_texture_program(path, "repeat", "repeat"))
    points, tris = scenes.quad(40.0)
    uvs = np.array([[((points[i][0] + 20) / 40 * 4, (points[i][2] + 20) / 40 * 4) for i in tri] for tri in tris],
                   np.float32)
    mesh = scene.add_mesh(points, tris, np.full(2, m, np.uint32), uvs=uvs, primvars={"st": uvs})
    scene.add_instance(mesh, np.eye(4))
    scene.set_camera(core.Camera(xform=scenes.rotate_x(-8) @ scenes.translate(0, 0.6, 19), focal_length=30))
    scene.commit()
    limit = core.texture_stats()["cache_memory_limit_mb"]

    def render(samples, filtering):
        core.configure_textures(limit, filtering=filtering)
        try:
            s = core.RenderSettings(width=48, height=32, samples=samples, max_depth=1, filter="box", filter_width=1.0)
            return tx.render_color(scene, s)
        finally:
            core.configure_textures(limit, filtering=True)

    reference = render(256, False)
    floor = reference[..., 3] > 0
    assert floor.sum() > 48 * 10
    filtered, point = render(4, True), render(4, False)
    err_filtered = float(np.sqrt(np.mean((filtered - reference)[..., 0][floor] ** 2)))
    err_point = float(np.sqrt(np.mean((point - reference)[..., 0][floor] ** 2)))
    print(f"RMS error against 256 point samples per pixel: filtered 4 spp {err_filtered:.4f}, "
          f"point-sampled 4 spp {err_point:.4f}")
    assert err_filtered < 0.6 * err_point


_MEMORY_SCRIPT = r"""
import json, resource, sys
import numpy as np
from tessera.renderer import _core as core
from tests.core import textures as tx
path, limit, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
core.configure_textures(limit, filtering=False)  # point lookups: every level-0 tile is read
def rss_kb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() // 1024
# Peak RSS counts from here: Linux resets the high-water mark on clear_refs 5. The scene is
# made after it: a resident file is read when its program is made.
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
before = rss_kb()
scene = tx.textured_quad_scene(tx.st_texture_program(path, "repeat", "repeat"))
image = tx.render_color(scene, tx.point_settings(96, samples=4))
# The high-water mark since the reset (getrusage's ru_maxrss ignores the reset).
after = next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM"))
np.save(out, image)
stats = core.texture_stats()
print(json.dumps({"rss_before_kb": before, "rss_after_kb": after, "rss_end_kb": rss_kb(), "stats": stats}))
"""


def _render_in_subprocess(path: Path, limit_mb: float, out: Path, resident: bool = True) -> dict:
    env = {**os.environ, **({} if resident else {"TESSERA_TEXTURE_RESIDENT": "0"})}
    r = subprocess.run([sys.executable, "-c", _MEMORY_SCRIPT, str(path), str(limit_mb), str(out)], cwd=REPO,
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_textures_four_times_the_cache_render_the_same_with_bounded_memory(tmp_path):
    # A 2048^2 RGB float texture: 48 MB at level 0 (64 MB with its MIP levels), read
    # through a 12 MB cache and through a 1 GB one (the TextureSystem in both: with 1 GB
    # it would be resident, the next test).
    rng = np.random.default_rng(7)
    img = rng.random((2048, 2048, 3), dtype=np.float32)
    path = tx.write_texture(tmp_path / "big.tx", img)
    texture_mb = img.nbytes / 2**20
    small = _render_in_subprocess(path, texture_mb / 4, tmp_path / "small.npy", resident=False)
    large = _render_in_subprocess(path, 1024, tmp_path / "large.npy", resident=False)
    grow_small = (small["rss_after_kb"] - small["rss_before_kb"]) / 1024
    grow_large = (large["rss_after_kb"] - large["rss_before_kb"]) / 1024
    print(f"texture {texture_mb:.0f} MB; cache {texture_mb / 4:.0f} MB: peak RSS grew {grow_small:.1f} MB, "
          f"cache in use {small['stats']['cache_memory_bytes'] / 2**20:.1f} MB, read "
          f"{small['stats']['bytes_read'] / 2**20:.0f} MB, hit rate {small['stats']['hit_rate']:.3f}; "
          f"cache 1 GB: peak RSS grew {grow_large:.1f} MB, read {large['stats']['bytes_read'] / 2**20:.0f} MB")
    assert np.load(tmp_path / "small.npy").tobytes() == np.load(tmp_path / "large.npy").tobytes()
    assert small["stats"]["cache_memory_bytes"] <= (texture_mb / 4) * 2**20 * 1.1
    # The small cache re-reads tiles it evicted, and its process stays well under the texture.
    assert small["stats"]["bytes_read"] > large["stats"]["bytes_read"]
    assert grow_small < 0.6 * texture_mb
    assert grow_large > 0.8 * texture_mb


def test_a_4k_8bit_map_four_times_the_cache_renders_the_same_resident_and_through_the_cache(tmp_path):
    # A 4096^2 RGBA 8-bit map: 64 MB at level 0, 85 MB with its levels (341 MB as float).
    # Through a 16 MB cache (resident budget 4 MB: the TextureSystem samples it) and a
    # 1 GB one (budget 256 MB, 128 MB a file: resident, read from the file in its own
    # precision, no tile through the cache): the same image, and the resident process
    # grows by the 8-bit pyramid, not by a float copy or a cache full of tiles beside it.
    rng = np.random.default_rng(9)
    img = rng.integers(0, 256, (4096, 4096, 4), dtype=np.uint8).astype(np.float32) / 255
    path = tx.write_texture(tmp_path / "big8.tx", img, fmt="uint8")
    del img
    texture_mb = 4096 * 4096 * 4 / 2**20
    pyramid_mb = sum((4096 >> k) ** 2 for k in range(13)) * 4 / 2**20
    small = _render_in_subprocess(path, texture_mb / 4, tmp_path / "small.npy")
    large = _render_in_subprocess(path, 1024, tmp_path / "large.npy")
    grow_small = (small["rss_after_kb"] - small["rss_before_kb"]) / 1024
    grow_large = (large["rss_after_kb"] - large["rss_before_kb"]) / 1024
    print(f"texture {texture_mb:.0f} MB ({pyramid_mb:.1f} MB with levels); cache {texture_mb / 4:.0f} MB: "
          f"resident {small['stats']['resident_bytes'] / 2**20:.1f} MB, peak RSS grew {grow_small:.1f} MB, cache "
          f"in use {small['stats']['cache_memory_bytes'] / 2**20:.1f} MB; cache 1 GB: resident "
          f"{large['stats']['resident_bytes'] / 2**20:.1f} MB, peak RSS grew {grow_large:.1f} MB, cache in use "
          f"{large['stats']['cache_memory_bytes'] / 2**20:.1f} MB")
    assert np.load(tmp_path / "small.npy").tobytes() == np.load(tmp_path / "large.npy").tobytes()
    assert small["stats"]["resident_textures"] == 0
    assert small["stats"]["cache_memory_bytes"] <= (texture_mb / 4) * 2**20 * 1.1
    assert grow_small < 0.6 * texture_mb
    assert large["stats"]["resident_textures"] == 1
    assert large["stats"]["resident_bytes"] == round(pyramid_mb * 2**20)
    assert large["stats"]["cache_memory_bytes"] < 0.05 * pyramid_mb * 2**20
    assert 0.9 * pyramid_mb < grow_large < 1.3 * pyramid_mb


@pytest.mark.parametrize("kind", ["missing", "corrupt", "unsupported"])
def test_unreadable_textures_give_the_fallback(tmp_path, kind, capfd):
    path = tmp_path / "bad.tx"
    if kind == "corrupt":
        good = tx.write_texture(tmp_path / "good.tx", np.ones((64, 64, 3), np.float32))
        data = good.read_bytes()
        path.write_bytes(data[:200] + bytes(len(data) - 200))
    elif kind == "unsupported":
        path = tmp_path / "notes.txt"
        path.write_text("not an image\n")
    prog = tx.st_texture_program(path, fallback=(0.25, 0.5, 0.75, 1))
    got = _rgba(tx.render_color(tx.textured_quad_scene(prog), tx.point_settings(16)))
    assert np.all(got == (0.25, 0.5, 0.75))
    err = capfd.readouterr().err
    assert err.count("using the fallback") <= 1 and str(path.name) in err


def test_texture_stats_count_the_lookups(quadrant_tx):
    before = core.texture_stats()
    scene = tx.textured_quad_scene(tx.st_texture_program(quadrant_tx, "repeat", "repeat"))
    tx.render_color(scene, tx.point_settings(16))
    after = core.texture_stats()
    assert set(after) >= {"files_opened", "cache_memory_bytes", "bytes_read", "tile_lookups", "tile_misses",
                          "hit_rate", "lookups", "cache_memory_limit_mb", "peak_tiles"}
    assert after["lookups"] - before["lookups"] >= 16 * 16
    assert after["files_opened"] >= 1 and 0 <= after["hit_rate"] <= 1
