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


NORMAL_MAPPED = """#usda 1.0
(
    upAxis = "Y"
)
def Camera "Cam"
{
    double3 xformOp:translate = (0, 0, 3)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    float focalLength = 35
}
def DistantLight "Sun" (prepend apiSchemas = ["ShadowAPI"])
{
    float inputs:intensity = 1
    float inputs:angle = 0.1
    float3 xformOp:rotateXYZ = (0, 45, 0)
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}
def RenderSettings "Settings"
{
    rel camera = </Cam>
    token renderingColorSpace = "lin_rec709_scene"
}
def Material "M"
{
    token outputs:mtlx:surface.connect = </M/S.outputs:out>
    def Shader "S"
    {
        uniform token info:id = "ND_open_pbr_surface_surfaceshader"
        float inputs:specular_weight = 0
        color3f inputs:base_color = (1, 1, 1)
        vector3f inputs:geometry_normal.connect = </M/N.outputs:out>
        token outputs:out
    }
    def Shader "N"
    {
        uniform token info:id = "ND_normalmap_float"
        vector3f inputs:in.connect = </M/I.outputs:out>
        vector3f outputs:out
    }
    def Shader "I"
    {
        uniform token info:id = "ND_image_vector3"
        asset inputs:file = @./tilted.exr@
        vector3f outputs:out
    }
}
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </M>
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
    float2[] primvars:st = ST (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
}
"""


def test_an_openpbr_normal_map_follows_the_meshs_st_tangents(tmp_path):
    """A normal map tilted towards +u under a light 45 degrees towards +x: with u along +x
    the shading normal (0.6, 0, 0.8) faces the light (cos 0.99), with u along -x it leans
    away (cos 0.14)."""
    write_image(tmp_path / "tilted.exr", np.tile(np.array([0.8, 0.5, 0.9], np.float32), (4, 4, 1)), fmt="float")
    means = {}
    for name, st in (("u_along_x", "[(0, 0), (1, 0), (1, 1), (0, 1)]"),
                     ("u_against_x", "[(1, 0), (0, 0), (0, 1), (1, 1)]")):
        stage = tmp_path / f"{name}.usda"
        stage.write_text(NORMAL_MAPPED.replace("ST", st))
        out = tmp_path / f"{name}.exr"
        session = RenderSession(stage, RenderOverrides(resolution=(16, 16), samples=16, output_paths=[str(out)]))
        try:
            session.render_frame(1.0)
        finally:
            session.close()
        means[name] = float(read_texels(str(out))[6:10, 6:10, :3].mean())
    c = np.cos(np.radians(45))
    expected = (0.6 * c + 0.8 * c) / (-0.6 * c + 0.8 * c)
    assert means["u_along_x"] / means["u_against_x"] == pytest.approx(expected, rel=0.1), means


def test_an_openpbr_normal_map_gets_the_meshs_mikktspace_tangents_as_a_preview_one_does(tmp_path):
    """OpenPBR binds `geometry_normal`: the mesh exports per-corner tangents of the normal
    map's st for it, as for UsdPreviewSurface's `normal` (they were left out, so curved
    meshes took the core's per-triangle frame: faceted normal mapping)."""
    write_image(tmp_path / "tilted.exr", np.tile(np.array([0.8, 0.5, 0.9], np.float32), (4, 4, 1)), fmt="float")
    text = NORMAL_MAPPED.replace("ST", "[(0, 0), (1, 0), (1, 1), (0, 1)]")
    _, sink = compile_stage(stage_from_usda(tmp_path, text, "openpbr.usda"))
    preview = text.replace('token outputs:mtlx:surface.connect = </M/S.outputs:out>', """
    token outputs:surface.connect = </M/P.outputs:surface>
    def Shader "P"
    {
        uniform token info:id = "UsdPreviewSurface"
        normal3f inputs:normal.connect = </M/T.outputs:rgb>
        token outputs:surface
    }
    def Shader "T"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./tilted.exr@
        float4 inputs:scale = (2, 2, 2, 1)
        float4 inputs:bias = (-1, -1, -1, 0)
        float3 outputs:rgb
    }""")
    _, preview_sink = compile_stage(stage_from_usda(tmp_path, preview, "preview.usda"))
    assert sink.openpbr[0] is not None and preview_sink.openpbr[0] is None
    ours, theirs = sink.meshes[0].tangents, preview_sink.meshes[0].tangents
    assert ours is not None and theirs is not None
    np.testing.assert_array_equal(ours, theirs)
