"""EXR and preview writing (no core needed), and real renders read back with OIIO."""

import numpy as np
import OpenImageIO as oiio
import pytest

from tessera.renderer.color import ColorManager
from tessera.renderer.errors import OutputError
from tessera.renderer.output import (
    ExrImage,
    channel_names,
    product_channels,
    read_exr,
    tile_output_path,
    write_exr,
    write_preview,
)
from tessera.renderer.settings import RenderVarSpec, parse_data_type


def _var(layer, aov, data_type):
    return RenderVarSpec(None, layer, aov, "raw", parse_data_type(data_type), aov)


def test_channel_names_follow_nuke_layer_conventions():
    assert channel_names(_var("color", "color", "color4h"), True, False) == ["R", "G", "B", "A"]
    assert channel_names(_var("beauty2", "color", "color3f"), False, True) == [
        "beauty2.R", "beauty2.G", "beauty2.B"]
    assert channel_names(_var("N", "normal", "normal3f"), False, True) == ["N.X", "N.Y", "N.Z"]
    assert channel_names(_var("P", "position", "point3f"), False, True) == ["P.X", "P.Y", "P.Z"]
    assert channel_names(_var("albedo", "albedo", "color3h"), False, True) == [
        "albedo.R", "albedo.G", "albedo.B"]
    assert channel_names(_var("depth", "depth", "float"), False, True) == ["Z"]
    assert channel_names(_var("zcam", "depth", "float"), False, True) == ["zcam.Z"]
    assert channel_names(_var("alpha", "alpha", "float"), False, False) == ["A"]
    assert channel_names(_var("alpha", "alpha", "float"), False, True) == ["alpha.A"]
    assert channel_names(_var("primId", "primId", "int"), False, True) == ["primId"]


def _image(h=6, w=8):
    rng = np.random.default_rng(3)
    aovs = {"color": rng.uniform(0, 2, (h, w, 4)).astype(np.float32),
            "depth": rng.uniform(1, 9, (h, w)).astype(np.float32),
            "normal": rng.uniform(-1, 1, (h, w, 3)).astype(np.float32),
            "primId": rng.integers(0, 5000, (h, w, 1)).astype(np.float32)}
    vars_ = [_var("color", "color", "color4h"), _var("depth", "depth", "float"),
             _var("N", "normal", "normal3f"), _var("primId", "primId", "int")]
    return aovs, vars_


def test_exr_channels_formats_windows_and_metadata_read_back(tmp_path):
    aovs, vars_ = _image()
    matrix = np.arange(16, dtype=np.float64).reshape(4, 4)
    image = ExrImage(display_size=(20, 10), data_window=(4, 2, 12, 8),
                     groups=product_channels(vars_, aovs),
                     metadata={"worldToCamera": matrix, "tessera:samples": 16,
                               "tessera:renderTime": 1.25, "oiio:ColorSpace": "lin_ap1_scene"},
                     compression="piz", pixel_aspect=1.0)
    path = write_exr(tmp_path / "sub" / "frame.exr", image)
    spec, pixels = read_exr(path)
    names = list(spec.channelnames)
    assert sorted(names) == sorted(["R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z", "primId"])
    formats = dict(zip(names, [str(f) for f in spec.channelformats]))
    assert all(formats[c] == "half" for c in "RGBA")
    assert all(formats[c] == "float" for c in ("Z", "N.X", "primId"))
    assert (spec.x, spec.y, spec.width, spec.height) == (4, 2, 8, 6)
    assert (spec.full_x, spec.full_y, spec.full_width, spec.full_height) == (0, 0, 20, 10)
    assert spec.getattribute("compression") == "piz"
    assert spec.getattribute("tessera:samples") == 16
    assert spec.getattribute("tessera:renderTime") == pytest.approx(1.25)
    assert spec.getattribute("oiio:ColorSpace") == "lin_ap1_scene"
    assert np.allclose(np.array(spec.getattribute("worldToCamera")), matrix.reshape(-1))
    col = {n: pixels[..., i] for i, n in enumerate(names)}
    for i, c in enumerate("RGBA"):  # half: each value rounded to the nearest half
        assert np.array_equal(col[c], aovs["color"][..., i].astype(np.float16)), c
    assert np.array_equal(col["Z"], aovs["depth"])  # float: exact
    assert np.array_equal(col["N.Y"], aovs["normal"][..., 1])
    assert np.array_equal(col["primId"], aovs["primId"][..., 0])


def test_two_vars_writing_the_same_channel_are_refused():
    aovs, _ = _image()
    vars_ = [_var("depth", "depth", "float"), _var("Z", "depth", "float")]
    with pytest.raises(OutputError, match="same|channel"):
        product_channels(vars_, aovs)


def test_an_unwritable_folder_is_an_output_error_naming_the_file(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    aovs, vars_ = _image()
    image = ExrImage((8, 6), (0, 0, 8, 6), product_channels(vars_, aovs))
    target = folder / "x.exr"
    try:
        import os

        if os.access(folder, os.W_OK):  # root ignores permissions: use a path under a file
            (tmp_path / "file").write_text("")
            target = tmp_path / "file" / "x.exr"
        with pytest.raises(OutputError) as error:
            write_exr(target, image)
        assert error.value.file == str(target)
    finally:
        folder.chmod(0o700)


def test_preview_is_the_display_transform_of_the_color_quantised(tmp_path):
    color = ColorManager()
    rgba = np.random.default_rng(5).uniform(0, 3, (4, 6, 4)).astype(np.float32)
    path = write_preview(tmp_path / "p.png", rgba, (6, 4), (0, 0, 6, 4), color)
    buf = oiio.ImageBuf(str(path))
    got = buf.get_pixels(oiio.UINT8)
    expected = np.rint(np.clip(color.to_display(rgba), 0, 1) * 255).astype(np.uint8)
    assert got.shape == (4, 6, 3)
    assert np.array_equal(got, expected)


def test_tile_output_paths():
    from pathlib import Path

    assert tile_output_path(Path("/o/beauty.0001.exr"), (2, 2, 3)) == Path("/o/beauty.0001_tile03.exr")
    assert tile_output_path(Path("/o/beauty.<TILE>.exr"), (2, 2, 1)) == Path("/o/beauty.01.exr")
