"""The network compiler on stages written in USDA: the program each network becomes
(instructions, registers in topological order, bindings), every node's spec defaults,
connections through Material and NodeGraph interfaces, and each kind of bad network
warned about by material, node and input while the rest renders."""

import numpy as np
import pytest
from shadingkit import asset, compile_stage, material_of, read_texels, stage_from_usda, usda, warnings_of, write_image

from tessera.renderer.delegate.records import MaterialDesc
from tessera.renderer.delegate.shading.program import (
    Binding,
    Constant,
    PrimvarRead,
    TextureLookup,
    Transform2d,
)


@pytest.fixture
def checker(tmp_path):
    pixels = np.array([[[255, 0, 0, 255], [0, 255, 0, 128]],
                       [[0, 0, 128, 64], [255, 255, 255, 0]]], dtype=np.uint8)
    return write_image(tmp_path / "checker.png", pixels)


def _material(name, surface_inputs, nodes_text=""):
    return f"""
def Material "{name}"
{{
    token outputs:surface.connect = </{name}/Surface.outputs:surface>
    def Shader "Surface"
    {{
        uniform token info:id = "UsdPreviewSurface"
        {surface_inputs}
        token outputs:surface
    }}
    {nodes_text}
}}
"""


def _texture(material, name="Tex", file="", extra="", st="St"):
    st_line = f"float2 inputs:st.connect = </{material}/{st}.outputs:result>" if st else ""
    return f"""
    def Shader "{name}"
    {{
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = {file}
        {st_line}
        {extra}
        float outputs:r
        float outputs:g
        float outputs:b
        float outputs:a
        float3 outputs:rgb
    }}
"""


def _st_reader(name="St", varname="st", declared="string"):
    return f"""
    def Shader "{name}"
    {{
        uniform token info:id = "UsdPrimvarReader_float2"
        {declared} inputs:varname = "{varname}"
        float2 outputs:result
    }}
"""


def test_a_textured_network_compiles_in_topological_order(tmp_path, checker):
    body = _material("M", """
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>
        float inputs:roughness.connect = </M/Tex.outputs:g>
        float inputs:metallic = 0.25
    """, _texture("M", file=asset(checker), st="Xf", extra="""
        float4 inputs:scale = (0.5, 0.5, 0.5, 1)
        float4 inputs:bias = (0.125, 0.125, 0.125, 0)
        float4 inputs:fallback = (1, 0, 1, 1)
        token inputs:wrapS = "repeat"
        token inputs:wrapT = "mirror"
    """) + """
    def Shader "Xf"
    {
        uniform token info:id = "UsdTransform2d"
        float2 inputs:in.connect = </M/St.outputs:result>
        float inputs:rotation = 30
        float2 inputs:scale = (2, 3)
        float2 inputs:translation = (0.25, -0.5)
        float2 outputs:result
    }
""" + _st_reader())
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    desc, program = material_of(sink)
    assert desc == MaterialDesc(metallic=0.25)
    # st reader, transform, then one texture per role (colour for diffuse, data for
    # roughness): each instruction reads only registers written before it.
    assert program.instructions[0] == PrimvarRead(0, "st", (0.0, 0.0, 0.0, 0.0))
    assert program.instructions[1] == Transform2d(1, 0, 30.0, (2.0, 3.0), (0.25, -0.5))
    color_lookup, data_lookup = program.instructions[2], program.instructions[3]
    assert color_lookup == TextureLookup(2, 1, 0, (0.5, 0.5, 0.5, 1.0), (0.125, 0.125, 0.125, 0.0),
                                         (1.0, 0.0, 1.0, 1.0))
    assert data_lookup == TextureLookup(3, 1, 1, (0.5, 0.5, 0.5, 1.0), (0.125, 0.125, 0.125, 0.0),
                                        (1.0, 0.0, 1.0, 1.0))
    assert program.bindings == (Binding("diffuseColor", 2, 0), Binding("roughness", 3, 1))
    assert [(t.wrap_s, t.wrap_t) for t in program.textures] == [("repeat", "mirror")] * 2
    assert program.primvars == (("st", 2),)
    program.validate()
    # The colour texture is decoded (sRGB 8-bit), the data one is the texels as stored.
    colour = read_texels(program.textures[0].path)
    data = read_texels(program.textures[1].path)
    assert colour[0, 1, 1] == 1.0 and colour[1, 0, 2] == pytest.approx(0.21586, rel=1e-3)
    assert data[1, 0, 2] == pytest.approx(128 / 255) and data[0, 1, 3] == pytest.approx(128 / 255)
    assert warnings_of(delegate, "/M") == []


def test_unauthored_node_inputs_take_the_spec_defaults(tmp_path, checker):
    body = _material("M", "color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>",
                     _texture("M", file=asset(checker), st="Xf") + """
    def Shader "Xf"
    {
        uniform token info:id = "UsdTransform2d"
        float2 outputs:result
    }
""")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    _, program = material_of(sink)
    # Transform2d's in (0, 0), rotation 0, scale (1, 1), translation (0, 0); the
    # texture's scale (1,1,1,1), bias 0, fallback (0,0,0,1), wraps useMetadata.
    assert program.instructions == (
        Constant(0, (0.0, 0.0, 0.0, 0.0)),
        Transform2d(1, 0, 0.0, (1.0, 1.0), (0.0, 0.0)),
        TextureLookup(2, 1, 0, (1.0, 1.0, 1.0, 1.0), (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    )
    assert (program.textures[0].wrap_s, program.textures[0].wrap_t) == ("metadata", "metadata")


def test_an_unconnected_st_is_the_spec_default_origin_and_is_said(tmp_path, checker):
    body = _material("M", "color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>",
                     _texture("M", file=asset(checker), st=None))
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    _, program = material_of(sink)
    assert program.instructions[0] == Constant(0, (0.0, 0.0, 0.0, 0.0))
    assert program.instructions[1].st_src == 0
    (warning,) = warnings_of(delegate, "/M")
    assert "/M/Tex input st is not connected" in warning and "(0, 0)" in warning


@pytest.mark.parametrize("reader, declared, fallback, width, expected", [
    ("float", "float", "0.5", 1, (0.5, 0.0, 0.0, 0.0)),
    ("float2", "float2", "(0.5, 0.25)", 2, (0.5, 0.25, 0.0, 0.0)),
    ("float3", "float3", "(1, 2, 3)", 3, (1.0, 2.0, 3.0, 0.0)),
    ("float4", "float4", "(1, 2, 3, 4)", 4, (1.0, 2.0, 3.0, 4.0)),
    ("int", "int", "7", 1, (7.0, 0.0, 0.0, 0.0)),
    ("normal", "normal3f", "(0, 0, 1)", 3, (0.0, 0.0, 1.0, 0.0)),
    ("point", "point3f", "(1, 1, 1)", 3, (1.0, 1.0, 1.0, 0.0)),
    ("vector", "vector3f", "(0, 1, 0)", 3, (0.0, 1.0, 0.0, 0.0)),
])
def test_every_primvar_reader_reads_its_primvar_with_its_fallback(tmp_path, reader, declared,
                                                                   fallback, width, expected):
    target = {1: "roughness", 3: "emissiveColor"}.get(width, "roughness")
    output = "" if width in (1, 3) else ""
    body = _material("M", f"{'color3f' if width == 3 else 'float'} inputs:{target}.connect = "
                          f"</M/Pv.outputs:result>", f"""
    def Shader "Pv"
    {{
        uniform token info:id = "UsdPrimvarReader_{reader}"
        token inputs:varname = "myData"
        {declared} inputs:fallback = {fallback}
        {declared} outputs:result{output}
    }}
""")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    _, program = material_of(sink)
    if width in (1, 3):
        assert program.instructions == (PrimvarRead(0, "myData", expected),)
        assert program.bindings == (Binding(target, 0, 0),)
        assert program.primvars == (("myData", width),)
        assert warnings_of(delegate, "/M") == []
    else:
        # float2/float4 results drive no float or colour input: a type mismatch, warned.
        assert program is None
        (warning,) = warnings_of(delegate, "/M")
        assert "input roughness" in warning and "/M/Pv" in warning and "type mismatch" in warning


def test_primvar_reader_defaults_are_the_specs(tmp_path):
    body = _material("M", "float inputs:roughness.connect = </M/Pv.outputs:result>", """
    def Shader "Pv"
    {
        uniform token info:id = "UsdPrimvarReader_float"
        string inputs:varname = "rough"
        float outputs:result
    }
""")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    assert material_of(sink)[1].instructions == (PrimvarRead(0, "rough", (0.0, 0.0, 0.0, 0.0)),)


def test_connections_through_material_and_nodegraph_interfaces(tmp_path, checker):
    body = f"""
def Material "M"
{{
    asset inputs:diffuseFile = {asset(checker)}
    float4 inputs:tint = (0.5, 0.25, 1, 1)
    string inputs:uvSet = "st"
    token outputs:surface.connect = </M/Surface.outputs:surface>
    def Shader "Surface"
    {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </M/Graph.outputs:color>
        float inputs:roughness.connect = </M/Graph.inputs:rough>
        token outputs:surface
    }}
    def NodeGraph "Graph"
    {{
        asset inputs:file.connect = </M.inputs:diffuseFile>
        float4 inputs:scale.connect = </M.inputs:tint>
        string inputs:uvSet.connect = </M.inputs:uvSet>
        float inputs:rough = 0.75
        color3f outputs:color.connect = </M/Graph/Tex.outputs:rgb>
        def Shader "Tex"
        {{
            uniform token info:id = "UsdUVTexture"
            asset inputs:file.connect = </M/Graph.inputs:file>
            float4 inputs:scale.connect = </M/Graph.inputs:scale>
            float2 inputs:st.connect = </M/Graph/St.outputs:result>
            float3 outputs:rgb
        }}
        def Shader "St"
        {{
            uniform token info:id = "UsdPrimvarReader_float2"
            string inputs:varname.connect = </M/Graph.inputs:uvSet>
            float2 outputs:result
        }}
    }}
}}
"""
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    desc, program = material_of(sink)
    assert desc.roughness == 0.75  # a NodeGraph input's value, through the connection
    assert program.instructions[0] == PrimvarRead(0, "st", (0.0, 0.0, 0.0, 0.0))
    assert program.instructions[1].scale == (0.5, 0.25, 1.0, 1.0)  # from the Material input
    assert program.bindings == (Binding("diffuseColor", 1, 0),)
    assert warnings_of(delegate, "/M") == []


def test_a_texture_used_by_two_inputs_is_looked_up_once_per_role(tmp_path, checker):
    # rgb -> diffuseColor and a -> opacity share one (colour) texture: conversion never
    # touches alpha; r -> roughness is data and gets its own raw texture.
    body = _material("M", """
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>
        float inputs:opacity.connect = </M/Tex.outputs:a>
        float inputs:roughness.connect = </M/Tex.outputs:r>
    """, _texture("M", file=asset(checker)) + _st_reader())
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    _, program = material_of(sink)
    assert len(program.textures) == 2
    lookups = [i for i in program.instructions if isinstance(i, TextureLookup)]
    assert len(lookups) == 2
    assert program.bindings == (Binding("diffuseColor", lookups[0].dst, 0),
                                Binding("roughness", lookups[1].dst, 0),
                                Binding("opacity", lookups[0].dst, 3))


def test_display_color_reader_into_diffuse_keeps_the_vertex_colour_path(tmp_path):
    body = _material("M", "color3f inputs:diffuseColor.connect = </M/Pv.outputs:result>", """
    def Shader "Pv"
    {
        uniform token info:id = "UsdPrimvarReader_float3"
        string inputs:varname = "displayColor"
        float3 outputs:result
    }
""")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    desc, program = material_of(sink)
    assert desc.use_vertex_color and program is None


# -- bad networks -------------------------------------------------------------------------

def _two_materials(bad_inputs: str, bad_nodes: str) -> str:
    """A bad material /Bad (its roughness 0.3 constant must survive) and a good /Good."""
    good = _material("Good", "float inputs:roughness = 0.2")
    bad = _material("Bad", f"float inputs:roughness = 0.3\n{bad_inputs}", bad_nodes)
    return usda(bad + good, "/Bad", "/Good")


def _check_rest_renders(delegate, sink):
    desc, _ = material_of(sink, mesh=0)
    assert desc.roughness == pytest.approx(0.3)
    good, good_program = material_of(sink, mesh=1)
    assert good.roughness == pytest.approx(0.2) and good_program is None
    assert warnings_of(delegate, "/Good") == []
    assert len(sink.meshes) == 2


def test_a_cycle_is_warned_and_the_input_falls_back_to_its_value(tmp_path, checker):
    text = _two_materials(
        "color3f inputs:diffuseColor = (0.1, 0.2, 0.3)\n"
        "color3f inputs:diffuseColor.connect = </Bad/Tex.outputs:rgb>",
        _texture("Bad", file=asset(checker), st="Xf") + """
    def Shader "Xf"
    {
        uniform token info:id = "UsdTransform2d"
        float2 inputs:in.connect = </Bad/Xf2.outputs:result>
        float2 outputs:result
    }
    def Shader "Xf2"
    {
        uniform token info:id = "UsdTransform2d"
        float2 inputs:in.connect = </Bad/Xf.outputs:result>
        float2 outputs:result
    }
""")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    warnings = warnings_of(delegate, "/Bad")
    cycle = [w for w in warnings if "cycle" in w]
    assert cycle and "/Bad/Xf" in cycle[0] and "input in" in cycle[0]
    desc, program = material_of(sink)
    # The cycle is cut where it closes (Xf2.in falls back to (0, 0)); the texture renders.
    assert program is not None and program.bindings[0].input == "diffuseColor"
    _check_rest_renders(delegate, sink)


def test_an_unknown_node_id_is_warned_and_the_input_keeps_its_value(tmp_path):
    text = _two_materials(
        "color3f inputs:diffuseColor = (0.1, 0.2, 0.3)\n"
        "color3f inputs:diffuseColor.connect = </Bad/Noise.outputs:out>", """
    def Shader "Noise"
    {
        uniform token info:id = "ND_noise3d_color3"
        color3f outputs:out
    }
""")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    (warning,) = warnings_of(delegate, "/Bad")
    assert "input diffuseColor" in warning and "/Bad/Noise" in warning
    assert "ND_noise3d_color3" in warning and "/Bad/Surface.inputs:diffuseColor" in warning
    desc, program = material_of(sink)
    assert program is None and desc.diffuse_color == pytest.approx((0.1, 0.2, 0.3))
    _check_rest_renders(delegate, sink)


def test_a_type_mismatch_is_warned_and_falls_back_to_the_spec_default(tmp_path, checker):
    text = _two_materials("color3f inputs:diffuseColor.connect = </Bad/Tex.outputs:r>",
                          _texture("Bad", file=asset(checker)) + _st_reader())
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    (warning,) = warnings_of(delegate, "/Bad")
    assert "input diffuseColor (color3f)" in warning and "/Bad/Tex.outputs:r (float)" in warning
    assert "type mismatch" in warning and "spec default (0.18, 0.18, 0.18)" in warning
    desc, program = material_of(sink)
    assert program is None and desc.diffuse_color == (0.18, 0.18, 0.18)
    _check_rest_renders(delegate, sink)


def test_a_string_primvar_reader_is_warned(tmp_path):
    text = _two_materials("float inputs:metallic.connect = </Bad/Pv.outputs:result>", """
    def Shader "Pv"
    {
        uniform token info:id = "UsdPrimvarReader_string"
        string inputs:varname = "name"
        string outputs:result
    }
""")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    (warning,) = warnings_of(delegate, "/Bad")
    assert "input metallic" in warning and "/Bad/Pv" in warning
    assert "UsdPrimvarReader_string" in warning
    _check_rest_renders(delegate, sink)


def test_a_connection_to_a_missing_prim_is_warned(tmp_path):
    text = _two_materials("float inputs:metallic.connect = </Bad/Nothing.outputs:r>", "")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    (warning,) = warnings_of(delegate, "/Bad")
    assert "input metallic" in warning and "/Bad/Nothing.outputs:r" in warning
    assert "does not exist" in warning
    _check_rest_renders(delegate, sink)


def _bad_file_case(tmp_path, file_text, extra=""):
    text = _two_materials(
        "color3f inputs:diffuseColor = (0.1, 0.2, 0.3)\n"
        "color3f inputs:diffuseColor.connect = </Bad/Tex.outputs:rgb>",
        _texture("Bad", file=file_text, extra=extra) + _st_reader())
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    (warning,) = warnings_of(delegate, "/Bad")
    assert "input diffuseColor" in warning and "/Bad/Tex" in warning and "input file" in warning
    _check_rest_renders(delegate, sink)
    return warning, material_of(sink)


def test_a_missing_file_falls_back_to_the_inputs_value(tmp_path):
    warning, (desc, program) = _bad_file_case(tmp_path, "@./no_such_texture.png@")
    assert "no_such_texture.png" in warning and "no such file" in warning
    assert program is None and desc.diffuse_color == pytest.approx((0.1, 0.2, 0.3))


def test_a_missing_file_with_an_authored_fallback_uses_the_textures_fallback(tmp_path):
    warning, (desc, program) = _bad_file_case(tmp_path, "@./no_such_texture.png@",
                                              "float4 inputs:fallback = (1, 0, 0, 1)")
    assert "fallback (1.0, 0.0, 0.0, 1.0) is used" in warning
    assert program.instructions[-1] == Constant(program.bindings[0].src, (1.0, 0.0, 0.0, 1.0))


def test_a_corrupt_file_is_warned(tmp_path):
    good = write_image(tmp_path / "good.png", np.zeros((64, 64, 3), dtype=np.uint8))
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(good.read_bytes()[:60])  # a PNG header and a few bytes of data
    warning, (desc, program) = _bad_file_case(tmp_path, asset(corrupt))
    assert "corrupt.png cannot be read" in warning
    assert program is None


def test_an_unsupported_file_is_warned(tmp_path):
    unsupported = tmp_path / "texture.psd2"
    unsupported.write_bytes(b"this is not an image format anyone reads")
    warning, (desc, program) = _bad_file_case(tmp_path, asset(unsupported))
    assert "texture.psd2 cannot be read as an image" in warning


def test_no_file_authored_is_warned(tmp_path):
    warning, (desc, program) = _bad_file_case(tmp_path, "@@")
    assert "no file is authored" in warning


def test_displacement_is_ignored_with_a_warning(tmp_path):
    body = _material("M", "float inputs:displacement = 0.5")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    (warning,) = warnings_of(delegate, "/M")
    assert "input displacement" in warning and "not supported" in warning


def test_an_interface_only_input_connected_to_a_node_keeps_its_value(tmp_path, checker):
    text = _two_materials("float inputs:opacityThreshold = 0.5\n"
                          "float inputs:opacityThreshold.connect = </Bad/Tex.outputs:a>",
                          _texture("Bad", file=asset(checker)) + _st_reader())
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    (warning,) = warnings_of(delegate, "/Bad")
    assert "input opacityThreshold is interface-only" in warning and "/Bad/Tex" in warning
    desc, program = material_of(sink)
    assert program is None and desc.opacity_threshold == 0.5
    _check_rest_renders(delegate, sink)


def test_an_interface_input_without_a_value_leaves_the_shader_inputs_own(tmp_path):
    body = """
def Material "M"
{
    color3f inputs:tint
    token outputs:surface.connect = </M/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor = (0.5, 0.25, 0.125)
        color3f inputs:diffuseColor.connect = </M.inputs:tint>
        token outputs:surface
    }
}
"""
    delegate, sink = compile_stage(stage_from_usda(tmp_path, usda(body, "/M")))
    desc, program = material_of(sink)
    assert program is None and desc.diffuse_color == pytest.approx((0.5, 0.25, 0.125))
    assert warnings_of(delegate, "/M") == []
