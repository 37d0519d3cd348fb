"""UsdShade: binding purposes, GeomSubsets, UsdPreviewSurface constants (with color
conversion), interface connections, primvar readers, textures, unknown shaders."""

import numpy as np
import OpenImageIO as oiio
import pytest
from stagekit import ACESCG_TOLERANCE, REC709_TO_ACESCG, bind, mesh, new_stage, populate, preview_material, quad

from tessera.renderer._usd import Sdf, UsdGeom, UsdShade
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.records import MaterialDesc


def _material_of(sink, instance=0, triangle=0):
    geometry = sink.meshes[sink.instances[instance].geometry]
    return sink.materials[int(geometry.material_ids[triangle])]


def test_every_preview_surface_input_reaches_the_material_with_colors_converted():
    stage = new_stage()
    q = quad(stage, "/Q")
    inputs = dict(diffuseColor=(0.5, 0.25, 0.125), emissiveColor=(2.0, 1.0, 0.0),
                  useSpecularWorkflow=1, specularColor=(0.9, 0.8, 0.7), metallic=0.3,
                  roughness=0.2, clearcoat=0.6, clearcoatRoughness=0.05, opacity=0.4,
                  opacityThreshold=0.1, ior=1.33, normal=(0.0, 0.6, 0.8))
    bind(q.GetPrim(), preview_material(stage, "/Looks/M", **inputs))
    color = ColorManager("lin_ap1_scene")
    delegate, sink = populate(stage, color=color)
    m = _material_of(sink)
    for name in ("diffuseColor", "emissiveColor", "specularColor"):
        field = {"diffuseColor": "diffuse_color", "emissiveColor": "emissive_color",
                 "specularColor": "specular_color"}[name]
        assert getattr(m, field) == pytest.approx(REC709_TO_ACESCG @ inputs[name],
                                                  abs=ACESCG_TOLERANCE)
    assert m.use_specular_workflow is True
    assert (m.metallic, m.roughness, m.clearcoat, m.clearcoat_roughness) == pytest.approx(
        (0.3, 0.2, 0.6, 0.05))
    assert (m.opacity, m.opacity_threshold, m.ior) == pytest.approx((0.4, 0.1, 1.33))
    assert m.normal == pytest.approx((0.0, 0.6, 0.8))
    assert delegate.problems == []


def test_unauthored_inputs_keep_the_specifications_defaults():
    stage = new_stage()
    q = quad(stage, "/Q")
    bind(q.GetPrim(), preview_material(stage, "/Looks/M"))
    delegate, sink = populate(stage)
    assert _material_of(sink) == MaterialDesc()
    assert MaterialDesc().diffuse_color == (0.18, 0.18, 0.18)
    assert MaterialDesc().roughness == 0.5 and MaterialDesc().ior == 1.5


def test_a_color_authored_in_another_space_is_converted_by_its_metadata():
    stage = new_stage()
    q = quad(stage, "/Q")
    material = preview_material(stage, "/Looks/M", diffuseColor=(0.5, 0.5, 0.5))
    shader = UsdShade.Shader(stage.GetPrimAtPath("/Looks/M/Surface"))
    shader.GetInput("diffuseColor").GetAttr().SetColorSpace("srgb_rec709_scene")
    bind(q.GetPrim(), material)
    delegate, sink = populate(stage, color=ColorManager("lin_rec709_scene"))
    # sRGB 0.5 decodes to 0.21404 linear.
    assert _material_of(sink).diffuse_color == pytest.approx((0.21404,) * 3, abs=1e-4)


def test_interface_inputs_drive_shader_inputs():
    stage = new_stage()
    q = quad(stage, "/Q")
    material = preview_material(stage, "/Looks/M")
    iface = material.CreateInput("tint", Sdf.ValueTypeNames.Color3f)
    iface.Set((0.1, 0.2, 0.3))
    shader = UsdShade.Shader(stage.GetPrimAtPath("/Looks/M/Surface"))
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(iface)
    bind(q.GetPrim(), material)
    delegate, sink = populate(stage)
    assert _material_of(sink).diffuse_color == pytest.approx((0.1, 0.2, 0.3), abs=1e-6)


@pytest.mark.parametrize("purposes, expected", [
    (["full", ""], "Full"),
    (["preview", ""], "Preview"),
    (["", "full"], "All"),
    (["preview"], "Preview"),
    (["nonexistent"], None),
])
def test_material_binding_purposes_pick_the_binding_in_order(purposes, expected):
    stage = new_stage()
    q = quad(stage, "/Q")
    colors = {"All": (1, 0, 0), "Full": (0, 1, 0), "Preview": (0, 0, 1)}
    for name, purpose in (("All", ""), ("Full", "full"), ("Preview", "preview")):
        bind(q.GetPrim(), preview_material(stage, f"/Looks/{name}", diffuseColor=colors[name]),
             purpose)
    delegate, sink = populate(stage, material_binding_purposes=purposes)
    got = _material_of(sink).diffuse_color
    if expected is None:  # no binding for the purpose: the displayColor fallback
        assert got == pytest.approx((0.18, 0.18, 0.18), abs=1e-6)
    else:
        assert got == pytest.approx(colors[expected])


def test_only_full_listed_ignores_an_allpurpose_binding():
    stage = new_stage()
    q = quad(stage, "/Q")
    bind(q.GetPrim(), preview_material(stage, "/Looks/All", diffuseColor=(1, 0, 0)))
    delegate, sink = populate(stage, material_binding_purposes=["full"])
    assert _material_of(sink).diffuse_color == pytest.approx((0.18, 0.18, 0.18), abs=1e-6)


def test_geom_subsets_give_per_face_materials():
    stage = new_stage()
    pts = [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)]
    m = mesh(stage, "/M", pts, [4, 4], [0, 1, 4, 3, 1, 2, 5, 4])
    base = preview_material(stage, "/Looks/Base", diffuseColor=(1, 1, 1))
    red = preview_material(stage, "/Looks/Red", diffuseColor=(1, 0, 0))
    bind(m.GetPrim(), base)
    subset = UsdShade.MaterialBindingAPI(m.GetPrim()).CreateMaterialBindSubset(
        "right", [1], UsdGeom.Tokens.face)
    bind(subset.GetPrim(), red)
    delegate, sink = populate(stage)
    geometry = sink.meshes[0]
    colors = [sink.materials[int(i)].diffuse_color for i in geometry.material_ids]
    assert colors[:2] == [pytest.approx((1, 1, 1))] * 2
    assert colors[2:] == [pytest.approx((1, 0, 0))] * 2


def test_an_unknown_shader_falls_back_with_a_warning_naming_the_prim():
    stage = new_stage()
    q = quad(stage, "/World/Q")
    q.CreateDisplayColorAttr([(0.2, 0.4, 0.6)])
    material = UsdShade.Material.Define(stage, "/Looks/Weird")
    shader = UsdShade.Shader.Define(stage, "/Looks/Weird/S")
    shader.CreateIdAttr("ND_standard_surface_surfaceshader")
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    bind(q.GetPrim(), material)
    delegate, sink = populate(stage, file="shot.usda")
    assert _material_of(sink).diffuse_color == pytest.approx((0.2, 0.4, 0.6), abs=1e-6)
    [problem] = [p for p in delegate.problems if p.prim]  # not the stage's "no light"
    assert problem.prim == "/World/Q" and problem.file == "shot.usda" and not problem.skipped
    assert "/Looks/Weird" in problem.message and "ND_standard_surface" in problem.message


def test_a_primvar_reader_of_display_color_makes_the_material_use_vertex_colors():
    stage = new_stage()
    q = quad(stage, "/Q")
    pv = q.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
    pv.Set([(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)])
    material = preview_material(stage, "/Looks/M", roughness=0.3)
    reader = UsdShade.Shader.Define(stage, "/Looks/M/Reader")
    reader.CreateIdAttr("UsdPrimvarReader_float3")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("displayColor")
    surface = UsdShade.Shader(stage.GetPrimAtPath("/Looks/M/Surface"))
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        reader.ConnectableAPI(), "result")
    bind(q.GetPrim(), material)
    delegate, sink = populate(stage)
    m = _material_of(sink)
    assert m.use_vertex_color and m.roughness == pytest.approx(0.3)
    colors = sink.meshes[0].colors
    corner_points = sink.meshes[0].triangles
    expected = np.array([(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)], dtype=np.float32)[corner_points]
    assert np.allclose(colors, expected)


def test_a_texture_input_becomes_a_texture_lookup_of_the_prepared_file(tmp_path):
    # A 2x1 sRGB texture (white, black) driving diffuseColor with a scale: the material
    # keeps its constants and gets a program that samples the prepared (decoded) file.
    path = tmp_path / "half.png"
    spec = oiio.ImageSpec(2, 1, 3, oiio.UINT8)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(np.array([[[255, 255, 255], [0, 0, 0]]], dtype=np.uint8))
    out.close()
    stage = new_stage()
    q = quad(stage, "/Q")
    material = preview_material(stage, "/Looks/M")
    texture = UsdShade.Shader.Define(stage, "/Looks/M/Tex")
    texture.CreateIdAttr("UsdUVTexture")
    texture.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(path))
    texture.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((0.5, 0.5, 0.5, 1))
    surface = UsdShade.Shader(stage.GetPrimAtPath("/Looks/M/Surface"))
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        texture.ConnectableAPI(), "rgb")
    bind(q.GetPrim(), material)
    delegate, sink = populate(stage)
    assert _material_of(sink) == MaterialDesc()  # the constants stay the spec's
    program = sink.programs[int(sink.meshes[0].material_ids[0])]
    lookup = program.instructions[-1]
    assert lookup.scale == (0.5, 0.5, 0.5, 1.0)
    assert [(b.input, b.src, b.component) for b in program.bindings] == [
        ("diffuseColor", lookup.dst, 0)]
    texels = oiio.ImageBuf(program.textures[lookup.texture].path).get_pixels(oiio.FLOAT)
    assert texels[0, :, :3].tolist() == [[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]
    assert not any("average" in p.message for p in delegate.problems)


# A stage as Houdini's Solaris writes it: an unnamed-purpose `material:binding` and
# RenderSettings' materialBindingPurposes = ["full", "allPurpose"] (the token's name, not
# UsdShadeTokens->allPurpose, which is the empty token).
HOUDINI_STAGE = """#usda 1.0
(
    defaultPrim = "World"
    metersPerUnit = 1
    upAxis = "Y"
    renderSettingsPrimPath = "/Render/rendersettings"
)

def Xform "World"
{
    def Mesh "card" (
        prepend apiSchemas = ["MaterialBindingAPI"]
    )
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
        rel material:binding = </materials/glow>
        uniform token subdivisionScheme = "none"
    }

    def Camera "camera1"
    {
        token projection = "orthographic"
        float horizontalAperture = 10
        float verticalAperture = 10
        float2 clippingRange = (0.01, 100)
        double3 xformOp:translate = (0, 0, 5)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }
}

def Scope "materials"
{
    def Material "glow"
    {
        token outputs:surface.connect = </materials/glow/surface.outputs:surface>

        def Shader "surface"
        {
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor = (0, 0, 0)
            color3f inputs:emissiveColor = (0.25, 0.5, 0.75)
            token outputs:surface
        }
    }
}

def Scope "Render"
{
    def RenderSettings "rendersettings"
    {
        rel camera = </World/camera1>
        uniform token[] includedPurposes = ["default"]
        uniform token[] materialBindingPurposes = ["full", "allPurpose"]
        token renderingColorSpace = "lin_rec709_scene"
        rel products = </Render/Products/renderproduct>
        uniform int2 resolution = (4, 4)
        int tessera:samples = 4
    }

    def Scope "Products"
    {
        def RenderProduct "renderproduct"
        {
            rel orderedVars = </Render/Products/renderproduct/Vars/Beauty>
            token productName = "PRODUCT"
            token productType = "raster"

            def Scope "Vars"
            {
                def RenderVar "Beauty"
                {
                    uniform token dataType = "color4f"
                    uniform string sourceName = "C"
                    uniform token sourceType = "raw"
                }
            }
        }
    }
}
"""


def test_allpurpose_named_by_houdini_is_the_unnamed_binding_purpose(tmp_path):
    """["full", "allPurpose"] must find the card's purpose-less binding: the card then
    shows its emissive colour exactly (no lights, black diffuse: emission is all a camera
    ray brings back, the same value at every sample). Dropping the binding gives the
    displayColor fallback, which is black without lights."""
    from tessera.renderer.output import read_exr
    from tessera.renderer.session import RenderSession

    path = tmp_path / "houdini.usda"
    path.write_text(HOUDINI_STAGE.replace("PRODUCT", str(tmp_path / "beauty.exr")))
    with RenderSession(path) as session:
        assert session.render_spec(1).material_binding_purposes == ["full", "allPurpose"]
        result = session.render_frame(1)
    assert not any("glow" in w or "fallback" in w for w in result.stats.warnings)
    spec, pixels = read_exr(result.outputs[0])
    rgb = pixels[..., [list(spec.channelnames).index(c) for c in "RGB"]]
    # Every pixel sees the card; float32 rounding of the filter's weighted mean only.
    assert np.allclose(rgb, (0.25, 0.5, 0.75), rtol=1e-6), rgb


@pytest.mark.parametrize("purposes, expected", [
    (["full", "allPurpose"], "Full"),
    (["allPurpose", "full"], "All"),
    (["preview", "full", ""], "Full"),
])
def test_listed_purposes_are_tried_in_order_with_allpurpose_by_either_name(purposes, expected):
    """A prim with full and allPurpose bindings (no preview one): each listed purpose takes
    only its own bindings, so a later `full` beats a still later allPurpose."""
    stage = new_stage()
    q = quad(stage, "/Q")
    colors = {"All": (1, 0, 0), "Full": (0, 1, 0)}
    for name, purpose in (("All", ""), ("Full", "full")):
        bind(q.GetPrim(), preview_material(stage, f"/Looks/{name}", diffuseColor=colors[name]),
             purpose)
    delegate, sink = populate(stage, material_binding_purposes=purposes)
    assert _material_of(sink).diffuse_color == pytest.approx(colors[expected])


def test_a_geom_subset_with_out_of_range_indices_keeps_its_valid_faces():
    stage = new_stage()
    pts = [(x, y, 0) for y in (0, 1) for x in range(4)]
    m = mesh(stage, "/World/M", pts, [4, 4, 4], [0, 1, 5, 4, 1, 2, 6, 5, 2, 3, 7, 6])
    bind(m.GetPrim(), preview_material(stage, "/Looks/Base", diffuseColor=(1, 1, 1)))
    subset = UsdShade.MaterialBindingAPI(m.GetPrim()).CreateMaterialBindSubset(
        "right", [1, 5, -2, 2], UsdGeom.Tokens.face)
    bind(subset.GetPrim(), preview_material(stage, "/Looks/Red", diffuseColor=(1, 0, 0)))
    delegate, sink = populate(stage, file="shot.usda")
    geometry = sink.meshes[0]
    colors = [sink.materials[int(i)].diffuse_color for i in geometry.material_ids]
    # Two triangles per quad: face 0 keeps the mesh's material, faces 1 and 2 the subset's.
    assert colors == [pytest.approx((1, 1, 1))] * 2 + [pytest.approx((1, 0, 0))] * 4
    [problem] = [p for p in delegate.problems if p.prim]  # not the stage's "no light"
    assert problem.prim == "/World/M" and problem.file == "shot.usda" and not problem.skipped
    assert "right" in problem.message and "(5, -2)" in problem.message
