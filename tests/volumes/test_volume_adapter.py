"""The UsdVol adapter without the core: stage walking, shader reading, sequences,
motion and every bad input's message (renderer/delegate/volumes/).

Grids are recorded by the RecordingSink (tests/recording_sink.py: nothing is loaded) or handed out by a small
loader that behaves as `_core.load_vdb_grid` is documented to (renderer/core/README.md,
Volumes): FileNotFoundError, KeyError, ValueError, and handles with value_type,
active_voxels and nan_voxels; one test hands the real loader a file it cannot read.
"""

from __future__ import annotations

import pytest
from recording_sink import GridRecord
from stagekit import ACESCG_TOLERANCE, REC709_TO_ACESCG, bind, new_stage, quad
from volkit import messages, populate, volume, volume_material

from tessera.renderer import _core
from tessera.renderer._usd import Gf, Sdf, Sdr, Usd, UsdGeom, UsdShade, UsdVol
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.records import VolumeShaderDesc
from tessera.renderer.delegate.volumes.blackbody import BLACKBODY_MAX_KELVIN
from tessera.renderer.delegate.volumes.fields import expand_sequence_path, volume_files
from tessera.renderer.delegate.volumes.shader import SHADER_ID, register_shader_definitions, shader_defaults


def touch(path) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"not read: the recording sink loads nothing")
    return str(path)


def test_default_volume_reads_density_white_isotropic(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vdb = touch(tmp_path / "smoke.vdb")
    volume(stage, "/World/Smoke", {"density": vdb, "temperature": vdb})
    delegate, sink = populate(stage)
    assert len(sink.volumes) == 1
    v = sink.volumes[0]
    assert v.shader == VolumeShaderDesc()
    assert v.shader.scattering == (1.0, 1.0, 1.0) and v.shader.anisotropy == 0.0
    assert (v.density.path, v.density.grid) == (vdb, "density")
    assert v.temperature is None  # no material asks for it
    assert delegate.prim_paths[v.prim_id] == "/World/Smoke"
    assert not [m for m in messages(delegate) if "Smoke" in m]


def test_tessera_volume_is_registered_with_sdr():
    register_shader_definitions()
    node = Sdr.Registry().GetShaderNodeByIdentifier(SHADER_ID)
    assert node is not None
    assert set(node.GetShaderInputNames()) == {
        "densityScale", "scatteringColor", "absorptionColor", "emissionColor",
        "emissionScale", "blackbodyScale", "temperatureScale", "anisotropy",
        "densityField", "temperatureField", "emissionField", "colorField"}
    assert node.GetShaderOutput("volume").GetType() == "terminal"
    assert node.GetShaderInput("scatteringColor").GetType() == "color"
    meta = node.GetShaderInput("anisotropy").GetMetadata()
    assert (meta["min"], meta["max"]) == ("-1", "1")


def test_sdr_defaults_are_the_adapters_defaults(tmp_path):
    """An unauthored TesseraVolume reads as the Sdr definition's defaults."""
    defaults = shader_defaults()
    desc = VolumeShaderDesc()
    assert desc.density == defaults["densityScale"]
    assert desc.scattering == tuple(defaults["scatteringColor"])
    assert desc.absorption == tuple(defaults["absorptionColor"])
    assert desc.emission == tuple(c * defaults["emissionScale"] for c in defaults["emissionColor"])
    assert desc.blackbody == defaults["blackbodyScale"]
    assert desc.temperature_scale == defaults["temperatureScale"]
    assert desc.anisotropy == defaults["anisotropy"]
    assert (defaults["densityField"], defaults["temperatureField"], defaults["colorField"]) == \
        ("density", "temperature", "Cd")
    stage = new_stage(tmp_path / "s.usda")
    vol = volume(stage, "/Smoke", {"density": touch(tmp_path / "a.vdb")})
    bind(vol.GetPrim(), volume_material(stage, "/Looks/Empty"))
    delegate, sink = populate(stage)
    assert sink.volumes[0].shader == desc


def test_shader_inputs_are_constants_in_the_rendering_space(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vdb = touch(tmp_path / "fire.vdb")
    vol = volume(stage, "/Fire", {"density": vdb, "temperature": vdb, "flame": vdb, "Cd": vdb})
    bind(vol.GetPrim(), volume_material(
        stage, "/Looks/Fire", densityScale=2.5, scatteringColor=(0.8, 0.5, 0.2),
        absorptionColor=(0.1, 0.1, 0.1), emissionColor=(1.0, 0.5, 0.25), emissionScale=4.0,
        blackbodyScale=3.0, temperatureScale=1000.0, anisotropy=0.6))
    color = ColorManager("lin_ap1_scene")
    delegate, sink = populate(stage, color=color)
    v = sink.volumes[0]
    assert v.shader.density == 2.5 and v.shader.blackbody == 3.0
    assert v.shader.temperature_scale == 1000.0
    assert v.shader.anisotropy == pytest.approx(0.6)
    assert v.shader.scattering == pytest.approx(REC709_TO_ACESCG @ (0.8, 0.5, 0.2),
                                                abs=ACESCG_TOLERANCE)
    assert v.shader.emission == pytest.approx(4.0 * REC709_TO_ACESCG @ (1.0, 0.5, 0.25),
                                              abs=4 * ACESCG_TOLERANCE)
    # Every field the shader reads, by its default relationship name.
    assert v.temperature.grid == "temperature" and v.emission.grid == "flame"
    assert v.color.grid == "Cd"
    table, max_kelvin = sink.blackbody_table
    assert table.shape == (1024, 3) and max_kelvin == BLACKBODY_MAX_KELVIN


def test_field_inputs_name_the_relationships(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vdb = touch(tmp_path / "a.vdb")
    vol = volume(stage, "/V", {"smoke": vdb, "heat": vdb, "glow": vdb, "tint": vdb})
    bind(vol.GetPrim(), volume_material(
        stage, "/Looks/M", densityField="smoke", temperatureField="heat", emissionField="glow",
        colorField="tint", absorptionColor=(1.0, 1.0, 1.0), emissionScale=1.0,
        blackbodyScale=1.0))
    delegate, sink = populate(stage)
    v = sink.volumes[0]
    assert (v.density.grid, v.temperature.grid, v.emission.grid, v.color.grid) == \
        ("smoke", "heat", "glow", "tint")


def test_emission_field_defaults_to_flame_then_emission(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vdb = touch(tmp_path / "a.vdb")
    vol = volume(stage, "/V", {"density": vdb, "emission": vdb})
    bind(vol.GetPrim(), volume_material(stage, "/Looks/M", emissionScale=1.0,
                                        absorptionColor=(1.0, 1.0, 1.0)))
    _, sink = populate(stage)
    assert sink.volumes[0].emission.grid == "emission"


def test_field_name_and_index_select_the_grid(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vdb = touch(tmp_path / "a.vdb")
    volume(stage, "/V", {"density": {"filePath": vdb, "fieldName": "smoke", "fieldIndex": 1,
                                     "fieldDataType": "float"}})
    _, sink = populate(stage)
    grid = sink.volumes[0].density
    assert (grid.grid, grid.index) == ("smoke", 1)


def test_relative_paths_resolve_against_the_layer_that_authored_them(tmp_path):
    """A sublayer in another folder names its VDB relative to itself, not to the root."""
    vdb = touch(tmp_path / "fx" / "cache" / "smoke.vdb")
    fx = new_stage(tmp_path / "fx" / "fx.usda")
    volume(fx, "/World/Smoke", {"density": "./cache/smoke.vdb"})
    fx.GetRootLayer().Save()
    shot = new_stage(tmp_path / "shot.usda")
    shot.GetRootLayer().subLayerPaths.append("./fx/fx.usda")
    _, sink = populate(shot)
    assert sink.volumes[0].density.path == vdb


def test_frame_tokens_are_expanded_relative_to_the_layer(tmp_path):
    for k in (1, 2):
        touch(tmp_path / "seq" / f"smoke.{k:04d}.vdb")
    stage = new_stage(tmp_path / "s.usda")
    volume(stage, "/V", {"density": "./seq/smoke.$F4.vdb"})
    stage.GetRootLayer().Save()
    delegate, sink = populate(stage, Usd.TimeCode(1))
    assert sink.volumes[0].density.path == str(tmp_path / "seq" / "smoke.0001.vdb")
    assert delegate.time_varying()
    stats = delegate.update(Usd.TimeCode(2))
    # Another file: the volume is refilled in place, the rest of the scene is kept.
    assert not stats.rebuilt and stats.volumes_moved == 1
    assert delegate.sink.volumes[0].density.path == str(tmp_path / "seq" / "smoke.0002.vdb")


@pytest.mark.parametrize("template,expected", [
    ("smoke.$F4.vdb", "smoke.0012.vdb"), ("smoke.####.vdb", "smoke.0012.vdb"),
    ("smoke.<F>.vdb", "smoke.12.vdb"), ("smoke.%03d.vdb", "smoke.012.vdb"),
    ("smoke.vdb", "smoke.vdb")])
def test_sequence_tokens(template, expected):
    assert expand_sequence_path(template, 12.0) == expected


def test_time_sampled_file_path_is_a_sequence(tmp_path):
    a, b = touch(tmp_path / "a.vdb"), touch(tmp_path / "b.vdb")
    stage = new_stage(tmp_path / "s.usda")
    quad(stage, "/World/Ground", size=4.0)
    volume(stage, "/World/V", {"density": {"filePath": {1.0: "./a.vdb", 2.0: "./b.vdb"}}})
    stage.GetRootLayer().Save()
    delegate, sink = populate(stage, Usd.TimeCode(1))
    assert sink.volumes[0].density.path == a
    assert delegate.update(Usd.TimeCode(1.5)).rebuilt is False  # held sample: still a.vdb
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and delegate.sink.volumes[0].density.path == b
    assert len(delegate.sink.meshes) == 1  # the rest of the stage was left alone


def test_moving_volume_is_moved_not_rebuilt(tmp_path):
    vdb = touch(tmp_path / "a.vdb")
    stage = new_stage(tmp_path / "s.usda")
    vol = volume(stage, "/V", {"density": vdb})
    op = vol.AddTranslateOp()
    op.Set(Gf.Vec3d(0, 0, 0), 1.0)
    op.Set(Gf.Vec3d(2, 0, 0), 3.0)
    delegate, sink = populate(stage, Usd.TimeCode(1))
    assert delegate.time_varying()
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and stats.volumes_moved == 1
    assert sink.updates() == [("set_volume_transform", 0)]
    assert sink.volumes[0].xform[3, :3] == pytest.approx((1.0, 0.0, 0.0))


def test_several_volumes_and_surfaces(tmp_path):
    vdb = touch(tmp_path / "a.vdb")
    stage = new_stage(tmp_path / "s.usda")
    quad(stage, "/World/Ground", size=4.0)
    volume(stage, "/World/A", {"density": vdb}, translate=(-1, 0, 0))
    volume(stage, "/World/B", {"density": vdb}, translate=(1, 0, 0))
    delegate, sink = populate(stage)
    assert len(sink.volumes) == 2 and len(sink.instances) == 1
    assert [v.xform[3, 0] for v in sink.volumes] == [-1.0, 1.0]
    # Each volume asks for its own grid (that both name one file and grid is the core's
    # cache's business: it hands both the same copy).
    assert [(g.path, g.grid) for g in sink.grids] == [(vdb, "density")] * 2


def test_constant_density_fills_the_extent(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vol = volume(stage, "/Fog", {}, extent=((-1, 0, -1), (1, 2, 1)))
    bind(vol.GetPrim(), volume_material(stage, "/Looks/Fog", densityField="", densityScale=0.5))
    delegate, sink = populate(stage)
    v = sink.volumes[0]
    assert v.density is None and v.shader.density == 0.5
    assert v.bounds == ((-1.0, 0.0, -1.0), (1.0, 2.0, 1.0))
    lo, hi = delegate.world_bounds()
    assert list(lo) == [-1, 0, -1] and list(hi) == [1, 2, 1]


def test_material_without_a_tessera_volume_falls_back_to_the_default(tmp_path):
    from stagekit import preview_material

    stage = new_stage(tmp_path / "s.usda")
    vol = volume(stage, "/V", {"density": touch(tmp_path / "a.vdb")})
    bind(vol.GetPrim(), preview_material(stage, "/Looks/Surface"))
    delegate, sink = populate(stage)
    assert sink.volumes[0].shader == VolumeShaderDesc()
    assert any("/Looks/Surface has no volume output" in m and "/V" in m
               for m in messages(delegate))


def test_out_of_range_inputs_are_clamped_with_a_warning(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vol = volume(stage, "/V", {"density": touch(tmp_path / "a.vdb")})
    bind(vol.GetPrim(), volume_material(stage, "/Looks/M", anisotropy=1.5, densityScale=-1.0,
                                        scatteringColor=(-0.5, 1.0, 1.0)))
    delegate, sink = populate(stage)
    s = sink.volumes[0].shader
    assert s.anisotropy < 1.0 and s.density == 0.0 and s.scattering[0] == 0.0
    text = "\n".join(messages(delegate))
    assert "anisotropy 1.5 is outside (-1, 1)" in text
    assert "densityScale is negative" in text and "scatteringColor has negative" in text


def test_emission_without_absorption_is_warned(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vol = volume(stage, "/V", {"density": touch(tmp_path / "a.vdb")})
    bind(vol.GetPrim(), volume_material(stage, "/Looks/M", emissionScale=2.0))
    delegate, _ = populate(stage)
    assert any("emits nothing" in m for m in messages(delegate))


def test_velocity_fields_are_ignored_with_a_note(tmp_path):
    vdb = touch(tmp_path / "a.vdb")
    stage = new_stage(tmp_path / "s.usda")
    volume(stage, "/V", {"density": vdb, "vel": {"filePath": vdb, "fieldDataType": "float3"}})
    delegate, sink = populate(stage)
    assert len(sink.grids) == 1
    assert any("field:vel is a velocity field" in m for m in messages(delegate))


# -- bad input --------------------------------------------------------------------------


def _bad_stage(tmp_path, fields, **material):
    stage = new_stage(tmp_path / "s.usda")
    quad(stage, "/World/Ground", size=4.0)
    vol = volume(stage, "/World/Smoke", fields)
    if material:
        bind(vol.GetPrim(), volume_material(stage, "/Looks/M", **material))
    stage.GetRootLayer().Save()
    return stage


def _problem(delegate, needle):
    found = [p for p in delegate.problems if needle in str(p)]
    assert found, messages(delegate)
    return found[0]


def test_missing_vdb_file_names_prim_asset_field_and_file(tmp_path):
    stage = _bad_stage(tmp_path, {"density": "./nowhere/smoke.vdb"})
    delegate, sink = populate(stage, file=str(tmp_path / "s.usda"))
    problem = _problem(delegate, "does not exist")
    text = str(problem)
    assert problem.prim == "/World/Smoke" and problem.skipped
    assert "field:density" in text and "/World/Smoke/density" in text
    assert str(tmp_path / "nowhere" / "smoke.vdb") in text
    assert "volume skipped" in text
    assert sink.volumes == [] and len(sink.instances) == 1  # the ground still renders


def test_missing_frame_of_a_sequence_names_the_expanded_file(tmp_path):
    stage = _bad_stage(tmp_path, {"density": "./smoke.$F4.vdb"})
    delegate, _ = populate(stage, Usd.TimeCode(7))
    text = str(_problem(delegate, "does not exist"))
    assert "smoke.0007.vdb" in text and "@./smoke.$F4.vdb@" in text


def test_density_field_not_on_the_volume_lists_its_fields(tmp_path):
    vdb = touch(tmp_path / "a.vdb")
    stage = _bad_stage(tmp_path, {"smoke": vdb, "temperature": vdb})
    delegate, sink = populate(stage)
    problem = _problem(delegate, "no field:density")
    assert "field:smoke, field:temperature" in str(problem) and problem.skipped
    assert "densityField" in str(problem)


def test_field_data_type_that_cannot_be_density(tmp_path):
    vdb = touch(tmp_path / "a.vdb")
    stage = _bad_stage(tmp_path, {"density": {"filePath": vdb, "fieldDataType": "float3"}})
    delegate, sink = populate(stage)
    text = str(_problem(delegate, "fieldDataType is 'float3'"))
    assert "field:density" in text and vdb in text and sink.volumes == []


def test_bad_secondary_field_drops_that_field_only(tmp_path):
    vdb = touch(tmp_path / "a.vdb")
    stage = _bad_stage(tmp_path, {"density": vdb, "temperature": "./missing.vdb"},
                       blackbodyScale=1.0, absorptionColor=(1.0, 1.0, 1.0))
    delegate, sink = populate(stage)
    problem = _problem(delegate, "field:temperature")
    assert not problem.skipped and "rendered without its temperature field" in str(problem)
    assert len(sink.volumes) == 1 and sink.volumes[0].temperature is None


def _loader(**per_grid):
    """A load_vdb_grid stand-in: per grid name, an exception to raise or GridRecord fields."""

    def load(path, grid, index=-1):
        behaviour = per_grid.get(grid, {})
        if isinstance(behaviour, Exception):
            raise behaviour
        return GridRecord(path, grid, index, **behaviour)

    return load


@pytest.mark.parametrize("behaviour,needle", [
    (KeyError("grid 'density' not in a.vdb (it has: smoke)"), "no such grid in the file"),
    (ValueError("grid 'density' in a.vdb has value type int32"), "has value type int32"),
    (ValueError("grid 'density' in a.vdb is empty"), "is empty"),
    ({"value_type": "vec3"}, "holds vec3 values; density needs a float grid"),
    ({"active_voxels": 0}, "the grid is empty"),
])
def test_core_load_errors_name_prim_file_and_field(tmp_path, behaviour, needle):
    vdb = touch(tmp_path / "a.vdb")
    stage = _bad_stage(tmp_path, {"density": vdb})
    delegate, sink = populate(stage, loader=_loader(density=behaviour))
    problem = _problem(delegate, needle)
    text = str(problem)
    assert problem.prim == "/World/Smoke" and problem.skipped
    assert "field:density" in text and vdb in text and "grid 'density'" in text
    assert sink.volumes == [] and len(sink.instances) == 1


def test_a_file_openvdb_cannot_read_skips_the_volume_naming_it(tmp_path):
    """The core's own loader on a file that is not a VDB: its ValueError becomes the
    volume's problem, the rest of the stage renders."""
    vdb = touch(tmp_path / "a.vdb")  # text, not a VDB
    stage = _bad_stage(tmp_path, {"density": vdb})
    delegate, sink = populate(stage, loader=_core.load_vdb_grid)
    problem = _problem(delegate, "not a VDB file")
    assert problem.prim == "/World/Smoke" and problem.skipped
    assert "field:density" in str(problem) and f"cannot read VDB file {vdb}" in str(problem)
    assert sink.volumes == [] and len(sink.instances) == 1


def test_nan_voxels_are_reported_and_the_volume_kept(tmp_path):
    vdb = touch(tmp_path / "a.vdb")
    stage = _bad_stage(tmp_path, {"density": vdb})
    delegate, sink = populate(stage, loader=_loader(density={"nan_voxels": 3}))
    problem = _problem(delegate, "3 NaN voxel(s) are treated as empty")
    assert not problem.skipped and vdb in str(problem) and len(sink.volumes) == 1


def test_field_target_that_is_not_an_openvdb_asset(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vol = UsdVol.Volume.Define(stage, "/V")
    UsdVol.Field3DAsset.Define(stage, "/V/density").CreateFilePathAttr(Sdf.AssetPath("a.f3d"))
    vol.CreateFieldRelationship("density", "/V/density")
    delegate, sink = populate(stage)
    assert "only OpenVDBAsset fields are supported" in str(_problem(delegate, "Field3DAsset"))


def test_instanceable_prims_render_their_volume_at_each_instance(tmp_path):
    vdb = touch(tmp_path / "a.vdb")
    stage = new_stage(tmp_path / "s.usda")
    volume(stage, "/Proto/Puff", {"density": vdb})
    stage.GetPrimAtPath("/Proto").SetSpecifier(Sdf.SpecifierClass)
    for i, x in enumerate((-2.0, 3.0)):
        inst = stage.DefinePrim(f"/World/Cloud{i}", "Xform")
        inst.GetInherits().AddInherit("/Proto")
        inst.SetInstanceable(True)
        UsdGeom.Xformable(inst).AddTranslateOp().Set(Gf.Vec3d(x, 0, 0))
    delegate, sink = populate(stage)
    assert sorted(v.xform[3, 0] for v in sink.volumes) == [-2.0, 3.0]
    assert all(v.density.path == vdb for v in sink.volumes)


def test_volume_files_lists_every_frame_of_a_sequence(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    volume(stage, "/V", {"density": "./smoke.$F4.vdb"})
    volume(stage, "/W", {"density": {"filePath": {1.0: "./a.vdb", 2.0: "./b.vdb"}}})
    stage.GetRootLayer().Save()
    files = volume_files(stage, [1.0, 2.0])
    assert files["/V/density"] == [str(tmp_path / "smoke.0001.vdb"), str(tmp_path / "smoke.0002.vdb")]
    assert files["/W/density"] == [str(tmp_path / "a.vdb"), str(tmp_path / "b.vdb")]


def test_animated_shader_input_rebuilds_on_frames_where_it_differs(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    vol = volume(stage, "/V", {"density": touch(tmp_path / "a.vdb")})
    material = volume_material(stage, "/Looks/M")
    scale = UsdShade.Shader(stage.GetPrimAtPath("/Looks/M/Volume")).CreateInput(
        "densityScale", Sdf.ValueTypeNames.Float)
    scale.Set(1.0, 1.0)
    scale.Set(1.0, 2.0)
    scale.Set(3.0, 3.0)
    bind(vol.GetPrim(), material)
    delegate, sink = populate(stage, Usd.TimeCode(1))
    assert delegate.time_varying()
    assert delegate.update(Usd.TimeCode(2)).volumes_moved == 0  # same value: nothing to do
    stats = delegate.update(Usd.TimeCode(3))
    assert not stats.rebuilt and stats.volumes_moved == 1  # the shader is replaced in place
    assert delegate.sink.volumes[0].shader.density == 3.0


def test_a_missing_frame_of_a_sequence_skips_that_frame_only(tmp_path):
    for k in (1, 3):
        touch(tmp_path / f"smoke.{k:04d}.vdb")
    stage = new_stage(tmp_path / "s.usda")
    volume(stage, "/V", {"density": "./smoke.$F4.vdb"})
    stage.GetRootLayer().Save()
    delegate, sink = populate(stage, Usd.TimeCode(1))
    assert len(sink.volumes) == 1
    assert not delegate.update(Usd.TimeCode(2)).rebuilt
    assert delegate.sink.volumes == [None]  # held empty for that frame
    assert [p for p in delegate.frame_problems if p.skipped and "smoke.0002.vdb" in p.message]
    delegate.update(Usd.TimeCode(3))  # the volume is still tracked and refilled
    assert delegate.sink.volumes[0].density.path == str(tmp_path / "smoke.0003.vdb")
    assert not [p for p in delegate.problems + delegate.frame_problems if p.skipped]


def test_volumes_inside_point_instancer_prototypes_are_reported(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    pi = UsdGeom.PointInstancer.Define(stage, "/PI")
    proto = UsdGeom.Xform.Define(stage, "/PI/Protos/Smoke")
    volume(stage, "/PI/Protos/Smoke/V", {"density": touch(tmp_path / "a.vdb")})
    pi.CreatePrototypesRel().SetTargets([proto.GetPath()])
    pi.CreateProtoIndicesAttr([0, 0])
    pi.CreatePositionsAttr([Gf.Vec3f(0, 0, 0), Gf.Vec3f(2, 0, 0)])
    quad(stage, "/Ground", size=4.0)
    stage.GetRootLayer().Save()
    delegate, sink = populate(stage)
    assert "volumes inside point-instancer prototypes are ignored" in str(
        _problem(delegate, "point-instancer prototypes"))
    assert sink.volumes == []
