"""A MaterialX document translates into the prims, ids, types, values and connections
OpenUSD's usdMtlx gives (pxr/usd/usdMtlx/reader.cpp and its testenv baselines)."""

from pathlib import Path

import pytest

from tessera.renderer._usd import Gf, Sdf, Usd, UsdShade
from tessera.renderer.delegate.mtlx.document import MtlxReadError, read_document
from tessera.renderer.delegate.mtlx.reader import document_color_space, translate

DOCUMENTS = Path(__file__).resolve().parent / "documents"
# usd-wg's MaterialXTest among the public assets beside the checkouts (/work/shared/assets).
USD_WG = next((p / "shared" / "assets" / "usd-wg" / "MaterialXTest"
               for p in Path(__file__).resolve().parents if (p / "shared" / "assets").is_dir()),
              Path("/nonexistent"))
needs_usd_wg = pytest.mark.skipif(not USD_WG.is_dir(), reason="the shared public assets are not here")
N = Sdf.ValueTypeNames


def translated(name: str | Path) -> tuple[Usd.Stage, list[str]]:
    path = name if isinstance(name, Path) else DOCUMENTS / name
    warnings: list[str] = []
    read = read_document(str(path))
    layer = translate(read.document, str(path), warnings.append)
    return Usd.Stage.Open(layer), read.warnings + warnings


def source(stage: Usd.Stage, attr_path: str) -> str:
    attr = stage.GetAttributeAtPath(attr_path)
    sources = attr.GetConnections()
    assert len(sources) == 1, (attr_path, sources)
    return str(sources[0])


def test_a_material_with_a_nodegraph_has_usdmtlx_layout():
    stage, warnings = translated("graph.mtlx")
    assert warnings == []
    material = UsdShade.Material(stage.GetPrimAtPath("/MaterialX/Materials/M_wood"))
    assert material
    # The shader under the material references the one that carries the nodedef id.
    shader = stage.GetPrimAtPath("/MaterialX/Materials/M_wood/SR_wood")
    assert shader.GetReferences() and shader.GetPrimStack()[-1].path == Sdf.Path("/MaterialX/Shaders/SR_wood")
    assert UsdShade.Shader(shader).GetIdAttr().Get() == "ND_open_pbr_surface_surfaceshader"
    assert source(stage, "/MaterialX/Materials/M_wood.outputs:mtlx:surface") == \
        "/MaterialX/Materials/M_wood/SR_wood.outputs:surface"
    assert source(stage, "/MaterialX/Materials/M_wood.outputs:mtlx:displacement") == \
        "/MaterialX/Materials/M_wood/DS_wood.outputs:displacement"
    # Every nodedef input is on the material's interface; the document's values are there.
    assert material.GetInput("base_weight").Get() == pytest.approx(0.9)
    assert material.GetInput("coat_weight") and material.GetInput("coat_weight").Get() is None
    assert source(stage, "/MaterialX/Materials/M_wood/SR_wood.inputs:coat_weight") == \
        "/MaterialX/Materials/M_wood.inputs:coat_weight"
    # Graph-driven inputs go to the graph, seen through the material's reference to it.
    assert source(stage, "/MaterialX/Materials/M_wood/SR_wood.inputs:base_color") == \
        "/MaterialX/Materials/M_wood/NG_wood.outputs:base_color"
    graph = stage.GetPrimAtPath("/MaterialX/Materials/M_wood/NG_wood")
    assert graph.IsA(UsdShade.NodeGraph)
    assert graph.GetPrimStack()[-1].path == Sdf.Path("/MaterialX/NodeGraphs/NG_wood")


def test_graph_nodes_get_nodedef_ids_connections_and_outputs():
    stage, _ = translated("graph.mtlx")
    ng = "/MaterialX/NodeGraphs/NG_wood"
    ids = {p.GetName(): UsdShade.Shader(p).GetIdAttr().Get() for p in stage.GetPrimAtPath(ng).GetChildren()}
    assert ids == {"uv": "ND_texcoord_vector2", "albedo": "ND_image_color3", "rough_map": "ND_image_float",
                   "tinted": "ND_multiply_color3", "split": "ND_separate3_color3"}
    assert source(stage, f"{ng}/albedo.inputs:texcoord") == f"{ng}/uv.outputs:out"
    assert source(stage, f"{ng}/tinted.inputs:in2") == f"{ng}.inputs:tint"  # interfacename
    assert source(stage, f"{ng}.outputs:base_color") == f"{ng}/tinted.outputs:out"
    assert source(stage, f"{ng}.outputs:red") == f"{ng}/split.outputs:outr"  # multi-output node
    split = UsdShade.Shader(stage.GetPrimAtPath(f"{ng}/split"))
    assert sorted(o.GetBaseName() for o in split.GetOutputs()) == ["outb", "outg", "outr"]


def test_types_values_colorspace_and_fileprefix_are_those_of_usdmtlx():
    stage, _ = translated("graph.mtlx")
    ng = "/MaterialX/NodeGraphs/NG_wood"
    albedo_file = stage.GetAttributeAtPath(f"{ng}/albedo.inputs:file")
    assert albedo_file.GetTypeName() == N.Asset
    assert albedo_file.Get().path == "textures/wood.png"  # the document's fileprefix applied
    # A colour image's filename carries a colour space other than the document's ...
    assert albedo_file.GetColorSpace() == "srgb_texture"
    # ... a float image's (in the document's colour space) carries none.
    assert not stage.GetAttributeAtPath(f"{ng}/rough_map.inputs:file").HasColorSpace()
    assert stage.GetAttributeAtPath(f"{ng}/albedo.inputs:texcoord").GetTypeName() == N.Float2
    assert stage.GetAttributeAtPath(f"{ng}.inputs:tint").GetTypeName() == N.Color3f
    assert stage.GetAttributeAtPath(f"{ng}.inputs:tint").Get() == Gf.Vec3f(1, 0.5, 0.25)
    material = "/MaterialX/Materials/M_wood"
    assert stage.GetAttributeAtPath(f"{material}.inputs:geometry_thin_walled").Get() is True
    assert stage.GetAttributeAtPath(f"{material}.inputs:geometry_thin_walled").GetTypeName() == N.Bool
    assert stage.GetAttributeAtPath(f"{material}.inputs:specular_color").GetColorSpace() == "srgb_texture"
    # The document's colour space is the layer's, where consumers can read it back.
    assert document_color_space(stage.GetPrimAtPath(f"{ng}/albedo")) == "lin_rec709"
    prim = stage.GetPrimAtPath(material)
    assert "MaterialXInfoAPI" in prim.GetAppliedSchemas() or \
        "MaterialXInfoAPI" in prim.GetMetadata("apiSchemas").GetAddedOrExplicitItems()
    assert prim.GetAttribute("info:mtlx:version").Get() == "1.39"


def test_top_level_nodes_become_the_implicit_nodegraph():
    stage, warnings = translated("graphless.mtlx")
    assert warnings == []
    assert source(stage, "/MaterialX/Materials/M_half_red/SR_half_red.inputs:diffuseColor") == \
        "/MaterialX/Materials/M_half_red/NodeGraphs/half_red.outputs:out"
    assert stage.GetPrimAtPath("/MaterialX/NodeGraphs").GetTypeName() == ""
    assert UsdShade.Shader(stage.GetPrimAtPath("/MaterialX/NodeGraphs/half_red")).GetIdAttr().Get() == \
        "ND_multiply_color3FA"
    assert stage.GetAttributeAtPath("/MaterialX/Materials/M_half_red.inputs:useSpecularWorkflow").Get() == 1


@needs_usd_wg
def test_usd_wg_plastic_translates_as_usdmtlx_flattened_it():
    """usd-wg's basic_flatten.usda is usdMtlx's own output for the same document: the
    material's interface (names, types, values) and the shader id must be the same."""
    stage, warnings = translated(USD_WG / "usd_preview_surface_plastic.mtlx")
    assert warnings == []
    reference = Usd.Stage.Open(str(USD_WG / "basic_flatten.usda"))
    ours = UsdShade.Material(stage.GetPrimAtPath("/MaterialX/Materials/USD_Plastic"))
    theirs = UsdShade.Material(reference.GetPrimAtPath("/MaterialX/Materials/USD_Plastic"))

    def interface(material):
        return {i.GetBaseName(): (str(i.GetTypeName()), i.Get()) for i in material.GetInputs()}

    assert interface(ours) == interface(theirs) | {"opacityMode": ("int", None)}  # 1.39's nodedef
    shader = UsdShade.Shader(stage.GetPrimAtPath("/MaterialX/Materials/USD_Plastic/SR_plastic"))
    assert shader.GetIdAttr().Get() == "ND_UsdPreviewSurface_surfaceshader"


@needs_usd_wg
def test_usd_wg_brass_nodegraph_matches_usdmtlx_flattened_graph():
    stage, warnings = translated(USD_WG / "standard_surface_brass_tiled.mtlx")
    assert len(warnings) == 1 and "repeats the prefix" in warnings[0] and "image_roughness" in warnings[0]
    reference = Usd.Stage.Open(str(USD_WG / "basicTextured_flatten.usda"))
    for node in ("image_color", "image_roughness"):
        ours = UsdShade.Shader(stage.GetPrimAtPath(f"/MaterialX/NodeGraphs/NG_brass1/{node}"))
        theirs = UsdShade.Shader(reference.GetPrimAtPath(f"/MaterialX/NodeGraphs/NG_brass1/{node}"))
        assert ours.GetIdAttr().Get() == theirs.GetIdAttr().Get()
        assert {i.GetBaseName() for i in ours.GetInputs()} == {i.GetBaseName() for i in theirs.GetInputs()}
        assert ours.GetInput("file").GetAttr().GetColorSpace() == theirs.GetInput("file").GetAttr().GetColorSpace()
        # That old usdMtlx ignored fileprefix (the usd-wg readme says so); MaterialX 1.39
        # and today's usdMtlx prepend it: textures/ + ./textures/... Where that file does
        # not exist and the value alone names one that does (the roughness map), the value
        # alone is read, warned; brass_color.jpg is missing either way, prefixed as 1.39 says.
        prefixed = "./textures/" + theirs.GetInput("file").Get().path.replace("textures/", "./textures/", 1)
        expected = prefixed if node == "image_color" else prefixed.removeprefix("./textures/")
        assert ours.GetInput("file").Get().path == expected
    assert source(stage, "/MaterialX/Materials/Tiled_Brass/SR_brass1.inputs:coat_color") == \
        "/MaterialX/Materials/Tiled_Brass/NG_brass1.outputs:out_color"


def test_an_unknown_node_is_a_warning_naming_file_and_node():
    stage, warnings = translated("unknown_node.mtlx")
    text = "\n".join(warnings)
    assert "unknown_node.mtlx" in text
    assert "'mystery'" in text and "frobnicate" in text
    assert "'SR_unknown'" in text and "made_up_surface" in text
    # The unknown graph node has no id and no outputs; the rest is translated.
    mystery = UsdShade.Shader(stage.GetPrimAtPath("/MaterialX/NodeGraphs/NG/mystery"))
    assert not mystery.GetIdAttr().Get() and not mystery.GetOutputs()
    assert UsdShade.Material(stage.GetPrimAtPath("/MaterialX/Materials/M_known")).GetSurfaceOutput("mtlx")
    unknown = UsdShade.Material(stage.GetPrimAtPath("/MaterialX/Materials/M_unknown"))
    assert unknown and not unknown.GetSurfaceOutput("mtlx")


def test_xinclude_is_read_relative_to_the_including_file():
    stage, warnings = translated(DOCUMENTS / "include" / "main.mtlx")
    assert warnings == []
    shader = UsdShade.Shader(stage.GetPrimAtPath("/MaterialX/Materials/M_included/SR_included"))
    assert shader.GetIdAttr().Get() == "ND_gltf_pbr_surfaceshader"
    assert stage.GetAttributeAtPath("/MaterialX/Materials/M_included.inputs:metallic").Get() == 1


def test_a_missing_xinclude_is_a_warning_and_the_rest_is_read():
    stage, warnings = translated(DOCUMENTS / "include" / "missing_include.mtlx")
    assert len(warnings) == 1
    assert "missing_include.mtlx" in warnings[0] and "not_there.mtlx" in warnings[0]
    assert stage.GetPrimAtPath("/MaterialX/Materials/M_included/SR_included")


def test_a_document_that_does_not_parse_raises_naming_the_file(tmp_path):
    bad = tmp_path / "broken.mtlx"
    bad.write_text("<materialx version='1.39'><standard_surface name='x'")
    with pytest.raises(MtlxReadError) as caught:
        read_document(str(bad))
    assert str(bad) in str(caught.value)


def test_looks_become_variants_collections_and_look_variants():
    stage, warnings = translated("looks.mtlx")
    assert warnings == []
    material = stage.GetPrimAtPath("/MaterialX/Materials/M_paint")
    paint = material.GetVariantSet("paint")
    assert sorted(paint.GetVariantNames()) == ["blue", "red"]
    assert paint.GetVariantSelection() == ""
    red = stage.GetPrimAtPath("/MaterialX/Looks/red_car/Materials/ma_body")
    assert red.GetVariantSet("paint").GetVariantSelection() == "red"
    assert red.GetAttribute("inputs:base_color").Get() == Gf.Vec3f(0.8, 0.1, 0.1)
    binding = UsdShade.MaterialBindingAPI(stage.GetPrimAtPath("/MaterialX/Looks/red_car"))
    rel = binding.GetCollectionBindingRel("ma_body")
    assert [str(t) for t in rel.GetTargets()] == ["/MaterialX/Looks/red_car.collection:c_body",
                                                  "/MaterialX/Looks/red_car/Materials/ma_body"]
    root = stage.GetPrimAtPath("/ModelRoot")
    assert sorted(root.GetVariantSet("LookVariant").GetVariantNames()) == ["blue_car", "red_car"]
    root.GetVariantSet("LookVariant").SetVariantSelection("blue_car")
    blue = stage.GetPrimAtPath("/ModelRoot/Materials/ma_body")
    assert blue.GetAttribute("inputs:base_color").Get() == Gf.Vec3f(0.1, 0.1, 0.8)


def test_a_type_mismatch_is_a_warning_naming_file_node_and_input():
    stage, warnings = translated("type_mismatch.mtlx")
    text = "\n".join(warnings)
    assert "type_mismatch.mtlx" in text
    assert "'SR_wrong'" in text and "input 'base_color' is float" in text and "color3" in text
    assert "'sum'" in text and "input 'in2' is string" in text
    assert not UsdShade.Material(stage.GetPrimAtPath("/MaterialX/Materials/M_wrong")).GetSurfaceOutput("mtlx")
    assert UsdShade.Material(stage.GetPrimAtPath("/MaterialX/Materials/M_graph")).GetSurfaceOutput("mtlx")


def test_a_custom_nodedef_graph_is_translated_and_its_node_keeps_the_custom_id():
    stage, warnings = translated("custom_node.mtlx")
    assert warnings == []
    graph = UsdShade.NodeGraph(stage.GetPrimAtPath("/MaterialX/NodeGraphs/ND_tint_color3"))
    assert sorted(i.GetBaseName() for i in graph.GetInputs()) == ["amount", "in"]
    assert graph.GetInput("amount").Get() == pytest.approx(0.5)
    assert source(stage, "/MaterialX/NodeGraphs/ND_tint_color3/scaled.inputs:in2") == \
        "/MaterialX/NodeGraphs/ND_tint_color3.inputs:amount"
    node = UsdShade.Shader(stage.GetPrimAtPath("/MaterialX/NodeGraphs/NG_main/tinted"))
    assert node.GetIdAttr().Get() == "ND_tint_color3" and node.GetOutput("out")
    assert node.GetInput("in").Get() == Gf.Vec3f(0.2, 0.4, 0.8)
