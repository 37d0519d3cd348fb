"""The stage walk: transforms, visibility, purposes, composition, instancing, point
instancers, and change tracking between frames."""

import numpy as np
import pytest
from stagekit import bind, new_stage, populate, preview_material, quad, world_points

from tessera.renderer._usd import Gf, Sdf, Usd, UsdGeom, UsdLux
from tessera.renderer.delegate.camera import default_camera


def _center(sink, instance):
    pts = world_points(sink, instance)
    return (pts.min(axis=0) + pts.max(axis=0)) / 2


def _paths(delegate, sink):
    return sorted(delegate.prim_paths[i.prim_id] for i in sink.instances)


def _rotation(axis: int, degrees: float) -> np.ndarray:
    """A row-vector (p' = p @ R) rotation about a coordinate axis, as a 4x4 matrix."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(4)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, s, -s, c
    return m


def _translation(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[3, :3] = (x, y, z)
    return m


def _quaternion(w: float, x: float, y: float, z: float) -> np.ndarray:
    """The row-vector rotation of a unit quaternion (the transpose of the usual
    column-vector matrix)."""
    column = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = column.T
    return m


def test_every_xform_op_kind_and_reset_xform_stack_give_usds_world_matrix():
    stage = new_stage()
    parent = UsdGeom.Xform.Define(stage, "/P")
    parent.AddTranslateOp().Set(Gf.Vec3d(10, 0, 0))
    parent.AddRotateXYZOp().Set(Gf.Vec3f(10, 20, 30))
    parent.AddScaleOp().Set(Gf.Vec3f(2, 2, 2))
    child = quad(stage, "/P/Q")
    child.AddOrientOp().Set(Gf.Quatf(0.9238795, 0, 0.3826834, 0))
    child.AddTransformOp().Set(Gf.Matrix4d().SetTranslate(Gf.Vec3d(0, 1, 0)))
    child.AddRotateZOp().Set(45.0)
    reset = quad(stage, "/P/Reset")
    reset.SetResetXformStack(True)
    reset.AddTranslateOp().Set(Gf.Vec3d(0, 0, 3))
    delegate, sink = populate(stage)
    by_path = {delegate.prim_paths[i.prim_id]: i for i in sink.instances}
    # UsdGeomXformable: ops apply in xformOpOrder from last to first to a point, so with
    # row vectors local = M(last) @ ... @ M(first); rotateXYZ turns about X, then Y, then
    # Z; a child's world matrix is its local matrix times its parent's.
    parent_local = (np.diag([2.0, 2.0, 2.0, 1.0]) @ _rotation(0, 10) @ _rotation(1, 20)
                    @ _rotation(2, 30) @ _translation(10, 0, 0))
    child_local = (_rotation(2, 45) @ _translation(0, 1, 0)
                   @ _quaternion(0.9238795, 0, 0.3826834, 0))
    assert np.allclose(by_path["/P/Q"].xform, child_local @ parent_local, atol=1e-6)
    # The reset prim ignores its parent entirely.
    assert np.allclose(by_path["/P/Reset"].xform, _translation(0, 0, 3))


def test_invisible_prims_and_their_subtrees_are_not_rendered():
    stage = new_stage()
    quad(stage, "/A/Visible")
    group = UsdGeom.Xform.Define(stage, "/B")
    quad(stage, "/B/Hidden")
    group.MakeInvisible()
    hidden_light = UsdLux.SphereLight.Define(stage, "/L")
    hidden_light.MakeInvisible()
    delegate, sink = populate(stage)
    assert _paths(delegate, sink) == ["/A/Visible"]
    assert sink.lights == []


def test_purposes_follow_included_purposes_and_inherit_unless_a_child_authors_its_own():
    stage = new_stage()
    quad(stage, "/Default")
    for purpose in ("render", "proxy", "guide"):
        group = UsdGeom.Xform.Define(stage, f"/{purpose}")
        UsdGeom.Imageable(group).CreatePurposeAttr(purpose)
        quad(stage, f"/{purpose}/Inherits")
        quad(stage, f"/{purpose}/Own").CreatePurposeAttr("default")
    delegate, sink = populate(stage)
    assert _paths(delegate, sink) == ["/Default", "/guide/Own", "/proxy/Own", "/render/Inherits",
                                      "/render/Own"]
    delegate, sink = populate(stage, included_purposes=["proxy"])
    assert _paths(delegate, sink) == ["/proxy/Inherits"]


def test_inactive_prims_are_skipped_and_composition_arcs_are_followed(tmp_path):
    asset = new_stage(tmp_path / "asset.usda")
    root = UsdGeom.Xform.Define(asset, "/Asset")
    asset.SetDefaultPrim(root.GetPrim())
    quad(asset, "/Asset/Body")
    variants = root.GetPrim().GetVariantSets().AddVariantSet("size")
    for name, size in (("small", 1.0), ("big", 4.0)):
        variants.AddVariant(name)
        variants.SetVariantSelection(name)
        with variants.GetVariantEditContext():
            quad(asset, "/Asset/Variant", size=size)
    variants.SetVariantSelection("small")
    asset.GetRootLayer().Save()

    stage = new_stage(tmp_path / "shot.usda")
    ref = stage.DefinePrim("/Ref")
    ref.GetReferences().AddReference(str(tmp_path / "asset.usda"))
    big = stage.DefinePrim("/Payload")
    big.GetPayloads().AddPayload(str(tmp_path / "asset.usda"))
    big.GetVariantSets().GetVariantSet("size").SetVariantSelection("big")
    quad(stage, "/Off").GetPrim().SetActive(False)
    delegate, sink = populate(stage)
    assert _paths(delegate, sink) == ["/Payload/Body", "/Payload/Variant", "/Ref/Body", "/Ref/Variant"]
    by_path = {delegate.prim_paths[i.prim_id]: n for n, i in enumerate(sink.instances)}
    assert np.ptp(world_points(sink, by_path["/Ref/Variant"])[:, 0]) == pytest.approx(1.0)
    assert np.ptp(world_points(sink, by_path["/Payload/Variant"])[:, 0]) == pytest.approx(4.0)


def _instanced_stage(bind_second_instance_red=False):
    stage = new_stage()
    proto = UsdGeom.Xform.Define(stage, "/Proto")
    quad(stage, "/Proto/Leaf")
    stage.GetPrimAtPath("/Proto").SetSpecifier(Sdf.SpecifierClass)
    for i in range(3):
        inst = UsdGeom.Xform.Define(stage, f"/Inst{i}")
        inst.GetPrim().GetInherits().AddInherit("/Proto")
        inst.AddTranslateOp().Set(Gf.Vec3d(3 * i, 0, 0))
        inst.GetPrim().SetInstanceable(True)
    if bind_second_instance_red:
        red = preview_material(stage, "/Red", diffuseColor=(1, 0, 0))
        bind(stage.GetPrimAtPath("/Inst1"), red)
    del proto
    return stage


def test_instanceable_prims_share_one_geometry_and_get_their_own_transforms():
    delegate, sink = populate(_instanced_stage())
    assert len(sink.meshes) == 1
    assert len(sink.instances) == 3
    xs = sorted(float(world_points(sink, i)[:, 0].mean()) for i in range(3))
    assert xs == pytest.approx([0.0, 3.0, 6.0])
    assert _paths(delegate, sink) == ["/Inst0/Leaf", "/Inst1/Leaf", "/Inst2/Leaf"]
    assert sorted(i.instance_id for i in sink.instances) == [0, 1, 2]


def test_instances_bound_to_different_materials_get_their_own_geometry():
    delegate, sink = populate(_instanced_stage(bind_second_instance_red=True))
    assert len(sink.instances) == 3
    assert len(sink.meshes) == 2
    by_path = {delegate.prim_paths[i.prim_id]: i for i in sink.instances}
    red_mesh = sink.meshes[by_path["/Inst1/Leaf"].geometry]
    red = sink.materials[int(red_mesh.material_ids[0])]
    assert red.diffuse_color == pytest.approx((1, 0, 0))


def _point_instancer(stage, positions, proto_indices, path="/PI"):
    pi = UsdGeom.PointInstancer.Define(stage, path)
    quad(stage, f"{path}/Protos/A", size=1.0)
    UsdGeom.Sphere.Define(stage, f"{path}/Protos/B").CreateRadiusAttr(0.25)
    UsdGeom.Xform(stage.GetPrimAtPath(f"{path}/Protos/A")).AddTranslateOp().Set(Gf.Vec3d(0, 1, 0))
    pi.CreatePrototypesRel().SetTargets([f"{path}/Protos/A", f"{path}/Protos/B"])
    pi.CreatePositionsAttr(positions)
    pi.CreateProtoIndicesAttr(proto_indices)
    return pi


def test_point_instancer_places_prototypes_with_their_own_transform_and_hides_invisible_ids():
    stage = new_stage()
    pi = _point_instancer(stage, [(0, 0, 0), (10, 0, 0), (20, 0, 0)], [0, 1, 0])
    pi.CreateScalesAttr([(1, 1, 1), (2, 2, 2), (1, 1, 1)])
    pi.AddTranslateOp().Set(Gf.Vec3d(0, 0, -5))
    delegate, sink = populate(stage)
    # Prototypes are not rendered where they are defined, only as instances.
    assert len(sink.instances) == 3
    assert len(sink.meshes) == 2
    centers = {round(float(_center(sink, i)[0]), 3): i for i in range(3)}
    assert sorted(centers) == [0.0, 10.0, 20.0]
    quad_world = world_points(sink, centers[0.0])
    # Prototype A's own translate (y + 1) and the instancer's (z - 5) both apply.
    assert np.allclose(quad_world[:, 1], 1.0) and np.allclose(quad_world[:, 2].mean(), -5.0)
    sphere_world = world_points(sink, centers[10.0])
    assert np.ptp(sphere_world[:, 0]) == pytest.approx(1.0, rel=1e-3)  # radius 0.25 x scale 2
    pi.CreateInvisibleIdsAttr([2])
    delegate, sink = populate(stage)
    assert len(sink.instances) == 2
    assert sorted(i.instance_id for i in sink.instances) == [0, 1]


def test_nested_point_instancers_multiply_their_transforms():
    stage = new_stage()
    outer = UsdGeom.PointInstancer.Define(stage, "/Outer")
    inner = _point_instancer(stage, [(0, 0, 0), (1, 0, 0)], [1, 1], path="/Outer/Protos/Inner")
    outer.CreatePrototypesRel().SetTargets([inner.GetPath()])
    outer.CreatePositionsAttr([(0, 0, 0), (0, 100, 0)])
    outer.CreateProtoIndicesAttr([0, 0])
    delegate, sink = populate(stage)
    centers = sorted((round(float(c[0]), 3), round(float(c[1]), 3))
                     for c in (_center(sink, i) for i in range(len(sink.instances))))
    assert centers == [(0.0, 0.0), (0.0, 100.0), (1.0, 0.0), (1.0, 100.0)]


def test_bad_proto_indices_skip_the_instancer_with_a_message():
    stage = new_stage()
    _point_instancer(stage, [(0, 0, 0)], [5])
    delegate, sink = populate(stage)
    assert sink.instances == []
    assert any(p.skipped and p.prim == "/PI" and "protoIndices" in p.message for p in delegate.problems)


def test_a_static_stage_has_nothing_time_varying_and_updates_touch_nothing():
    stage = new_stage()
    quad(stage, "/Q")
    UsdLux.DistantLight.Define(stage, "/Sun")
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    assert not delegate.time_varying()
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and sink.updates() == [] and delegate.sink is sink


def test_only_the_animated_prim_gets_a_new_transform():
    stage = new_stage()
    still = quad(stage, "/Still")
    moving = UsdGeom.Xform.Define(stage, "/Group")
    quad(stage, "/Group/Moving")
    op = moving.AddTranslateOp()
    op.Set(Gf.Vec3d(0, 0, 0), 1)
    op.Set(Gf.Vec3d(0, 10, 0), 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    del still
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and stats.instances_moved == 1
    [(call, index)] = sink.updates()
    assert call == "set_instance_transform"
    assert delegate.prim_paths[sink.instances[index].prim_id] == "/Group/Moving"
    assert np.allclose(sink.instances[index].xform[3, :3], [0, 10, 0])


def test_a_deforming_mesh_is_refit_not_rebuilt_and_smooth_normals_follow():
    stage = new_stage()
    m = UsdGeom.Mesh.Define(stage, "/Deform")
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    flat = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
    tilted = [(0, 0, 0), (1, 0, 1), (1, 1, 1), (0, 1, 0)]
    m.GetPointsAttr().Set(flat, 1)
    m.GetPointsAttr().Set(tilted, 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and stats.meshes_refit == 1
    assert sink.updates() == [("set_mesh_points", 0)]
    assert np.allclose(sink.meshes[0].points, tilted)
    n = sink.meshes[0].normals.reshape(-1, 3)
    assert np.allclose(n, np.array([-1, 0, 1]) / np.sqrt(2), atol=1e-6)


def test_an_animated_light_is_updated_with_set_light():
    stage = new_stage()
    quad(stage, "/Q")
    light = UsdLux.SphereLight.Define(stage, "/L")
    light.CreateIntensityAttr().Set(1.0, 1)
    light.CreateIntensityAttr().Set(4.0, 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    stats = delegate.update(Usd.TimeCode(2))
    assert stats.lights_updated == 1 and sink.updates() == [("set_light", 0)]
    assert sink.lights[0].radiance == pytest.approx((4.0, 4.0, 4.0))


def test_topology_or_visibility_changes_rebuild_only_on_frames_where_they_differ():
    stage = new_stage()
    q = quad(stage, "/Q")
    vis = q.CreateVisibilityAttr()
    vis.Set(UsdGeom.Tokens.inherited, 1)
    vis.Set(UsdGeom.Tokens.inherited, 2)
    vis.Set(UsdGeom.Tokens.invisible, 3)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    assert delegate.time_varying()
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and delegate.sink is sink
    stats = delegate.update(Usd.TimeCode(3))
    assert stats.rebuilt and delegate.sink is not sink
    assert delegate.sink.instances == []


def test_a_point_instancer_with_moving_points_moves_its_instances():
    stage = new_stage()
    pi = _point_instancer(stage, [(0, 0, 0), (1, 0, 0)], [0, 1])
    pi.GetPositionsAttr().Set([(0, 0, 0), (1, 0, 0)], 1)
    pi.GetPositionsAttr().Set([(0, 5, 0), (1, 5, 0)], 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and stats.instances_moved == 2
    # The quad (prototype A, lifted by its own +1) and the sphere (B) both moved up 5.
    centers = sorted(tuple(np.round(_center(sink, i), 4)) for i in range(2))
    assert centers == [(0.0, 6.0, 0.0), (1.0, 5.0, 0.0)]


def test_default_camera_sees_the_whole_bounding_sphere():
    lo, hi = np.array([-1.0, 0.0, -3.0]), np.array([5.0, 2.0, 1.0])
    cam = default_camera((lo, hi), "Y", 640, 480, 1.0)
    center = (lo + hi) / 2
    radius = np.linalg.norm(hi - lo) / 2
    eye = cam.xform[3, :3]
    forward = -cam.xform[2, :3]
    distance = np.linalg.norm(center - eye)
    # It looks at the center, from above (forward points down), with +Y up on screen.
    assert np.allclose(eye + distance * forward, center)
    assert forward[1] < 0 and cam.xform[1, 1] > 0.9
    half_v = np.arctan(0.5 * cam.vertical_aperture / cam.focal_length)
    half_h = np.arctan(0.5 * cam.horizontal_aperture / cam.focal_length)
    assert radius / distance <= np.sin(min(half_v, half_h)) + 1e-9
    assert cam.near < distance - radius and cam.far > distance + radius
    z_up = default_camera((lo, hi), "Z", 640, 480, 1.0)
    forward = -z_up.xform[2, :3]
    assert forward[1] > 0.9 and forward[2] < 0 and abs(forward[0]) < 1e-12
    assert z_up.xform[1, 2] > 0.9  # screen up is world +Z
    assert np.allclose(np.linalg.det(z_up.xform[:3, :3]), 1.0)


def test_stage_without_geometry_is_reported():
    stage = new_stage()
    UsdLux.DomeLight.Define(stage, "/Dome")
    delegate, sink = populate(stage)
    assert len(sink.lights) == 1
    assert any("no renderable geometry" in p.message and not p.skipped for p in delegate.problems)


def test_unsupported_prim_types_are_counted_once():
    stage = new_stage()
    for i in range(3):
        UsdGeom.BasisCurves.Define(stage, f"/Curve{i}")
    quad(stage, "/Q")
    delegate, sink = populate(stage)
    [problem] = [p for p in delegate.problems if "BasisCurves" in p.message]
    assert problem.message.startswith("3 BasisCurves")


def test_an_animated_gprim_size_is_a_refit():
    stage = new_stage()
    sphere = UsdGeom.Sphere.Define(stage, "/Ball")
    sphere.CreateRadiusAttr().Set(1.0, 1)
    sphere.CreateRadiusAttr().Set(2.0, 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and stats.meshes_refit == 1
    assert np.allclose(np.linalg.norm(sink.meshes[0].points, axis=1), 2.0, rtol=1e-6)


def test_an_animated_prototype_rebuilds_every_frame():
    stage = new_stage()
    pi = _point_instancer(stage, [(0, 0, 0)], [0])
    op = UsdGeom.Xformable(stage.GetPrimAtPath("/PI/Protos/A")).GetOrderedXformOps()[0]
    op.Set(Gf.Vec3d(0, 1, 0), 1)
    op.Set(Gf.Vec3d(0, 3, 0), 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    assert delegate.time_varying()
    stats = delegate.update(Usd.TimeCode(2))
    assert stats.rebuilt
    assert np.allclose(world_points(delegate.sink, 0)[:, 1], 3.0)
    del pi, sink


def test_a_point_instancer_whose_instance_count_changes_is_rebuilt():
    stage = new_stage()
    pi = _point_instancer(stage, [(0, 0, 0)], [0])
    pi.GetPositionsAttr().Set([(0, 0, 0)], 1)
    pi.GetPositionsAttr().Set([(0, 0, 0), (2, 0, 0)], 2)
    pi.GetProtoIndicesAttr().Set([0], 1)
    pi.GetProtoIndicesAttr().Set([0, 1], 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    assert len(sink.instances) == 1
    stats = delegate.update(Usd.TimeCode(2))
    assert stats.rebuilt and len(delegate.sink.instances) == 2


def test_lights_inside_instanceable_prims_are_lit_per_instance():
    stage = new_stage()
    UsdGeom.Xform.Define(stage, "/Lamp")
    bulb = UsdLux.SphereLight.Define(stage, "/Lamp/Bulb")
    bulb.AddTranslateOp().Set(Gf.Vec3d(0, 2, 0))
    stage.GetPrimAtPath("/Lamp").SetSpecifier(Sdf.SpecifierClass)
    for i in range(2):
        inst = UsdGeom.Xform.Define(stage, f"/Lamp{i}")
        inst.GetPrim().GetInherits().AddInherit("/Lamp")
        inst.AddTranslateOp().Set(Gf.Vec3d(5 * i, 0, 0))
        inst.GetPrim().SetInstanceable(True)
    delegate, sink = populate(stage)
    positions = sorted(tuple(np.round(light.xform[3, :3], 6)) for light in sink.lights)
    assert positions == [(0.0, 2.0, 0.0), (5.0, 2.0, 0.0)]


def test_a_deforming_mesh_with_nan_points_on_one_frame_keeps_its_last_shape():
    stage = new_stage()
    q = quad(stage, "/Q")
    good = q.GetPointsAttr().Get()
    q.GetPointsAttr().Set(good, 1)
    q.GetPointsAttr().Set([(float("nan"), 0, 0)] * 4, 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    stats = delegate.update(Usd.TimeCode(2))
    assert stats.meshes_refit == 0 and np.allclose(sink.meshes[0].points, good)
    [problem] = [p for p in delegate.frame_problems if p.skipped]
    assert problem.prim == "/Q" and problem.message.startswith("frame 2:")
    q.GetPointsAttr().Set(good, 3)
    delegate.update(Usd.TimeCode(3))
    assert delegate.frame_problems == []  # frame 3 is fine again
