"""MaterialX's `surface` node (ND_surface, a BSDF and an EDF of the PBR library) read as
OpenPBR (renderer/delegate/shading/mtlx_surface_node.py); MaterialX colour images read
as `auto` when nothing names their colour space; primvars whose elementSize is their
length read one value per element (arnold-usd's tests 1438, 1485; docs/public-assets.md)."""

import numpy as np
import pytest
from shadingkit import compile_stage, material_of, read_texels, stage_from_usda, usda, warnings_of, write_image

from tessera.renderer.session import RenderOverrides, RenderSession


def surface(bsdf: str = "", edf: str = "", extra: str = "") -> str:
    return f"""
def Material "M"
{{
    token outputs:mtlx:surface.connect = </M/S.outputs:out>
    def Shader "S"
    {{
        uniform token info:id = "ND_surface"
        {'token inputs:bsdf.connect = </M/B.outputs:out>' if bsdf else ''}
        {'token inputs:edf.connect = </M/E.outputs:out>' if edf else ''}
        token outputs:out
    }}
    {bsdf}
    {edf}
    {extra}
}}
"""


DIFFUSE = """def Shader "B"
    {
        uniform token info:id = "ND_oren_nayar_diffuse_bsdf"
        float inputs:weight = 0.9
        color3f inputs:color = (0.2, 0.4, 0.6)
        float inputs:roughness = 0.3
        token outputs:out
    }"""
EMISSION = """def Shader "E"
    {
        uniform token info:id = "ND_uniform_edf"
        color3f inputs:color COLOR
        token outputs:out
    }"""


def test_a_diffuse_bsdf_and_a_uniform_edf_map_onto_openpbrs_base_and_emission(tmp_path):
    stage = stage_from_usda(tmp_path, usda(surface(DIFFUSE, EMISSION.replace("COLOR", "= (0.5, 0.25, 0)")), "/M"))
    delegate, sink = compile_stage(stage)
    assert warnings_of(delegate, "/M") == []
    params = sink.openpbr[0]
    assert params["specular_weight"] == 0.0 and params["base_weight"] == pytest.approx(0.9)
    np.testing.assert_allclose(params["base_color"], (0.2, 0.4, 0.6), atol=1e-6)
    assert params["base_diffuse_roughness"] == pytest.approx(0.3)
    np.testing.assert_allclose(params["emission_color"], (0.5, 0.25, 0.0), atol=1e-6)
    assert params["emission_luminance"] == 1.0


def test_an_unconnected_bsdf_reflects_nothing_and_an_unsupported_one_is_warned(tmp_path):
    stage = stage_from_usda(tmp_path, usda(surface(edf=EMISSION.replace("COLOR", "= (1, 1, 1)")), "/M"))
    _, sink = compile_stage(stage)
    assert sink.openpbr[0]["base_weight"] == 0.0 and sink.openpbr[0]["specular_weight"] == 0.0
    glass = DIFFUSE.replace("ND_oren_nayar_diffuse_bsdf", "ND_dielectric_bsdf").replace(
        "color3f inputs:color = (0.2, 0.4, 0.6)", "").replace("float inputs:roughness = 0.3", "")
    stage = stage_from_usda(tmp_path, usda(surface(glass), "/M"), "glass.usda")
    delegate, sink = compile_stage(stage)
    text = "\n".join(warnings_of(delegate, "/M"))
    assert "/M/B (ND_dielectric_bsdf)" in text and "not supported" in text
    assert sink.openpbr[0]["specular_weight"] == 0.0  # OpenPBR's default base, no more


def test_a_driven_bsdf_colour_is_a_program_binding(tmp_path):
    image = write_image(tmp_path / "c.exr", np.full((4, 4, 3), 0.25, np.float32), fmt="float")
    bsdf = DIFFUSE.replace("color3f inputs:color = (0.2, 0.4, 0.6)",
                           "color3f inputs:color.connect = </M/I.outputs:out>")
    extra = f"""def Shader "I"
    {{
        uniform token info:id = "ND_image_color3"
        asset inputs:file = @{image}@
        color3f outputs:out
    }}"""
    stage = stage_from_usda(tmp_path, usda(surface(bsdf, extra=extra), "/M"))
    delegate, sink = compile_stage(stage)
    assert warnings_of(delegate, "/M") == []
    _, program = material_of(sink)
    assert "base_color" in program.bound_inputs()


SCENE = """#usda 1.0
(
    upAxis = "Y"
)
def Camera "Cam"
{
    double3 xformOp:translate = (0.5, 0.5, 2)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    float focalLength = 35
}
def DomeLight "Dome"
{
    float inputs:intensity = 1
}
def RenderSettings "Settings"
{
    rel camera = </Cam>
    token renderingColorSpace = "lin_rec709_scene"
}
"""


def _render(tmp_path, body: str, name: str):
    stage = tmp_path / f"{name}.usda"
    stage.write_text(SCENE + usda(body, "/M").split(")\n", 1)[1])
    out = tmp_path / f"{name}.exr"
    session = RenderSession(stage, RenderOverrides(resolution=(16, 16), samples=16,
                                                   output_paths=[str(out)]))
    try:
        session.render_frame(1.0)
    finally:
        session.close()
    return read_texels(str(out))[4:12, 4:12, :3].reshape(-1, 3)


def test_lambert_under_a_white_dome_plus_emission_is_albedo_plus_edf(tmp_path):
    # A quad facing the camera sees the whole upper hemisphere of a dome of radiance 1:
    # the diffuse base returns its albedo (weight x colour), the EDF adds its colour.
    body = surface(DIFFUSE.replace("float inputs:roughness = 0.3", "float inputs:roughness = 0"),
                   EMISSION.replace("COLOR", "= (0.1, 0.2, 0.3)"))
    pixels = _render(tmp_path, body, "lambert")
    expected = 0.9 * np.array([0.2, 0.4, 0.6]) + np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(pixels.mean(axis=0), expected, rtol=0.03)


@pytest.mark.parametrize("space,expected", [(None, "srgb"), ("lin_rec709_scene", "raw")])
def test_a_materialx_colour_image_without_a_colour_space_is_read_as_auto(tmp_path, space, expected):
    """8-bit RGB without a colorspace: sRGB (UsdUVTexture's auto, as Arnold reads MaterialX
    images); with one, that one. Seen through an emission-only surface."""
    write_image(tmp_path / "grey.png", np.full((4, 4, 3), 128, np.uint8))
    meta = f' (colorSpace = "{space}")' if space else ""
    extra = f"""def Shader "I"
    {{
        uniform token info:id = "ND_image_color3"
        asset inputs:file = @./grey.png@{meta}
        color3f outputs:out
    }}"""
    body = surface(edf=EMISSION.replace("COLOR", ".connect = </M/I.outputs:out>"), extra=extra)
    pixels = _render(tmp_path, body, f"image_{expected}")
    value = 128 / 255
    want = ((value + 0.055) / 1.055) ** 2.4 if expected == "srgb" else value
    np.testing.assert_allclose(pixels, want, rtol=2e-3)


def test_a_primvar_whose_element_size_is_its_length_is_read_per_element(tmp_path):
    text = usda("""
def Material "M"
{
    token outputs:surface.connect = </M/S.outputs:surface>
    def Shader "S"
    {
        uniform token info:id = "UsdPreviewSurface"
        token outputs:surface
    }
}""", "/M").replace(
        'float2[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")',
        'float2[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "faceVarying"\n'
        '        elementSize = 4)\n    int[] primvars:st:indices = [0, 1, 2, 3]')
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    assert any("primvars:st has elementSize 4" in w for w in warnings_of(delegate, "/Quad0"))
    uvs = np.asarray(sink.meshes[0].uvs).reshape(-1, 2)
    assert {tuple(np.round(uv, 6)) for uv in uvs} == {(0, 0), (1, 0), (1, 1), (0, 1)}
