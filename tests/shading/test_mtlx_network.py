"""MaterialX networks in USD (info:id = ND_..., outputs:mtlx:surface): a MaterialX graph
and the same network written with UsdPreviewSurface nodes render the same pixels; the
compiler's warnings for bad nodes; the mtlx render context preferred over the universal
one; library node graphs (tiledimage, the colour-space transforms) expanded."""

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from shadingkit import compile_stage, material_of, read_texels, stage_from_usda, usda, warnings_of, write_image

from tessera.renderer.session import RenderOverrides, RenderSession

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
def DistantLight "Sun"
{
    float inputs:intensity = 3
    bool inputs:normalize = 1
}
MATERIAL
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </M>
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, -1, 0), (2, -1, 0), (2, 2, 0), (-1, 2, 0)]
    float2[] primvars:st = [(0, 0), (3, 0), (3, 3), (0, 3)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
}
"""

PREVIEW = """
def Material "M"
{
    token outputs:surface.connect = </M/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        float inputs:roughness.connect = </M/Rough.outputs:r>
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>
        token outputs:surface
    }
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./checker.exr@
        token inputs:wrapS = "repeat"
        token inputs:wrapT = "repeat"
        float2 inputs:st.connect = </M/Xf.outputs:result>
        float3 outputs:rgb
    }
    def Shader "Rough"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./rough.exr@
        token inputs:wrapS = "repeat"
        token inputs:wrapT = "repeat"
        float2 inputs:st.connect = </M/St.outputs:result>
        float outputs:r
    }
    def Shader "Xf"
    {
        uniform token info:id = "UsdTransform2d"
        float2 inputs:in.connect = </M/St.outputs:result>
        float2 inputs:scale = (2, 2)
        float2 outputs:result
    }
    def Shader "St"
    {
        uniform token info:id = "UsdPrimvarReader_float2"
        string inputs:varname = "st"
        float2 outputs:result
    }
}
"""

MATERIALX = """
def Material "M"
{
    token outputs:mtlx:surface.connect = </M/Surface.outputs:out>
    def Shader "Surface"
    {
        uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"
        float inputs:roughness.connect = </M/Graph.outputs:rough>
        color3f inputs:diffuseColor.connect = </M/Graph.outputs:color>
        token outputs:out
    }
    def NodeGraph "Graph"
    {
        color3f outputs:color.connect = </M/Graph/Tiled.outputs:out>
        float outputs:rough.connect = </M/Graph/Rough.outputs:out>
        def Shader "Tiled"
        {
            uniform token info:id = "ND_tiledimage_color3"
            asset inputs:file = @./checker.exr@
            float2 inputs:uvtiling = (2, 2)
            color3f outputs:out
        }
        def Shader "Rough"
        {
            uniform token info:id = "ND_image_float"
            asset inputs:file = @./rough.exr@
            float2 inputs:texcoord.connect = </M/Graph/Uv.outputs:out>
            float outputs:out
        }
        def Shader "Uv"
        {
            uniform token info:id = "ND_texcoord_vector2"
            float2 outputs:out
        }
    }
}
"""


def _textures(directory: Path) -> None:
    checker = (np.indices((8, 8)) // 4).sum(axis=0) % 2  # 2 x 2 cells of 4 x 4 texels
    rgb = np.stack([0.1 + 0.8 * checker, 0.3 + 0.0 * checker, 0.9 - 0.7 * checker], axis=2)
    write_image(directory / "checker.exr", rgb.astype(np.float32), oiio.FLOAT)
    rough = np.linspace(0.1, 0.9, 16, dtype=np.float32)[None, :].repeat(16, axis=0)
    write_image(directory / "rough.exr", rough, oiio.FLOAT)


def _render(directory: Path, name: str, material: str) -> tuple[np.ndarray, list[str]]:
    stage = directory / f"{name}.usda"
    stage.write_text(SCENE.replace("MATERIAL", material))
    out = directory / f"{name}.exr"
    session = RenderSession(stage, RenderOverrides(resolution=(48, 32), samples=4,
                                                   output_paths=[str(out)]))
    try:
        result = session.render_frame(1.0)
    finally:
        session.close()
    return read_texels(str(out)), list(result.stats.warnings)


def test_a_materialx_graph_renders_the_pixels_of_the_same_usdpreviewsurface_network(tmp_path):
    _textures(tmp_path)
    preview, preview_warnings = _render(tmp_path, "preview", PREVIEW)
    mtlx, mtlx_warnings = _render(tmp_path, "mtlx", MATERIALX)
    assert not preview_warnings and not mtlx_warnings, (preview_warnings, mtlx_warnings)
    # The checker is there (two colours, red-ish and blue-ish texels both in view)...
    rgb = preview[..., :3]
    assert (rgb[..., 0] > 1.5 * rgb[..., 2]).sum() > 50 and (rgb[..., 2] > 1.5 * rgb[..., 0]).sum() > 50
    # ...and tiledimage (texcoord x uvtiling through the library's own graph, with the
    # derivatives carried) filters exactly as UsdTransform2d's scale does.
    assert np.array_equal(preview, mtlx)


def _compiled(tmp_path, body: str):
    stage = stage_from_usda(tmp_path, usda(body, "/M"))
    delegate, sink = compile_stage(stage)
    desc, program = material_of(sink)
    return desc, program, warnings_of(delegate, "/M")


def test_an_unsupported_node_warns_with_its_fallback(tmp_path):
    desc, program, warnings = _compiled(tmp_path, """
def Material "M"
{
    token outputs:mtlx:surface.connect = </M/S.outputs:out>
    def Shader "S"
    {
        uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"
        color3f inputs:diffuseColor.connect = </M/Black.outputs:out>
        float inputs:roughness.connect = </M/Unknown.outputs:out>
        float inputs:metallic = 0.25
        token outputs:out
    }
    def Shader "Black"
    {
        uniform token info:id = "ND_blackbody"
        color3f outputs:out
    }
    def Shader "Unknown"
    {
        uniform token info:id = "ND_frobnicate_float"
        float outputs:out
    }
}
""")
    assert program is None and desc.metallic == 0.25
    assert desc.diffuse_color == (0.18, 0.18, 0.18) and desc.roughness == 0.5
    text = "\n".join(warnings)
    assert "/M/Black (ND_blackbody) is not supported" in text
    assert "input diffuseColor" in text and "default (0.18, 0.18, 0.18) is used" in text
    assert "/M/Unknown" in text and "'ND_frobnicate_float' is no MaterialX node definition" in text


def test_a_type_mismatch_and_a_cycle_fall_back(tmp_path):
    desc, program, warnings = _compiled(tmp_path, """
def Material "M"
{
    token outputs:mtlx:surface.connect = </M/S.outputs:out>
    def Shader "S"
    {
        uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"
        float inputs:roughness.connect = </M/Color.outputs:out>
        float inputs:metallic.connect = </M/A.outputs:out>
        float inputs:clearcoat.connect = </M/Ok.outputs:out>
        token outputs:out
    }
    def Shader "Color"
    {
        uniform token info:id = "ND_constant_color3"
        color3f inputs:value = (1, 0, 0)
        color3f outputs:out
    }
    def Shader "A"
    {
        uniform token info:id = "ND_add_float"
        float inputs:in1.connect = </M/B.outputs:out>
        float outputs:out
    }
    def Shader "B"
    {
        uniform token info:id = "ND_multiply_float"
        float inputs:in1.connect = </M/A.outputs:out>
        float outputs:out
    }
    def Shader "Ok"
    {
        uniform token info:id = "ND_multiply_float"
        float inputs:in1 = 0.5
        float inputs:in2 = 0.5
        float outputs:out
    }
}
""")
    text = "\n".join(warnings)
    assert "input roughness (float) is connected to /M/Color output out (color3): a type mismatch" in text
    # The cycle is cut where it closes: B's in1 (which would read A again) takes its default.
    assert "node /M/B input in1: node /M/A is part of a cycle" in text and "default 0 is used" in text
    assert [b.input for b in program.bindings] == ["metallic", "clearcoat"]


def test_the_mtlx_context_is_preferred_and_library_graphs_expand(tmp_path):
    desc, program, warnings = _compiled(tmp_path, """
def Material "M"
{
    token outputs:surface.connect = </M/Preview.outputs:surface>
    token outputs:mtlx:surface.connect = </M/S.outputs:out>
    def Shader "Preview"
    {
        uniform token info:id = "UsdPreviewSurface"
        float inputs:roughness = 0.9
        token outputs:surface
    }
    def Shader "S"
    {
        uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"
        float inputs:roughness = 0.2
        color3f inputs:emissiveColor.connect = </M/Lin.outputs:out>
        token outputs:out
    }
    def Shader "Lin"
    {
        uniform token info:id = "ND_srgb_texture_to_lin_rec709_color3"
        color3f inputs:in = (0.5, 0.02, 1)
        color3f outputs:out
    }
}
""")
    assert not warnings, warnings
    assert abs(desc.roughness - 0.2) < 1e-7
    # The library's own sRGB decode, evaluated by the core at one point.
    from tessera.renderer import _core
    from tessera.renderer.delegate.core_sink import shading_program

    (binding,) = program.bindings
    got = _core.shading_program_eval(shading_program(program), [binding.src],
                                     np.array([[0.2, 0.2]], np.float32))[0, 0, 0, :3]
    x = np.array([0.5, 0.02, 1.0])
    expect = np.where(x > 0.04045, ((x + 0.055) / 1.055) ** 2.4, x / 12.92)
    np.testing.assert_allclose(got, expect, rtol=1e-5)


def _read_material(stage, path="/M"):
    from tessera.renderer._usd import Usd, UsdShade
    from tessera.renderer.color import ColorManager
    from tessera.renderer.delegate.materials import MaterialReader

    reader = MaterialReader(ColorManager("lin_rec709_scene"), "test.usda")
    resolved = reader.read(UsdShade.Material(stage.GetPrimAtPath(path)), Usd.TimeCode.Default())
    assert resolved is not None, reader.last_warning
    return resolved


# Library nodes (most defined by node graphs, the FA variants by code) whose leaves
# Tessera implements: each compiles, alone in front of a surface input, without a warning.
LIBRARY_GRAPH_NODES = [
    ("ND_tiledimage_color3", "color3"), ("ND_triplanarprojection_color3", "color3"),
    ("ND_ramp4_color3", "color3"), ("ND_checkerboard_color3", "color3"),
    ("ND_acescg_to_lin_rec709_color3", "color3"), ("ND_g22_rec709_to_lin_rec709_color3", "color3"),
    ("ND_colorcorrect_color3", "color3"), ("ND_hsvadjust_color3", "color3"),
    ("ND_noise3d_color3", "color3"), ("ND_fractal3d_color3", "color3"),
    ("ND_noise2d_color3FA", "color3"), ("ND_remap_color3FA", "color3"),
    ("ND_UsdUVTexture_23", "color3"), ("ND_contrast_color3", "color3"),
    ("ND_place2d_vector2", "vector2"), ("ND_UsdTransform2d", "vector2"),
    ("ND_separate3_color3", "float"), ("ND_range_float", "float"), ("ND_distance_vector3", "float"),
    ("ND_facingratio_float", "float"), ("ND_plus_color3", "color3"), ("ND_unifiednoise3d_float", "float"),
]


def test_library_graph_nodes_compile_without_warnings():
    from tessera.renderer._usd import Sdf, Usd, UsdShade
    from tessera.renderer.delegate.mtlx import stdlib

    types = {"color3": Sdf.ValueTypeNames.Color3f, "float": Sdf.ValueTypeNames.Float,
             "vector2": Sdf.ValueTypeNames.Float2}
    for name, out_type in LIBRARY_GRAPH_NODES:
        nodedef = stdlib.nodedef(name)
        assert nodedef is not None, name
        output = next(n for n, p in nodedef.outputs.items() if p.type == out_type)
        stage = Usd.Stage.CreateInMemory()
        material = UsdShade.Material.Define(stage, "/M")
        surface = UsdShade.Shader.Define(stage, "/M/S")
        surface.SetShaderId("ND_UsdPreviewSurface_surfaceshader")
        material.CreateSurfaceOutput("mtlx").ConnectToSource(
            surface.CreateOutput("out", Sdf.ValueTypeNames.Token))
        node = UsdShade.Shader.Define(stage, "/M/N")
        node.SetShaderId(name)
        source = node.CreateOutput(output, types[out_type])
        if out_type == "vector2":  # through a texture lookup's texcoord
            image = UsdShade.Shader.Define(stage, "/M/Image")
            image.SetShaderId("ND_image_color3")
            image.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("missing.exr")
            image.CreateInput("texcoord", types["vector2"]).ConnectToSource(source)
            source, out_type = image.CreateOutput("out", types["color3"]), "color3"
        target = "emissiveColor" if out_type == "color3" else "roughness"
        surface.CreateInput(target, types[out_type]).ConnectToSource(source)
        resolved = _read_material(stage)
        warnings = [w for w in resolved.warnings if "no file is authored" not in w
                    and "cannot be resolved" not in w]
        assert not warnings, (name, warnings)


BASIC = Path("/work/shared/assets/usd-wg/MaterialXTest/basic_flatten.usda")


def test_usd_wg_materialx_plastic_reads_its_usdpreviewsurface_node():
    import pytest

    if not BASIC.is_file():
        pytest.skip("the shared public assets are not here")
    from tessera.renderer._usd import Usd

    resolved = _read_material(Usd.Stage.Open(str(BASIC)), "/MaterialX/Materials/USD_Plastic")
    assert not resolved.warnings, resolved.warnings
    np.testing.assert_allclose(resolved.desc.diffuse_color, (0.10470402, 0.24188282, 0.818), rtol=1e-6)
    assert abs(resolved.desc.roughness - 0.32467532) < 1e-6 and resolved.program is None


def test_an_openpbr_surface_goes_through_openpbr_parameters(tmp_path, monkeypatch):
    """The three OpenPBR-family surfaces are mapped by openpbr_surfaces.openpbr_parameters
    (openpbr-core's; a stand-in here): driven inputs go in as its Bound markers, and the
    markers that come back (renamed) are bound to the graph's registers."""
    import sys
    import types

    calls = []

    class Bound:
        def __init__(self, name):
            self.name = name

    def openpbr_parameters(node_id, inputs):
        calls.append((node_id, dict(inputs)))
        return {"base_color": inputs["base_color"], "specular_roughness": inputs["specular_roughness"]}, \
            ["coat_affect_color became a constant"]

    module = types.ModuleType("openpbr_surfaces")
    module.Bound, module.openpbr_parameters = Bound, openpbr_parameters
    monkeypatch.setitem(sys.modules, "tessera.renderer.delegate.shading.openpbr_surfaces", module)
    stage = stage_from_usda(tmp_path, usda("""
def Material "M"
{
    token outputs:mtlx:surface.connect = </M/S.outputs:out>
    def Shader "S"
    {
        uniform token info:id = "ND_standard_surface_surfaceshader"
        color3f inputs:base_color.connect = </M/Checker.outputs:out>
        float inputs:specular_roughness = 0.25
        token outputs:out
    }
    def Shader "Checker"
    {
        uniform token info:id = "ND_checkerboard_color3"
        color3f outputs:out
    }
}
""", "/M"))
    resolved = _read_material(stage)
    (node_id, inputs), = calls
    assert node_id == "ND_standard_surface_surfaceshader"
    assert isinstance(inputs["base_color"], Bound) and abs(inputs["specular_roughness"] - 0.25) < 1e-7
    assert resolved.openpbr == {"specular_roughness": inputs["specular_roughness"]}
    assert [b.input for b in resolved.program.bindings] == ["base_color"]
    assert any("coat_affect_color became a constant" in w for w in resolved.warnings)


def _evaluate_node(node_id: str, inputs: dict, output_type: str, at, st_scale: float = 1.0):
    """Node `node_id` with constant `inputs` ({name: (Sdf type, value)}) compiled in front of
    a surface input and run by the core at barycentrics `at` of the unit triangle whose st is
    st_scale x (b1, b2): (N, 3) values."""
    from tessera.renderer import _core
    from tessera.renderer._usd import Sdf, Usd, UsdShade
    from tessera.renderer.delegate.core_sink import shading_program

    types = {"color3": Sdf.ValueTypeNames.Color3f, "vector3": Sdf.ValueTypeNames.Float3}
    stage = Usd.Stage.CreateInMemory()
    material = UsdShade.Material.Define(stage, "/M")
    surface = UsdShade.Shader.Define(stage, "/M/S")
    surface.SetShaderId("ND_UsdPreviewSurface_surfaceshader")
    material.CreateSurfaceOutput("mtlx").ConnectToSource(surface.CreateOutput("out", Sdf.ValueTypeNames.Token))
    node = UsdShade.Shader.Define(stage, "/M/N")
    node.SetShaderId(node_id)
    for name, (sdf_type, value) in inputs.items():
        node.CreateInput(name, sdf_type).Set(value)
    target = "emissiveColor" if output_type == "color3" else "normal"
    surface.CreateInput(target, types[output_type]).ConnectToSource(node.CreateOutput("out", types[output_type]))
    resolved = _read_material(stage)
    assert not resolved.warnings, resolved.warnings
    (binding,) = resolved.program.bindings
    st = np.array([[0, 0], [st_scale, 0], [0, st_scale]], np.float32)
    out = _core.shading_program_eval(shading_program(resolved.program), [binding.src],
                                     np.asarray(at, np.float32), primvars={"st": st})
    return out[:, 0, 0, binding.component:binding.component + 3]


def test_composed_nodes_evaluate_as_materialx_defines_them():
    import sys

    from tessera.renderer._usd import Gf, Sdf

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))
    import mx_noise_reference as ref

    at = np.random.default_rng(3).uniform(0, 0.5, (40, 2)).astype(np.float32)
    # noise2d: perlin(texcoord) * amplitude + pivot, texcoord from the UV0 default (st).
    got = _evaluate_node("ND_noise2d_vector3", {
        "amplitude": (Sdf.ValueTypeNames.Float3, Gf.Vec3f(0.5, 0.25, 2.0)),
        "pivot": (Sdf.ValueTypeNames.Float, 0.25)}, "vector3", at, st_scale=9.0)
    expect = ref.noise(at * 9.0, False, 3) * np.array([0.5, 0.25, 2.0]) + 0.25
    np.testing.assert_allclose(got, expect, atol=3e-6)
    # rotate3d: Rodrigues as MaterialX writes it (v c + cross(v, axis) s + axis (axis.v)(1 - c)).
    got = _evaluate_node("ND_rotate3d_vector3", {
        "in": (Sdf.ValueTypeNames.Float3, Gf.Vec3f(1, 2, 3)), "amount": (Sdf.ValueTypeNames.Float, 30.0),
        "axis": (Sdf.ValueTypeNames.Float3, Gf.Vec3f(0, 0, 2))}, "vector3", at[:1])
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    np.testing.assert_allclose(got[0], (c + 2 * s, 2 * c - s, 3), rtol=1e-6)
    # screen: mix (1 - (1 - fg)(1 - bg)) + (1 - mix) bg, the float mix broadcast.
    got = _evaluate_node("ND_screen_color3", {
        "fg": (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(0.2, 0.5, 0.9)),
        "bg": (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(0.6, 0.1, 0.3)),
        "mix": (Sdf.ValueTypeNames.Float, 0.75)}, "color3", at[:1])
    fg, bg = np.array([0.2, 0.5, 0.9]), np.array([0.6, 0.1, 0.3])
    np.testing.assert_allclose(got[0], 0.75 * (1 - (1 - fg) * (1 - bg)) + 0.25 * bg, rtol=1e-6)


def test_constant_address_mode_gives_the_default_outside_the_image(tmp_path):
    from tessera.renderer import _core
    from tessera.renderer._usd import Gf, Sdf, Usd, UsdShade
    from tessera.renderer.delegate.core_sink import shading_program

    write_image(tmp_path / "grey.exr", np.full((4, 4, 3), 0.5, np.float32), oiio.FLOAT)
    stage = Usd.Stage.CreateInMemory()
    material = UsdShade.Material.Define(stage, "/M")
    surface = UsdShade.Shader.Define(stage, "/M/S")
    surface.SetShaderId("ND_UsdPreviewSurface_surfaceshader")
    material.CreateSurfaceOutput("mtlx").ConnectToSource(surface.CreateOutput("out", Sdf.ValueTypeNames.Token))
    image = UsdShade.Shader.Define(stage, "/M/Image")
    image.SetShaderId("ND_image_color3")
    image.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tmp_path / "grey.exr"))
    image.CreateInput("default", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(1, 0, 0))
    image.CreateInput("uaddressmode", Sdf.ValueTypeNames.String).Set("constant")
    surface.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        image.CreateOutput("out", Sdf.ValueTypeNames.Color3f))
    resolved = _read_material(stage)
    assert not resolved.warnings, resolved.warnings
    (binding,) = resolved.program.bindings
    st = np.array([[0, 0], [2, 0], [0, 2]], np.float32)  # s = 2 b1: outside [0, 1] past b1 = 0.5
    at = np.array([[0.25, 0.25], [0.75, 0.25]], np.float32)
    got = _core.shading_program_eval(shading_program(resolved.program), [binding.src], at,
                                     primvars={"st": st})[:, 0, 0, :3]
    np.testing.assert_allclose(got[0], (0.5, 0.5, 0.5), rtol=1e-6)  # inside: the texture
    np.testing.assert_array_equal(got[1], (1, 0, 0))  # s = 1.5: the default
