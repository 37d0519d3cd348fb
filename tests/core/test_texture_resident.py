"""Resident textures (shading/texture_resident.*): small files held whole in memory and
sampled without OpenImageIO's TextureSystem. Point lookups return the very texels the
TextureSystem does (every wrap mode); filtered lookups come as close to a supersampled
reference as the TextureSystem's; the budget (a quarter of the cache limit) decides which
files qualify, and programs reading one file share one copy."""

from __future__ import annotations

import gc
import shutil

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes
from . import textures as tx


def _through_the_texture_system(make):
    """`make()` with no resident budget left: the textures it opens go through the
    TextureSystem (the budget is a quarter of the cache limit)."""
    limit = core.texture_stats()["cache_memory_limit_mb"]
    core.configure_textures(1e-4)
    try:
        return make()
    finally:
        core.configure_textures(limit)


def _random_texture(path, size=96, channels=4, seed=3):
    rng = np.random.default_rng(seed)
    return tx.write_texture(path, rng.random((size, size, channels), dtype=np.float32))


@pytest.mark.parametrize("wrap", ["black", "clamp", "repeat", "mirror"])
def test_point_lookups_return_the_texture_systems_texels(tmp_path, wrap):
    resident_path = _random_texture(tmp_path / "a.tx")
    system_path = shutil.copy(resident_path, tmp_path / "b.tx")
    before = core.texture_stats()["resident_textures"]
    resident = tx.textured_quad_scene(tx.st_texture_program(resident_path, wrap, wrap), s_range=(-1.3, 2.1),
                                      t_range=(-0.7, 1.9))
    assert core.texture_stats()["resident_textures"] == before + 1
    system = _through_the_texture_system(lambda: tx.textured_quad_scene(
        tx.st_texture_program(system_path, wrap, wrap), s_range=(-1.3, 2.1), t_range=(-0.7, 1.9)))
    assert core.texture_stats()["resident_textures"] == before + 1
    limit = core.texture_stats()["cache_memory_limit_mb"]
    core.configure_textures(limit, filtering=False)
    try:
        a = tx.render_color(resident, tx.point_settings(64))
        b = tx.render_color(system, tx.point_settings(64))
    finally:
        core.configure_textures(limit, filtering=True)
    assert np.count_nonzero(a[..., :3]) > 1000  # the quad is seen, not black
    assert a.tobytes() == b.tobytes()


def _checker(size: int, squares: int) -> np.ndarray:
    i = np.arange(size) * squares // size
    c = ((i[:, None] + i[None, :]) % 2).astype(np.float32)
    return np.repeat(c[:, :, None], 3, axis=2)


def test_filtered_lookups_at_grazing_angles_match_a_supersampled_reference(tmp_path):
    # A 128-square checker (512 texels, resident) over a floor running to the horizon; the
    # reference integrates each pixel with 256 point lookups. 4 filtered samples per pixel
    # through the resident sampler: no further from it than the TextureSystem's filter, and
    # well under the error of 4 point-sampled ones.
    resident_path = tx.write_texture(tmp_path / "checker.tx", _checker(512, 128))
    system_path = shutil.copy(resident_path, tmp_path / "checker_b.tx")

    def floor_scene(path):
        scene = core.Scene()
        m = scene.add_material(tx.emissive_black(), tx.st_texture_program(path, "repeat", "repeat"))
        points, tris = scenes.quad(40.0)
        uvs = np.array([[((points[i][0] + 20) / 40 * 4, (points[i][2] + 20) / 40 * 4) for i in tri]
                        for tri in tris], np.float32)
        mesh = scene.add_mesh(points, tris, np.full(2, m, np.uint32), uvs=uvs, primvars={"st": uvs})
        scene.add_instance(mesh, np.eye(4))
        scene.set_camera(core.Camera(xform=scenes.rotate_x(-8) @ scenes.translate(0, 0.6, 19), focal_length=30))
        scene.commit()
        return scene

    before = core.texture_stats()["resident_textures"]
    resident = floor_scene(resident_path)
    assert core.texture_stats()["resident_textures"] == before + 1
    system = _through_the_texture_system(lambda: floor_scene(system_path))
    limit = core.texture_stats()["cache_memory_limit_mb"]

    def render(scene, samples, filtering):
        core.configure_textures(limit, filtering=filtering)
        try:
            s = core.RenderSettings(width=48, height=32, samples=samples, max_depth=1, filter="box", filter_width=1.0)
            return tx.render_color(scene, s)[..., 0]
        finally:
            core.configure_textures(limit, filtering=True)

    reference = render(resident, 256, False)
    floor = reference > 0
    assert floor.sum() > 48 * 10

    def rms(image):
        return float(np.sqrt(np.mean((image - reference)[floor] ** 2)))

    err_resident, err_system = rms(render(resident, 4, True)), rms(render(system, 4, True))
    err_point = rms(render(resident, 4, False))
    print(f"RMS error against 256 point samples per pixel at 4 spp: resident {err_resident:.4f}, "
          f"TextureSystem {err_system:.4f}, point-sampled {err_point:.4f}")
    assert err_resident < 0.6 * err_point
    assert err_resident <= 1.1 * err_system


def test_programs_reading_one_file_share_one_resident_copy(tmp_path):
    path = _random_texture(tmp_path / "shared.tx", size=64, channels=3)
    before = core.texture_stats()
    scenes_ = [tx.textured_quad_scene(tx.st_texture_program(path, "repeat", "repeat")) for _ in range(3)]
    after = core.texture_stats()
    assert after["resident_textures"] == before["resident_textures"] + 1
    # 64^2 texels and the levels below, 3 floats each.
    pyramid = sum((64 >> k) ** 2 for k in range(7)) * 3 * 4
    assert after["resident_bytes"] - before["resident_bytes"] == pyramid
    del scenes_
    gc.collect()
    assert core.texture_stats()["resident_bytes"] == before["resident_bytes"]


def test_a_file_over_the_budget_goes_through_the_texture_system(tmp_path):
    path = _random_texture(tmp_path / "big.tx", size=64, channels=3)
    before = core.texture_stats()
    scene = _through_the_texture_system(lambda: tx.textured_quad_scene(tx.st_texture_program(path, "repeat",
                                                                                             "repeat")))
    assert core.texture_stats()["resident_textures"] == before["resident_textures"]
    tx.render_color(scene, tx.point_settings(16))
    after = core.texture_stats()
    assert after["lookups"] - before["lookups"] >= 16 * 16
    assert after["tile_lookups"] > before["tile_lookups"]


# Files in each precision a prepared texture can have (8-bit and 16-bit data, half for
# converted 8-bit colour, float) and channel counts 1-4.
_PRECISIONS = [("uint8", 1), ("uint8", 3), ("uint8", 4), ("uint16", 2), ("uint16", 4), ("half", 3), ("half", 4),
               ("float", 1)]
_ELEMENT_BYTES = {"uint8": 1, "uint16": 2, "half": 2, "float": 4}


def _queries(n: int, seed: int = 11) -> np.ndarray:
    """(s, t) over [-1.3, 2.1] x [-0.7, 1.9] (every wrap mode's regions), zero derivatives."""
    rng = np.random.default_rng(seed)
    q = np.zeros((n, 6), np.float32)
    q[:, 0] = rng.uniform(-1.3, 2.1, n)
    q[:, 1] = rng.uniform(-0.7, 1.9, n)
    return q


@pytest.mark.parametrize("fmt,channels", _PRECISIONS)
@pytest.mark.parametrize("wrap", ["black", "clamp", "repeat", "mirror"])
def test_each_precision_gives_the_texture_systems_values(tmp_path, monkeypatch, fmt, channels, wrap):
    # Texels kept in the file's precision and converted as the TextureSystem converts its
    # tiles: point lookups and bilinear lookups at the finest level are the same floats.
    path = tx.write_texture(tmp_path / f"{fmt}.tx", np.random.default_rng(channels).random((80, 72, channels)),
                            fmt=fmt)
    q = _queries(4000)
    limit = core.texture_stats()["cache_memory_limit_mb"]
    results = {}
    for mode in ("resident", "system"):
        if mode == "system":
            monkeypatch.setenv("TESSERA_TEXTURE_RESIDENT", "0")
        for filtering in (False, True):
            read_before = core.texture_stats()["bytes_read"]
            core.configure_textures(limit, filtering=filtering)
            try:
                results[mode, filtering], resident = core.texture_lookups(str(path), wrap, wrap, q)
            finally:
                core.configure_textures(limit, filtering=True)
            assert resident == (mode == "resident")
            if resident:
                # Read level by level from the file (its smaller levels converted as the
                # cache converts them: make_texture writes a half image's as float), no
                # tile through the cache.
                assert core.texture_stats()["bytes_read"] == read_before
    for filtering in (False, True):
        a, b = results["resident", filtering], results["system", filtering]
        assert not np.isnan(a).any()
        assert np.count_nonzero(a[:, 0]) > 300  # st inside the image (an ninth of them) is read
        assert a.tobytes() == b.tobytes(), f"filtering={filtering}: {np.abs(a - b).max()}"
    if fmt == "uint8":
        # The 8-bit codes come back as code * (1/255), the TextureSystem's scale, which
        # differs from code / 255 in the last bit for about half the codes.
        codes = np.round(results["resident", False][:, 0] * 255).astype(np.float32)
        assert np.array_equal(results["resident", False][:, 0], codes * np.float32(1 / 255))


@pytest.mark.parametrize("fmt,channels", [("uint8", 4), ("uint16", 1), ("half", 3), ("float", 2)])
def test_a_resident_file_takes_its_own_precision_in_memory(tmp_path, fmt, channels):
    path = tx.write_texture(tmp_path / "p.tx", np.random.default_rng(5).random((64, 64, channels)), fmt=fmt)
    before = core.texture_stats()
    scene = tx.textured_quad_scene(tx.st_texture_program(path, "repeat", "repeat"))
    after = core.texture_stats()
    assert after["resident_textures"] == before["resident_textures"] + 1
    pyramid = sum((64 >> k) ** 2 for k in range(7)) * channels * _ELEMENT_BYTES[fmt]
    assert after["resident_bytes"] - before["resident_bytes"] == pyramid
    del scene
    gc.collect()
    assert core.texture_stats()["resident_bytes"] == before["resident_bytes"]


def test_a_file_may_take_half_the_resident_budget_counted_in_its_own_precision(tmp_path):
    # A 256^2 RGBA 8-bit map: 341 KB with its levels (1.37 MB as float). The budget is a
    # quarter of the cache limit and a file at most half of it: resident from a 4 MB cache
    # (file limit 0.5 MB), not from a 2 MB one (0.25 MB).
    path = tx.write_texture(tmp_path / "m.tx", np.random.default_rng(2).random((256, 256, 4)), fmt="uint8")
    limit = core.texture_stats()["cache_memory_limit_mb"]
    q = _queries(10)
    try:
        core.configure_textures(2.0)
        assert not core.texture_lookups(str(path), "repeat", "repeat", q)[1]
        core.configure_textures(4.0)
        assert core.texture_lookups(str(path), "repeat", "repeat", q)[1]
    finally:
        core.configure_textures(limit)


def test_tessera_texture_resident_0_keeps_every_file_in_the_texture_system(tmp_path, monkeypatch):
    path = _random_texture(tmp_path / "e.tx", size=32, channels=3)
    assert core.texture_lookups(str(path), "repeat", "repeat", _queries(10))[1]
    monkeypatch.setenv("TESSERA_TEXTURE_RESIDENT", "0")
    before = core.texture_stats()
    assert not core.texture_lookups(str(path), "repeat", "repeat", _queries(10))[1]
    assert core.texture_stats()["tile_lookups"] > before["tile_lookups"]
