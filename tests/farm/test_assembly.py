"""Tile assembly and sample-pass merging (OpenImageIO), independent of the renderer."""

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from fake_render_child import image, tile_window, write_exr

from tessera.farm.errors import AssemblyError
from tessera.farm.manager.assembly import assemble_tiles, merge_passes, read_parts

W, H = 37, 23  # odd sizes: tile edges fall on uneven pixel boundaries


def read(path: Path) -> tuple[oiio.ImageSpec, np.ndarray, dict]:
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    pixels = inp.read_image(0, 0, 0, spec.nchannels, "double")
    meta = {a.name: a.value for a in spec.extra_attribs}
    inp.close()
    return spec, pixels, meta


def render_tiles(tmp: Path, tx: int, ty: int) -> tuple[Path, list[Path]]:
    pixels = image(W, H, 3.0, 0)
    full = tmp / "full.exr"
    write_exr(full, W, H, (0, 0, W, H), pixels, {"tessera:samples": 4, "custom:shot": "sh010"})
    tiles = []
    for i in range(tx * ty):
        path = tmp / f"tile{i}.exr"
        write_exr(path, W, H, tile_window(W, H, [tx, ty, i]), pixels, {"tessera:samples": 4, "custom:shot": "sh010"})
        tiles.append(path)
    return full, tiles


@pytest.mark.parametrize(("tx", "ty"), [(2, 2), (4, 4), (3, 1)])
def test_assembled_tiles_are_bit_identical_to_the_full_frame(tmp_path: Path, tx: int, ty: int) -> None:
    full, tiles = render_tiles(tmp_path, tx, ty)
    out = tmp_path / "assembled.exr"
    assemble_tiles(list(reversed(tiles)), out)
    fspec, fpix, fmeta = read(full)
    aspec, apix, ameta = read(out)
    assert (aspec.x, aspec.y, aspec.width, aspec.height) == (0, 0, W, H)
    assert tuple(aspec.channelnames) == tuple(fspec.channelnames)
    assert [str(t) for t in aspec.channelformats] == [str(t) for t in fspec.channelformats]
    assert np.array_equal(apix.view(np.uint64), fpix.view(np.uint64))
    assert ameta["custom:shot"] == "sh010" and ameta["tessera:assembledTiles"] == tx * ty


def test_missing_or_overlapping_tiles_are_refused(tmp_path: Path) -> None:
    _full, tiles = render_tiles(tmp_path, 2, 2)
    with pytest.raises(AssemblyError, match="missing"):
        assemble_tiles(tiles[:3], tmp_path / "out.exr")
    with pytest.raises(AssemblyError, match="twice"):
        assemble_tiles(tiles + [tiles[0]], tmp_path / "out.exr")
    assert not (tmp_path / "out.exr").exists()


def test_sample_passes_merge_by_weight(tmp_path: Path) -> None:
    a, b = image(W, H, 1.0, 0), image(W, H, 1.0, 99)
    pa, pb = tmp_path / "a.exr", tmp_path / "b.exr"
    write_exr(pa, W, H, (0, 0, W, H), a, {})
    write_exr(pb, W, H, (0, 0, W, H), b, {})
    out = tmp_path / "merged.exr"
    merge_passes([pa, pb], [16, 48], out)
    _s, merged, _m = read(out)
    _s, ra, _m = read(pa)
    _s, rb, _m = read(pb)
    expected = 0.25 * ra[..., :4] + 0.75 * rb[..., :4]
    # Half precision output: within half an ulp of the exact weighted mean.
    assert np.allclose(merged[..., :4], expected, rtol=2**-11, atol=2**-24)
    assert not np.array_equal(ra[..., 4], rb[..., 4])  # else the next line could not tell the passes apart
    assert np.array_equal(merged[..., 4], ra[..., 4])  # Z: the closest-sample AOV comes from pass 0


def test_uint_channels_mixed_with_float_are_exact_or_refused(tmp_path: Path) -> None:
    spec = oiio.ImageSpec(4, 2, 2, "float")
    spec.channelnames = ("R", "primId")
    spec.channelformats = (oiio.TypeDesc("float"), oiio.TypeDesc("uint"))
    path = tmp_path / "ids.exr"
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    big = np.zeros((2, 4, 2))
    big[..., 1] = (2**30) / 4294967295.0
    out.write_image(big)
    out.close()
    with pytest.raises(AssemblyError, match="2\\*\\*24"):
        read_parts(path)
