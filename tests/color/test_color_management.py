"""OCIO color management checked against OCIO itself and against usd-core's own
color space math (Gf.ColorSpace) as an independent oracle."""

import numpy as np
import PyOpenColorIO as ocio
import pytest
from stagekit import new_stage

from tessera.renderer._usd import Gf, Sdf, Usd, UsdLux
from tessera.renderer.color import BUILTIN_CONFIG, ColorManager


@pytest.fixture(autouse=True)
def _no_ocio_env(monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)


def _ocio_rgb(source: str, destination: str, rgb) -> np.ndarray:
    """One color through an OCIO processor made here from the built-in config."""
    config = ocio.Config.CreateFromFile(BUILTIN_CONFIG)
    cpu = config.getProcessor(config.getColorSpace(source).getName(),
                              config.getColorSpace(destination).getName()).getDefaultCPUProcessor()
    return np.array(cpu.applyRGB([float(v) for v in rgb]))


def test_default_config_is_the_builtin_and_the_rendering_space_its_scene_linear_role():
    color = ColorManager()
    config = ocio.Config.CreateFromFile(BUILTIN_CONFIG)
    assert color.config_source == BUILTIN_CONFIG
    assert color.rendering_space == config.getColorSpace("scene_linear").getName() == "ACEScg"
    assert color.rendering_space_interop_id() == "lin_ap1_scene"


def test_ocio_environment_variable_selects_the_config(tmp_path, monkeypatch):
    config = ocio.Config.CreateFromFile(BUILTIN_CONFIG)
    config.setRole("scene_linear", "Linear Rec.709 (sRGB)")
    path = tmp_path / "studio.ocio"
    path.write_text(config.serialize())
    monkeypatch.setenv("OCIO", str(path))
    color = ColorManager()
    assert color.config_source == str(path)
    assert color.rendering_space == "Linear Rec.709 (sRGB)"


def test_usd_color_space_names_resolve_to_the_configs_spaces():
    color = ColorManager("lin_rec709_scene")
    assert color.rendering_space == "Linear Rec.709 (sRGB)"
    assert color.resolve("lin_ap1_scene") == "ACEScg"
    assert color.resolve("srgb_rec709_scene") == "sRGB Encoded Rec.709 (sRGB)"
    assert color.resolve("raw") is None and color.resolve("data") is None


@pytest.mark.parametrize("source, gf_name", [
    ("lin_rec709_scene", Gf.ColorSpaceNames.LinearRec709),
    ("srgb_rec709_scene", Gf.ColorSpaceNames.SRGBRec709),
    ("lin_p3d65_scene", Gf.ColorSpaceNames.LinearP3D65),
    ("lin_rec2020_scene", Gf.ColorSpaceNames.LinearRec2020),
])
def test_conversion_into_acescg_matches_ocio_and_usds_own_color_math(source, gf_name):
    color = ColorManager("lin_ap1_scene")
    rgb = (0.8, 0.3, 0.05)
    got = np.array(color.to_rendering(rgb, source))
    assert np.allclose(got, _ocio_rgb(source, "ACEScg", rgb), atol=1e-6)
    # usd-core's Gf.ColorSpace is an independent implementation (primaries and white
    # points; Bradford-style adaptation differs at the 1e-3 level from OCIO's CAT).
    src = Gf.ColorSpace(gf_name)
    dst = Gf.ColorSpace(Gf.ColorSpaceNames.LinearAP1)
    oracle = Gf.Color(Gf.Color(Gf.Vec3f(*rgb), src), dst).GetRGB()
    assert np.allclose(got, np.array(oracle), atol=2e-3)


def test_arrays_convert_like_single_colors():
    color = ColorManager("lin_ap1_scene")
    rgb = np.array([[[1, 0, 0], [0, 1, 0], [0, 0, 1]]], dtype=np.float32)
    out = color.array_to_rendering(rgb, "lin_rec709_scene")
    assert out.shape == rgb.shape
    for i in range(3):
        assert np.allclose(out[0, i], _ocio_rgb("lin_rec709_scene", "lin_ap1_scene", rgb[0, i]), atol=1e-6)
        assert np.allclose(out[0, i], color.to_rendering(rgb[0, i]), atol=1e-6)
    assert np.allclose(rgb[0, 0], [1, 0, 0])  # the input is not modified


def test_source_space_follows_attribute_metadata_then_inherited_api_then_lin_rec709():
    stage = new_stage()
    parent = stage.DefinePrim("/A")
    child = stage.DefinePrim("/A/B")
    attr = child.CreateAttribute("inputs:c", Sdf.ValueTypeNames.Color3f)
    color = ColorManager("lin_rec709_scene")
    assert color.source_space(attr) == "lin_rec709_scene"
    Usd.ColorSpaceAPI.Apply(parent).CreateColorSpaceNameAttr("srgb_rec709_scene")
    color = ColorManager("lin_rec709_scene")  # fresh USD color space cache
    assert color.source_space(attr) == "srgb_rec709_scene"
    attr.SetColorSpace("lin_ap1_scene")
    assert color.source_space(attr) == "lin_ap1_scene"
    # An ACEScg-authored value converted into lin_rec709, as OCIO converts it.
    got = color.attribute_color(attr, (0.5, 0.4, 0.3))
    assert np.allclose(got, _ocio_rgb("lin_ap1_scene", "lin_rec709_scene", (0.5, 0.4, 0.3)), atol=1e-6)
    assert not np.allclose(got, (0.5, 0.4, 0.3), atol=1e-2)  # a real conversion


def test_raw_and_data_colors_pass_through_unchanged():
    color = ColorManager("lin_ap1_scene")
    assert color.to_rendering((0.25, 0.5, 0.75), "raw") == (0.25, 0.5, 0.75)
    assert color.to_rendering((0.25, 0.5, 0.75), "data") == (0.25, 0.5, 0.75)


def test_blackbody_is_usds_in_rec709_and_converted_in_other_spaces():
    rec709 = ColorManager("lin_rec709_scene")
    for kelvin in (1500, 3000, 6500, 10000):
        assert np.allclose(rec709.blackbody(kelvin), UsdLux.BlackbodyTemperatureAsRgb(kelvin),
                           atol=1e-6)
    ap1 = ColorManager("lin_ap1_scene")
    assert np.allclose(ap1.blackbody(3000),
                       _ocio_rgb("lin_rec709_scene", "lin_ap1_scene", UsdLux.BlackbodyTemperatureAsRgb(3000)),
                       atol=1e-6)
    # 6500 K is close to white (D65) and warmer temperatures are redder.
    assert np.allclose(rec709.blackbody(6500), 1.0, atol=0.05)
    low, high = rec709.blackbody(2000), rec709.blackbody(9000)
    assert low[0] / low[2] > 1.0 > high[0] / high[2]


def test_display_transform_equals_ocios_display_view_processor():
    color = ColorManager()
    image = np.random.default_rng(1).uniform(0, 4, size=(4, 5, 4)).astype(np.float32)
    got = color.to_display(image)
    dv = color.default_display_view()
    config = ocio.Config.CreateFromFile(BUILTIN_CONFIG)
    transform = ocio.DisplayViewTransform(src="ACEScg", display=dv.display, view=dv.view)
    cpu = config.getProcessor(transform).getDefaultCPUProcessor()
    for y in range(4):
        for x in range(5):
            assert np.allclose(got[y, x], cpu.applyRGB(list(map(float, image[y, x, :3]))), atol=1e-5)
    black = color.to_display(np.zeros((1, 1, 4), dtype=np.float32))
    assert np.allclose(black, 0.0, atol=1e-4)


def test_unknown_rendering_space_is_a_scene_error():
    from tessera.renderer.errors import SceneError

    with pytest.raises(SceneError, match="not a color space"):
        ColorManager("lin_banana_scene")


def test_a_config_file_that_does_not_exist_is_a_scene_error(tmp_path):
    # OCIO raises ExceptionMissingFile, which is not an ocio.Exception: it escaped as a traceback.
    from tessera.renderer.errors import SceneError

    with pytest.raises(SceneError, match="cannot load the OCIO config"):
        ColorManager(config=str(tmp_path / "missing" / "config.ocio"))
