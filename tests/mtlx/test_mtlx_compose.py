"""`.mtlx` documents referenced, payloaded or sublayered from USD compose when a stage is
opened (renderer/delegate/mtlx/compose.py), and the stage's own composition is unchanged."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from stagekit import cornell_like, new_stage, render_settings

from tessera.renderer import sandbox
from tessera.renderer._usd import Sdf, UsdShade
from tessera.renderer.delegate.mtlx import compose
from tessera.renderer.session import RenderSession, _composition_problems, open_stage

DOCUMENTS = Path(__file__).resolve().parent / "documents"
REPO = Path(__file__).resolve().parents[2]


def write_layer(path: Path, text: str) -> Path:
    path.write_text("#usda 1.0\n" + text)
    return path


@pytest.fixture
def folder(tmp_path):
    shutil.copytree(DOCUMENTS, tmp_path / "mtlx")
    return tmp_path


def test_a_referenced_mtlx_composes_with_no_error(folder):
    root = write_layer(folder / "scene.usda", '''
def Scope "Looks" (references = @./mtlx/graph.mtlx@</MaterialX>) {}
''')
    stage = open_stage(root)
    assert stage.GetCompositionErrors() == []
    material = UsdShade.Material(stage.GetPrimAtPath("/Looks/Materials/M_wood"))
    output, name, _ = material.GetSurfaceOutput("mtlx").GetConnectedSource()
    assert output.GetPath() == Sdf.Path("/Looks/Materials/M_wood/SR_wood") and name == "surface"
    assert UsdShade.Shader(output.GetPrim()).GetIdAttr().Get() == "ND_open_pbr_surface_surfaceshader"
    # The graph's texture is anchored to the .mtlx, as the document's own layer would be.
    file = stage.GetAttributeAtPath("/Looks/NodeGraphs/NG_wood/albedo.inputs:file").Get()
    assert file.resolvedPath == "" and file.path == "textures/wood.png"  # no such file: unresolved
    layer = [la for la in stage.GetUsedLayers() if la.realPath.endswith("graph.mtlx")]
    assert len(layer) == 1 and layer[0].identifier == f"{folder}/mtlx/graph.mtlx:SDF_FORMAT_ARGS:target=usd"


def test_a_sublayered_and_a_payloaded_mtlx_compose(folder):
    root = write_layer(folder / "scene.usda", '''(
    subLayers = [@./mtlx/graphless.mtlx@]
)
def "Payloaded" (payload = @./mtlx/include/main.mtlx@</MaterialX/Materials>) {}
''')
    stage = open_stage(root)
    assert stage.GetCompositionErrors() == []
    assert stage.GetPrimAtPath("/MaterialX/Materials/M_half_red/SR_half_red")
    assert stage.GetPrimAtPath("/Payloaded/M_included/SR_included")
    assert [str(la.identifier) for la in stage.GetLayerStack()][-1] == \
        f"{folder}/mtlx/graphless.mtlx:SDF_FORMAT_ARGS:target=usd"


def test_the_stage_own_layers_are_unchanged_and_the_translation_is_never_saved(folder):
    root = write_layer(folder / "scene.usda", '''
def "A" (references = @./mtlx/graph.mtlx@</MaterialX/Materials/M_wood>) {}
''')
    before = root.read_text()
    stage = open_stage(root)
    assert stage.GetRootLayer().ExportToString().split("\n", 1)[1] == \
        Sdf.Layer.OpenAsAnonymous(str(root)).ExportToString().split("\n", 1)[1]
    # The translation is an in-memory layer under the .mtlx's name: saving it is refused
    # (an error), never usda written over the document.
    with pytest.raises(Exception, match="saving not allowed"):
        stage.Save()
    assert root.read_text() == before
    assert (folder / "mtlx" / "graph.mtlx").read_text() == (DOCUMENTS / "graph.mtlx").read_text()
    translated = next(la for la in stage.GetUsedLayers() if la.realPath.endswith("graph.mtlx"))
    assert not translated.permissionToSave and not translated.permissionToEdit


def test_an_mtlx_in_a_variant_composes_when_selected(folder):
    root = write_layer(folder / "scene.usda", '''
def "Asset" (
    variants = { string look = "plain" }
    prepend variantSets = "look"
)
{
    variantSet "look" = {
        "plain" {}
        "wood" {
            def "Mtl" (references = @./mtlx/graph.mtlx@</MaterialX>) {}
        }
    }
}
''')
    stage = open_stage(root)
    stage.GetPrimAtPath("/Asset").GetVariantSet("look").SetVariantSelection("wood")
    assert stage.GetCompositionErrors() == []
    assert stage.GetPrimAtPath("/Asset/Mtl/Materials/M_wood")


def test_a_changed_document_is_translated_again(folder):
    doc = folder / "mtlx" / "graphless.mtlx"
    root = write_layer(folder / "scene.usda", '''
def "M" (references = @./mtlx/graphless.mtlx@</MaterialX>) {}
''')
    stage = open_stage(root)
    assert stage.GetAttributeAtPath("/M/Materials/M_half_red.inputs:roughness").Get() == pytest.approx(0.25)
    del stage
    doc.write_text(doc.read_text().replace('value="0.25"', 'value="0.75"'))
    st = os.stat(doc)
    os.utime(doc, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    stage = open_stage(root)
    assert stage.GetAttributeAtPath("/M/Materials/M_half_red.inputs:roughness").Get() == pytest.approx(0.75)


def test_an_mtlx_that_does_not_parse_is_a_warning_and_the_rest_composes(folder):
    (folder / "mtlx" / "broken.mtlx").write_text("<materialx version='1.39'><oops")
    root = write_layer(folder / "scene.usda", '''
def "Good" (references = @./mtlx/graphless.mtlx@</MaterialX>) {}
def "Bad" (references = @./mtlx/broken.mtlx@</MaterialX>) {}
''')
    layers = compose.prepare(str(root))
    assert layers.failed == [f"{folder}/mtlx/broken.mtlx"]
    assert any("broken.mtlx" in w and "not a readable MaterialX document" in w for w in layers.warnings)
    stage = open_stage(root)
    assert stage.GetPrimAtPath("/Good/Materials/M_half_red")


def test_mtlx_files_and_includes_are_checked_against_the_job_roots(folder, tmp_path_factory):
    outside = tmp_path_factory.mktemp("outside")
    shutil.copy(DOCUMENTS / "graphless.mtlx", outside / "elsewhere.mtlx")
    (folder / "mtlx" / "sneaky.mtlx").write_text(f'''<?xml version="1.0"?>
<materialx version="1.39"><xi:include href="{outside}/elsewhere.mtlx" /></materialx>''')
    direct = write_layer(folder / "direct.usda", f'''
def "M" (references = @{outside}/elsewhere.mtlx@</MaterialX>) {{}}
''')
    included = write_layer(folder / "included.usda", '''
def "M" (references = @./mtlx/sneaky.mtlx@</MaterialX>) {}
''')
    sandbox.configure([folder])
    try:
        for stage in (direct, included):
            with pytest.raises(sandbox.AssetAccessError) as caught:
                open_stage(stage)
            assert "outside the job's asset roots" in str(caught.value)
        assert "xi:include" in str(caught.value)
        fine = write_layer(folder / "fine.usda", '''
def "M" (references = @./mtlx/include/main.mtlx@</MaterialX>) {}
''')
        assert open_stage(fine).GetPrimAtPath("/M/Materials/M_included")
    finally:
        sandbox.configure(None)


def test_tessera_render_warns_about_a_bad_mtlx_and_renders_the_rest(folder):
    (folder / "mtlx" / "broken.mtlx").write_text("not xml at all")
    stage = new_stage(folder / "scene.usda")
    cornell_like(stage)
    stage.DefinePrim("/MaterialX").GetReferences().AddReference("./mtlx/graphless.mtlx", "/MaterialX")
    stage.DefinePrim("/Broken").GetReferences().AddReference("./mtlx/broken.mtlx", "/MaterialX")
    binding = UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath("/World/Ball"))
    binding.GetDirectBindingRel().SetTargets([Sdf.Path("/Broken/Materials/M")])
    render_settings(stage, resolution=(16, 12), samples=2, camera_path="/Camera",
                    products=[("Beauty", str(folder / "beauty.exr"), [("color", "color", "color4f")])])
    stage.GetRootLayer().Save()
    proc = subprocess.run([sys.executable, "-m", "tessera.renderer.cli.main", "render", str(folder / "scene.usda")],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert f"{folder}/mtlx/broken.mtlx" in proc.stderr and "not a readable MaterialX document" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert (folder / "beauty.exr").is_file()


def test_a_session_holds_no_partial_render_for_a_good_mtlx(folder):
    stage = new_stage(folder / "scene.usda")
    cornell_like(stage)
    stage.DefinePrim("/MaterialX").GetReferences().AddReference("./mtlx/graphless.mtlx", "/MaterialX")
    render_settings(stage, resolution=(8, 6), samples=1, camera_path="/Camera",
                    products=[("Beauty", str(folder / "b.exr"), [("color", "color", "color4f")])])
    stage.GetRootLayer().Save()
    with RenderSession(folder / "scene.usda") as session:
        result = session.render_frame(1.0)
    assert not result.stats.partial and result.stats.errors == []


def test_the_farm_submission_check_sees_includes_and_textures_of_an_mtlx(folder, tmp_path_factory):
    from tessera.farm.errors import AssetOutsideRootsError
    from tessera.farm.manager.assets import check_stage, stop_checker

    outside = tmp_path_factory.mktemp("outside")
    shutil.copy(DOCUMENTS / "include" / "parts" / "shader.mtlx", outside / "shader.mtlx")
    (folder / "mtlx" / "escapes.mtlx").write_text(f'''<?xml version="1.0"?>
<materialx version="1.39">
  <xi:include href="{outside}/shader.mtlx" />
  <image name="tex" type="color3"><input name="file" type="filename" value="{outside}/t.png" /></image>
</materialx>''')
    fine = write_layer(folder / "fine.usda", '''
def "M" (references = @./mtlx/graph.mtlx@</MaterialX>) {}
def "N" (references = @./mtlx/include/main.mtlx@</MaterialX>) {}
''')
    bad = write_layer(folder / "bad.usda", '''
def "M" (references = @./mtlx/escapes.mtlx@</MaterialX>) {}
''')
    try:
        report = check_stage(fine, [folder])
        assert f"{folder}/mtlx/include/parts/shader.mtlx" in report["assets"]
        assert f"{folder}/mtlx/textures/wood.png" in report["assets"]
        with pytest.raises(AssetOutsideRootsError) as caught:
            check_stage(bad, [folder])
        assert set(caught.value.detail["outside"]) == {str(outside / "shader.mtlx"), str(outside / "t.png")}
    finally:
        stop_checker()


def test_an_mtlx_inside_a_usdz_package_composes_with_its_include(folder):
    package = folder / "asset.usdz"
    write_layer(folder / "root.usda", '''
def "M" (references = @./mtlx/include/main.mtlx@</MaterialX>) {}
''')
    writer = Sdf.ZipFileWriter.CreateNew(str(package))
    for member in ("root.usda", "mtlx/include/main.mtlx", "mtlx/include/parts/shader.mtlx"):
        writer.AddFile(str(folder / member), member)
    writer.Save()
    shutil.rmtree(folder / "mtlx")  # only the package's copies remain
    stage = open_stage(package)
    assert stage.GetCompositionErrors() == []
    shader = UsdShade.Shader(stage.GetPrimAtPath("/M/Materials/M_included/SR_included"))
    assert shader.GetIdAttr().Get() == "ND_gltf_pbr_surfaceshader"
    assert compose.MtlxLayers.of(stage).warnings == []


def test_a_confined_farm_render_child_composes_an_mtlx_inside_the_roots(folder, tmp_path_factory):
    """The real render child, confined to the job's roots (Landlock where the kernel has
    it) before the stage opens: the MaterialX package and its standard library are still
    readable, and the document inside the roots composes."""
    from tessera.farm.manager.assets import check_stage, stop_checker
    from tessera.farm.worker.render_runner import RenderRunner

    stage = new_stage(folder / "shot.usda")
    cornell_like(stage)
    stage.DefinePrim("/MaterialX").GetReferences().AddReference("./mtlx/graph.mtlx", "/MaterialX")
    UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath("/World/Ball")).GetDirectBindingRel().SetTargets(
        [Sdf.Path("/MaterialX/Materials/M_wood")])
    stage.GetRootLayer().Save()
    check_stage(folder / "shot.usda", [folder])
    stop_checker()
    work = tmp_path_factory.mktemp("work")
    lines: list[str] = []
    runner = RenderRunner(lines.append, grace_seconds=5.0, spare=False)
    try:
        runner.open("job", str(folder / "shot.usda"), {"resolution": [8, 6], "samples": 1, "camera": "/Camera"},
                    str(work), roots=[str(folder)])
        result = runner.render(1, None)
        assert Path(result.outputs[0]).is_file()
        assert result.stats["errors"] == []  # no composition error: the document composed
        assert not any("MaterialX document" in w or "composed without" in w for w in result.stats["warnings"])
    finally:
        runner.close()


def test_a_broken_usd_layer_beside_an_mtlx_is_still_composition_s_to_report(folder):
    """The walk that finds .mtlx files opens the stage's layers first: a corrupt or
    missing one must stay a composition error of that arc, as without the walk."""
    (folder / "corrupt.usda").write_text("garbage {{")
    root = write_layer(folder / "scene.usda", '''
def "A" (references = @./corrupt.usda@) {}
def "B" (references = @./nothere.usda@) {}
def "C" (references = @./mtlx/graphless.mtlx@</MaterialX>) {}
''')
    stage = open_stage(root)
    errors = [str(e) for e in stage.GetCompositionErrors()]
    assert len(errors) == 2 and "corrupt.usda" in errors[0] + errors[1] and "nothere.usda" in errors[0] + errors[1]
    assert stage.GetPrimAtPath("/C/Materials/M_half_red")


def test_a_document_that_becomes_unreadable_composes_as_missing_not_as_it_was(folder):
    doc = folder / "mtlx" / "graphless.mtlx"
    root = write_layer(folder / "scene.usda", '''
def "M" (references = @./mtlx/graphless.mtlx@</MaterialX>) {}
''')
    first = open_stage(root)
    assert first.GetPrimAtPath("/M/Materials/M_half_red")
    doc.write_text("<materialx broken")
    st = os.stat(doc)
    os.utime(doc, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    second = open_stage(root)
    assert not second.GetPrimAtPath("/M/Materials/M_half_red")
    problems = _composition_problems(second, str(root))
    assert problems and not any(p.skipped for p in problems)
    assert any("graphless.mtlx" in p.message and "not a readable MaterialX document" in p.message for p in problems)
