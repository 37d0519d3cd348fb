"""UsdRender settings, products and vars, tessera:* settings and the schema plugin."""

import pytest
from stagekit import new_stage, render_settings

from tessera.renderer._usd import SCHEMA_PLUGIN_DIR, Gf, Sdf, Usd, UsdRender, schema_loaded
from tessera.renderer.errors import SceneError
from tessera.renderer.settings import (
    TESSERA_DEFAULTS,
    data_window_pixels,
    parse_data_type,
    read_render_spec,
    with_overrides,
)


def test_the_schema_plugin_is_loaded_and_its_fallbacks_equal_the_python_defaults():
    assert schema_loaded()
    assert (SCHEMA_PLUGIN_DIR / "plugInfo.json").is_file()
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("TesseraRenderSettingsAPI")
    # Every attribute the schema declares has a Python default, and no default is orphaned.
    assert set(definition.GetPropertyNames()) == set(TESSERA_DEFAULTS)
    for name, default in TESSERA_DEFAULTS.items():
        fallback = definition.GetAttributeFallbackValue(name)
        assert fallback == pytest.approx(default) if isinstance(default, float) else fallback == default


def test_render_settings_prims_get_the_tessera_api_automatically():
    stage = new_stage()
    prim = UsdRender.Settings.Define(stage, "/Render/S").GetPrim()
    assert "TesseraRenderSettingsAPI" in prim.GetAppliedSchemas()
    assert prim.GetAttribute("tessera:samples").Get() == 64


def test_no_settings_gives_one_float_rgba_product_named_after_the_stage():
    spec = read_render_spec(new_stage(), "/shots/sh010.usda")
    assert spec.settings_path is None
    [product] = spec.products
    assert product.name == "sh010.$F4.exr"
    [var] = product.vars
    assert (var.aov, var.data_type.components, var.data_type.half) == ("color", 4, False)
    assert spec.view.resolution is None  # the session derives it from the camera
    assert spec.included_purposes == ["default", "render"]
    assert spec.material_binding_purposes == ["full", ""]
    assert (spec.samples, spec.max_depth, spec.pixel_filter) == (64, 8, "gaussian")


def test_settings_products_vars_and_tessera_attributes_are_read():
    stage = new_stage()
    settings = render_settings(
        stage, resolution=(320, 180), camera_path="/Cam",
        products=[("Beauty", "out/beauty.$F4.exr", [("color", "Ci", "color4h"),
                                                    ("depth", "z", "float"),
                                                    ("N", "normal", "normal3f")])],
        samples=16, maxDepth=3, seed=7, pixelFilter="blackman-harris", pixelFilterWidth=3.0,
        rouletteDepth=5)
    settings.CreatePixelAspectRatioAttr(2.0)
    settings.CreateDataWindowNDCAttr(Gf.Vec4f(0, 0.5, 1, 1))
    settings.CreateIncludedPurposesAttr(["default", "proxy"])
    settings.CreateMaterialBindingPurposesAttr(["preview", ""])
    settings.CreateRenderingColorSpaceAttr("lin_rec709_scene")
    spec = read_render_spec(stage, "s.usda")
    assert spec.settings_path == "/Render/Settings"
    assert spec.view.resolution == (320, 180) and spec.view.pixel_aspect == 2.0
    assert spec.view.camera_path == "/Cam"
    assert spec.view.data_window_ndc == (0, 0.5, 1, 1)
    assert spec.included_purposes == ["default", "proxy"]
    assert spec.material_binding_purposes == ["preview", ""]
    assert spec.rendering_color_space == "lin_rec709_scene"
    assert (spec.samples, spec.max_depth, spec.seed, spec.roulette_depth) == (16, 3, 7, 5)
    assert (spec.pixel_filter, spec.pixel_filter_width) == ("blackman-harris", 3.0)
    [product] = spec.products
    assert product.name == "out/beauty.$F4.exr"
    assert [(v.layer, v.aov, v.data_type.half, v.components) for v in product.vars] == [
        ("color", "color", True, 4), ("depth", "depth", False, 1), ("N", "normal", False, 3)]
    # Products inherit the settings' view when they author nothing themselves.
    assert product.view == spec.view


def test_a_product_overrides_resolution_and_camera():
    stage = new_stage()
    render_settings(stage, resolution=(100, 50), camera_path="/A",
                    products=[("P1", "a.exr", [("c", "color", "color3f")]),
                              ("P2", "b.exr", [("d", "depth", "float")])])
    p2 = UsdRender.Product(stage.GetPrimAtPath("/Render/P2"))
    p2.CreateResolutionAttr(Gf.Vec2i(20, 10))
    p2.CreateCameraRel().SetTargets(["/B"])
    spec = read_render_spec(stage, "s.usda")
    views = [(p.view.resolution, p.view.camera_path) for p in spec.products]
    assert views == [((100, 50), "/A"), ((20, 10), "/B")]


def test_the_stage_render_settings_prim_path_picks_among_several():
    stage = new_stage()
    render_settings(stage, "/Render/First", resolution=(10, 10))
    render_settings(stage, "/Render/Second", resolution=(20, 20))
    assert read_render_spec(stage, "s").settings_path == "/Render/First"
    stage.SetMetadata("renderSettingsPrimPath", "/Render/Second")
    assert read_render_spec(stage, "s").view.resolution == (20, 20)
    assert read_render_spec(stage, "s", "/Render/First").view.resolution == (10, 10)


def test_a_missing_or_wrong_settings_prim_is_a_scene_error_naming_it():
    stage = new_stage()
    stage.DefinePrim("/NotSettings", "Xform")
    with pytest.raises(SceneError) as missing:
        read_render_spec(stage, "s.usda", "/Render/Nope")
    assert missing.value.prim == "/Render/Nope" and missing.value.file == "s.usda"
    with pytest.raises(SceneError, match="not a RenderSettings"):
        read_render_spec(stage, "s.usda", "/NotSettings")


def test_an_unsupported_render_var_is_skipped_and_reported_the_rest_renders():
    stage = new_stage()
    render_settings(stage, products=[("P", "p.exr", [("color", "color", "color4f"),
                                                      ("weird", "Nfoo", "float")])])
    spec = read_render_spec(stage, "s.usda")
    assert [v.layer for v in spec.products[0].vars] == ["color"]
    [problem] = spec.problems
    assert problem.skipped and problem.prim == "/Render/Vars/weird"


def test_lpe_beauty_and_aov_name_metadata_are_understood():
    stage = new_stage()
    render_settings(stage, products=[("P", "p.exr", [("beauty", "C.*", "color3f")])])
    var = UsdRender.Var(stage.GetPrimAtPath("/Render/Vars/beauty"))
    var.CreateSourceTypeAttr("lpe")
    var.GetPrim().CreateAttribute("driver:parameters:aov:name", Sdf.ValueTypeNames.String).Set("rgb")
    [v] = read_render_spec(stage, "s").products[0].vars
    assert (v.aov, v.layer, v.components) == ("color", "rgb", 3)


@pytest.mark.parametrize("token, components, half, integer", [
    ("color3f", 3, False, False), ("color4h", 4, True, False), ("half", 1, True, False),
    ("float", 1, False, False), ("float3", 3, False, False), ("half4", 4, True, False),
    ("normal3f", 3, False, False), ("point3h", 3, True, False), ("int", 1, False, True),
])
def test_data_types_decode(token, components, half, integer):
    t = parse_data_type(token)
    assert (t.components, t.half, t.integer) == (components, half, integer)


@pytest.mark.parametrize("token", ["color3", "float3f", "int3h", "banana", ""])
def test_bad_data_types_are_rejected(token):
    with pytest.raises(ValueError):
        parse_data_type(token)


def test_data_window_ndc_maps_to_pixel_centers_y_down_and_tiles_the_image():
    assert data_window_pixels((0, 0, 1, 1), 640, 480) == (0, 0, 640, 480)
    # The top half in NDC (y up) is the first rows of the image (y down).
    assert data_window_pixels((0, 0.5, 1, 1), 640, 480) == (0, 0, 640, 240)
    left = data_window_pixels((0, 0, 1 / 3, 1), 100, 10)
    right = data_window_pixels((1 / 3, 0, 1, 1), 100, 10)
    assert left[2] == right[0] and left[0] == 0 and right[2] == 100


def test_overrides_replace_camera_resolution_and_sampling_everywhere():
    stage = new_stage()
    render_settings(stage, products=[("P1", "a.exr", [("c", "color", "color3f")])], samples=4)
    spec = with_overrides(read_render_spec(stage, "s"), camera="/Other", resolution=(8, 8),
                          samples=32, seed=3, max_depth=2)
    assert spec.products[0].view.camera_path == "/Other"
    assert spec.products[0].view.resolution == (8, 8)
    assert (spec.samples, spec.seed, spec.max_depth) == (32, 3, 2)


def test_invalid_tessera_values_are_scene_errors():
    stage = new_stage()
    render_settings(stage, samples=0)
    with pytest.raises(SceneError, match="tessera:samples"):
        read_render_spec(stage, "s")
    stage = new_stage()
    render_settings(stage, rouletteDepth=0)
    with pytest.raises(SceneError, match="tessera:rouletteDepth"):
        read_render_spec(stage, "s")
    stage = new_stage()
    render_settings(stage, pixelFilter="mitchell")
    with pytest.raises(SceneError, match="pixelFilter"):
        read_render_spec(stage, "s")


def test_texture_cache_memory_is_read_and_must_be_positive():
    stage = new_stage()
    assert read_render_spec(new_stage(), "a.usda").texture_cache_memory == 1024.0
    render_settings(stage, textureCacheMemory=256.0)
    assert read_render_spec(stage, "a.usda").texture_cache_memory == 256.0
    stage.GetPrimAtPath("/Render/Settings").GetAttribute("tessera:textureCacheMemory").Set(0.0)
    with pytest.raises(SceneError, match="textureCacheMemory must be a positive"):
        read_render_spec(stage, "a.usda")
