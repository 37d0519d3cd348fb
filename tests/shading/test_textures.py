"""Texture preparation: colour conversion against OCIO processors built here (not the
ColorManager the code uses), the sourceColorSpace rules, textures inside .usdz packages
read through Ar, UDIM sets, and the cache (reused, written atomically, shared between
processes)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import PyOpenColorIO as ocio
import pytest
from shadingkit import (
    TEXTURE_FORMAT_TESTS,
    compile_stage,
    material_of,
    read_texels,
    stage_from_usda,
    usda,
    warnings_of,
    write_image,
)

from tessera.renderer._usd import Sdf, Usd
from tessera.renderer.color import BUILTIN_CONFIG, ColorManager
from tessera.renderer.delegate.shading.textures import (
    TexturePreparer,
    TextureRequest,
)

RAMP = np.stack(np.meshgrid(np.arange(16), np.arange(16)), -1).reshape(16, 16, 2)


def _ramp_rgba() -> np.ndarray:
    """Every 8-bit code once per channel (16 x 16 texels), alpha a ramp of its own."""
    codes = np.arange(256, dtype=np.uint8).reshape(16, 16)
    return np.stack([codes, codes[::-1], codes.T, codes[:, ::-1]], axis=-1)


def _ocio(source: str, target: str, rgb: np.ndarray) -> np.ndarray:
    config = ocio.Config.CreateFromFile(BUILTIN_CONFIG)
    cpu = config.getProcessor(source, target).getDefaultCPUProcessor()
    flat = np.ascontiguousarray(rgb, dtype=np.float32).reshape(-1).copy()
    cpu.applyRGB(flat)
    return flat.reshape(rgb.shape)


def _prepare(path, rendering="lin_ap1_scene", **request) -> tuple[str, TexturePreparer]:
    preparer = TexturePreparer(ColorManager(rendering))
    return preparer.prepare(TextureRequest(asset=Sdf.AssetPath(str(path)), **request)), preparer


def _spec(path: str) -> tuple[oiio.ImageSpec, bool]:
    image = oiio.ImageInput.open(path)
    assert image is not None, oiio.geterror()
    spec = image.spec()
    mipmapped = image.seek_subimage(0, 1)
    image.close()
    return spec, mipmapped


def test_an_srgb_8_bit_colour_texture_is_ocios_conversion_of_its_texels(tmp_path):
    texels = _ramp_rgba()
    path = write_image(tmp_path / "ramp.png", texels)
    prepared, _ = _prepare(path, "lin_ap1_scene")
    spec, mipmapped = _spec(prepared)
    assert prepared.endswith(".tx") and spec.tile_width == 64 and mipmapped
    assert spec.format == oiio.HALF  # 8-bit sources: half (docs/textures.md says why)
    got = read_texels(prepared)
    expected_rgb = _ocio("srgb_rec709_scene", "ACEScg", texels[:, :, :3] / np.float32(255))
    # Exact: the prepared texel is OCIO's float result rounded once to half.
    assert np.array_equal(got[:, :, :3], expected_rgb.astype(np.float16).astype(np.float32))
    # Alpha is never decoded or converted.
    alpha = (texels[:, :, 3] / np.float32(255)).astype(np.float16).astype(np.float32)
    assert np.array_equal(got[:, :, 3], alpha)


def test_raw_colour_passes_through_when_the_rendering_space_is_linear_rec709(tmp_path):
    texels = _ramp_rgba()[:, :, :3]
    path = write_image(tmp_path / "raw.png", texels)
    prepared, _ = _prepare(path, "lin_rec709_scene", source_color_space="raw")
    spec, _ = _spec(prepared)
    assert spec.format == oiio.UINT8  # nothing to convert: stays 8-bit
    assert np.array_equal(read_texels(prepared, oiio.UINT8), texels)


def test_raw_colour_is_linear_rec709_converted_into_the_rendering_space(tmp_path):
    texels = np.linspace(0, 4, 16 * 16 * 3, dtype=np.float32).reshape(16, 16, 3)
    path = write_image(tmp_path / "linear.exr", texels, oiio.FLOAT)
    prepared, _ = _prepare(path, "lin_ap1_scene")  # auto: a float image is raw
    assert spec_format(prepared) == oiio.FLOAT
    expected = _ocio("lin_rec709_scene", "ACEScg", texels)
    assert np.array_equal(read_texels(prepared), expected)


def spec_format(path):
    return _spec(path)[0].format


def test_data_textures_are_raw_even_when_8_bit_rgb(tmp_path):
    texels = _ramp_rgba()
    path = write_image(tmp_path / "normal.png", texels)
    prepared, _ = _prepare(path, "lin_ap1_scene", role="data")
    assert spec_format(prepared) == oiio.UINT8
    assert np.array_equal(read_texels(prepared, oiio.UINT8), texels)


def test_data_textures_marked_srgb_are_decoded_without_a_gamut_change(tmp_path):
    texels = _ramp_rgba()
    path = write_image(tmp_path / "rough.png", texels)
    prepared, _ = _prepare(path, "lin_ap1_scene", role="data", source_color_space="sRGB")
    got = read_texels(prepared)
    expected = _ocio("srgb_rec709_scene", "lin_rec709_scene", texels[:, :, :3] / np.float32(255))
    assert np.array_equal(got[:, :, :3], expected.astype(np.float16).astype(np.float32))
    assert np.allclose(got[:, :, 3], texels[:, :, 3] / 255, atol=1e-3)


@pytest.mark.parametrize("name, pixels, fmt, decoded", [
    ("grey8.png", np.arange(256, dtype=np.uint8).reshape(16, 16), oiio.UINT8, False),
    ("grey_alpha8.png", np.stack([np.arange(256, dtype=np.uint8).reshape(16, 16)] * 2, -1),
     oiio.UINT8, False),
    ("rgb8.png", _ramp_rgba()[:, :, :3], oiio.UINT8, True),
    ("rgba8.png", _ramp_rgba(), oiio.UINT8, True),
    ("rgb16.png", (_ramp_rgba()[:, :, :3].astype(np.uint16) * 257), oiio.UINT16, False),
])
def test_auto_decodes_only_8_bit_images_of_3_or_4_channels(tmp_path, name, pixels, fmt, decoded):
    path = write_image(tmp_path / name, pixels, fmt)
    prepared, _ = _prepare(path, "lin_rec709_scene")
    got = read_texels(prepared)
    scale = 255.0 if fmt == oiio.UINT8 else 65535.0
    values = np.asarray(pixels, dtype=np.float32) / np.float32(scale)
    if values.ndim == 2:
        values = values[:, :, None]
    first = values[:, :, 0]
    if decoded:
        expected = _ocio("srgb_rec709_scene", "lin_rec709_scene", values[:, :, :3])[:, :, 0]
        assert np.allclose(got[:, :, 0], expected, rtol=1e-3, atol=1e-6)
    else:
        assert np.allclose(got[:, :, 0], first, rtol=1e-6, atol=1e-7)


def test_auto_follows_the_files_colour_metadata(tmp_path):
    # An EXR tagged ACEScg, rendered in ACEScg: nothing to convert.
    texels = np.linspace(0, 1, 16 * 16 * 3, dtype=np.float32).reshape(16, 16, 3)
    path = write_image(tmp_path / "acescg.exr", texels, oiio.FLOAT, oiio__ColorSpace="ACEScg")
    prepared, _ = _prepare(path, "lin_ap1_scene")
    assert np.array_equal(read_texels(prepared), texels)


def _png(path: Path, gamma: int | None) -> Path:
    """An 8-bit RGB PNG written by hand: no colour chunk at all, or a gAMA chunk."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(
            ">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    rows = b"".join(b"\x00" + bytes(range(3 * 16 * y % 256, 3 * 16 * y % 256 + 48))
                    for y in range(1, 5))
    header = chunk(b"IHDR", struct.pack(">IIBBBBB", 16, 4, 8, 2, 0, 0, 0))
    gama = chunk(b"gAMA", struct.pack(">I", gamma)) if gamma else b""
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + header + gama + chunk(b"IDAT", zlib.compress(rows))
                     + chunk(b"IEND", b""))
    return path


def test_auto_reads_a_pngs_own_gamma_and_ignores_oiios_default_guess(tmp_path):
    bare = _png(tmp_path / "bare.png", None)  # says nothing: the spec's 8-bit rule (sRGB)
    linear = _png(tmp_path / "linear.png", 100000)  # gAMA 1.0: linear
    texels = read_texels(str(bare))
    bare_prepared, _ = _prepare(bare, "lin_rec709_scene")
    decoded = _ocio("srgb_rec709_scene", "lin_rec709_scene", texels)
    assert np.array_equal(read_texels(bare_prepared), decoded.astype(np.float16).astype(np.float32))
    linear_prepared, _ = _prepare(linear, "lin_rec709_scene")
    assert np.array_equal(read_texels(linear_prepared), texels)


ASSETS = TEXTURE_FORMAT_TESTS


@pytest.mark.skipif(not ASSETS.is_dir(), reason="the shared public assets are not here")
def test_a_16_bit_png_with_an_srgb_icc_profile_is_decoded(tmp_path):
    # usd-wg's TextureFileFormatTests: its 16-bit PNG carries an sRGB IEC61966-2.1 profile;
    # usdrecord shows it like the 8-bit one.
    path = ASSETS / "png_rgb_16-bit.png"
    prepared, _ = _prepare(path, "lin_rec709_scene")
    texels = read_texels(str(path))
    expected = _ocio("srgb_rec709_scene", "lin_rec709_scene", texels[:, :, :3])
    assert np.allclose(read_texels(prepared)[:, :, :3], expected, rtol=1e-6, atol=1e-7)


def test_the_file_attributes_colour_space_metadata_names_the_source(tmp_path):
    texels = _ramp_rgba()[:, :, :3]
    write_image(tmp_path / "lin.png", texels)
    text = usda("""
def Material "M"
{
    token outputs:surface.connect = </M/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>
        token outputs:surface
    }
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./lin.png@ (colorSpace = "lin_rec709_scene")
        float2 inputs:st = (0.5, 0.5)
        float3 outputs:rgb
    }
}
""", "/M")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text), "lin_rec709_scene")
    _, program = material_of(sink)
    # Linear Rec.709 into a linear Rec.709 render: the 8-bit texels as they are.
    assert np.array_equal(read_texels(program.textures[0].path, oiio.UINT8), texels)


def test_a_tiled_mip_mapped_file_needing_nothing_is_used_as_it_is(tmp_path):
    source = write_image(tmp_path / "src.exr", np.ones((32, 32, 1), np.float32), oiio.FLOAT)
    tx = tmp_path / "rough.tx"
    assert oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, str(source), str(tx))
    prepared, preparer = _prepare(tx, role="data")
    assert prepared == str(tx) and preparer.stats.direct == 1


# -- usdz ---------------------------------------------------------------------------------

def _usdz(tmp_path: Path, members: dict[str, Path], layer_text: str) -> Path:
    layer = tmp_path / "scene.usda"
    layer.write_text(layer_text)
    package = tmp_path / "asset.usdz"
    writer = Sdf.ZipFileWriter.CreateNew(str(package))
    writer.AddFile(str(layer), "scene.usda")
    for name, path in members.items():
        writer.AddFile(str(path), name)
    writer.Save()
    layer.unlink()
    for path in members.values():
        path.unlink()
    return package


def _textured(file: str) -> str:
    return usda(f"""
def Material "M"
{{
    token outputs:surface.connect = </M/Surface.outputs:surface>
    def Shader "Surface"
    {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>
        token outputs:surface
    }}
    def Shader "Tex"
    {{
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @{file}@
        token inputs:sourceColorSpace = "raw"
        float2 inputs:st.connect = </M/St.outputs:result>
        float3 outputs:rgb
    }}
    def Shader "St"
    {{
        uniform token info:id = "UsdPrimvarReader_float2"
        string inputs:varname = "st"
        float2 outputs:result
    }}
}}
""", "/M")


def test_a_texture_inside_a_usdz_is_read_through_ar(tmp_path):
    texels = _ramp_rgba()[:, :, :3]
    image = write_image(tmp_path / "albedo.png", texels)
    package = _usdz(tmp_path, {"textures/albedo.png": image}, _textured("textures/albedo.png"))
    stage = Usd.Stage.Open(str(package))
    delegate, sink = compile_stage(stage, "lin_rec709_scene")
    _, program = material_of(sink)
    assert warnings_of(delegate, "/M") == []
    prepared = program.textures[0].path
    assert "[" not in prepared and Path(prepared).is_file()
    assert np.array_equal(read_texels(prepared, oiio.UINT8), texels)


def test_a_usdz_with_a_missing_member_is_warned(tmp_path):
    package = _usdz(tmp_path, {}, _textured("textures/missing.png"))
    delegate, sink = compile_stage(Usd.Stage.Open(str(package)))
    (warning,) = warnings_of(delegate, "/M")
    assert "input diffuseColor" in warning and "/M/Tex input file" in warning
    assert "asset.usdz has no member textures/missing.png" in warning
    desc, program = material_of(sink)
    assert program is None and desc.diffuse_color == (0.18, 0.18, 0.18)


# -- UDIM ---------------------------------------------------------------------------------

def test_udim_tiles_are_each_prepared_under_one_pattern(tmp_path):
    tiles = {1001: 10, 1002: 20, 1011: 30}
    for tile, value in tiles.items():
        write_image(tmp_path / f"wood.{tile}.png", np.full((8, 8, 3), value, np.uint8))
    stage = stage_from_usda(tmp_path, _textured("./wood.<UDIM>.png"))
    delegate, sink = compile_stage(stage, "lin_rec709_scene")
    _, program = material_of(sink)
    pattern = program.textures[0].path
    assert "<UDIM>" in pattern and pattern.endswith(".tx")
    for tile, value in tiles.items():
        tile_file = pattern.replace("<UDIM>", str(tile))
        assert np.all(read_texels(tile_file, oiio.UINT8) == value)
    assert not Path(pattern.replace("<UDIM>", "1003")).exists()
    assert warnings_of(delegate, "/M") == []


def test_a_udim_set_without_tiles_is_warned(tmp_path):
    delegate, sink = compile_stage(stage_from_usda(tmp_path, _textured("./none.<UDIM>.png")))
    (warning,) = warnings_of(delegate, "/M")
    assert "none.<UDIM>.png: no UDIM tile found" in warning


# -- the cache ----------------------------------------------------------------------------

def test_a_second_prepare_reuses_the_cached_file(tmp_path, texture_cache):
    path = write_image(tmp_path / "c.png", _ramp_rgba())
    first, preparer = _prepare(path)
    assert preparer.stats.written == 1 and Path(first).parent == texture_cache
    stamp = os.stat(first).st_mtime_ns
    second, again = _prepare(path)  # a new process would start the same way
    assert second == first and again.stats.written == 0 and again.stats.reused == 1
    assert os.stat(first).st_mtime_ns == stamp
    assert [p.name for p in texture_cache.iterdir() if ".tmp" in p.name] == []
    # Another conversion of the same file is another entry.
    third, _ = _prepare(path, "lin_rec709_scene")
    assert third != first


def test_the_cache_key_is_the_content_not_the_name(tmp_path):
    a = write_image(tmp_path / "a.png", _ramp_rgba())
    b = tmp_path / "b.png"
    b.write_bytes(a.read_bytes())
    assert _prepare(a)[0] == _prepare(b)[0]
    write_image(a, _ramp_rgba()[::-1].copy())  # the same name, new texels
    assert _prepare(a)[0] != _prepare(b)[0]


_WORKER = """
import sys
from tessera.renderer._usd import Sdf
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.shading.textures import TexturePreparer, TextureRequest
preparer = TexturePreparer(ColorManager("lin_ap1_scene"))
print(preparer.prepare(TextureRequest(asset=Sdf.AssetPath(sys.argv[1]))))
"""


def test_concurrent_processes_share_the_cache_without_corrupting_it(tmp_path, texture_cache):
    rng = np.random.default_rng(7)
    path = write_image(tmp_path / "big.png", rng.integers(0, 256, (512, 512, 3), dtype=np.uint8))
    env = dict(os.environ, TESSERA_TEXTURE_CACHE=str(texture_cache))
    workers = [subprocess.Popen([sys.executable, "-c", _WORKER, str(path)], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
               for _ in range(3)]
    results = [w.communicate(timeout=120) for w in workers]
    assert all(w.returncode == 0 for w in workers), [r[1] for r in results]
    paths = {r[0].strip() for r in results}
    assert len(paths) == 1
    prepared = paths.pop()
    expected = _ocio("srgb_rec709_scene", "ACEScg",
                     np.asarray(read_texels(str(path))[:, :, :3], np.float32))
    assert np.array_equal(read_texels(prepared), expected.astype(np.float16).astype(np.float32))
    assert [p.name for p in texture_cache.iterdir() if ".tmp" in p.name] == []
