"""UsdGeom.Mesh and gprims into triangle arrays: triangulation, orientation, primvars,
bad data, and gprim tessellation against their analytic shapes."""

import math

import numpy as np
import pytest
from stagekit import ACESCG_TOLERANCE, DEFAULT, REC709_TO_ACESCG, mesh, new_stage, populate, quad

from tessera.renderer._usd import Gf, Sdf, UsdGeom
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.mesh.gprims import GprimReader
from tessera.renderer.delegate.mesh.reader import MeshReader
from tessera.renderer.delegate.mesh.topology import PrimSkipped, expand_primvar, face_normals, triangulate


def test_fan_triangulation_of_quads_and_ngons_keeps_every_face_and_its_winding():
    # A quad and a pentagon sharing an edge, all in the z = 0 plane, CCW seen from +Z.
    counts = [4, 5]
    indices = [0, 1, 2, 3, 1, 4, 5, 6, 2]
    topo = triangulate(np.array(counts), np.array(indices), 7, left_handed=False)
    assert topo.corner_point.shape == (2 + 3, 3)
    assert topo.tri_face.tolist() == [0, 0, 1, 1, 1]
    # Fans from each face's first vertex.
    assert topo.corner_point.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 6], [1, 6, 2]]
    assert topo.corner_fv.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [4, 7, 8]]


def test_left_handed_orientation_reverses_the_winding_so_fronts_stay_ccw():
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
    right = triangulate(np.array([4]), np.arange(4), 4, left_handed=False)
    left = triangulate(np.array([4]), np.arange(4), 4, left_handed=True)
    n_right = face_normals(points, right.corner_point)
    n_left = face_normals(points, left.corner_point)
    assert np.all(n_right[:, 2] > 0)
    assert np.all(n_left[:, 2] < 0)
    # Same area either way.
    assert np.allclose(np.linalg.norm(n_right, axis=1).sum(), np.linalg.norm(n_left, axis=1).sum())


def test_faces_with_fewer_than_three_vertices_are_dropped_and_counted():
    topo = triangulate(np.array([3, 2, 3]), np.array([0, 1, 2, 2, 3, 1, 3, 2]), 4, False)
    assert topo.dropped_faces == 1
    assert topo.tri_face.tolist() == [0, 2]


@pytest.mark.parametrize("counts, indices, points, message", [
    ([3], [0, 1, 7], 3, "out of range"),
    ([3], [0, -1, 2], 3, "out of range"),
    ([4], [0, 1, 2], 3, "adds up to 4"),
])
def test_bad_topology_raises_prim_skipped(counts, indices, points, message):
    with pytest.raises(PrimSkipped, match=message):
        triangulate(np.array(counts), np.array(indices), points, False)


def _two_quads(stage, path="/M"):
    # Two quads side by side: 6 points, 2 faces, 8 face-vertices.
    pts = [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)]
    return mesh(stage, path, pts, [4, 4], [0, 1, 4, 3, 1, 2, 5, 4])


@pytest.mark.parametrize("interpolation", ["constant", "uniform", "vertex", "varying", "faceVarying"])
def test_primvar_interpolations_expand_to_the_right_corner_values(interpolation):
    stage = new_stage()
    m = _two_quads(stage)
    n = {"constant": 1, "uniform": 2, "vertex": 6, "varying": 6, "faceVarying": 8}[interpolation]
    values = [(float(i), 10.0 * i) for i in range(n)]
    pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, interpolation)
    pv.Set(values)
    geometry = MeshReader(m.GetPrim()).read(DEFAULT)
    # The fans of faces [0 1 4 3] and [1 2 5 4], written out: which value each corner
    # of the four triangles reads, by interpolation (UsdGeomPrimvar).
    expected_source = {
        "constant": [[0, 0, 0]] * 4,
        "uniform": [[0, 0, 0], [0, 0, 0], [1, 1, 1], [1, 1, 1]],
        "vertex": [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]],
        "varying": [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]],
        "faceVarying": [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]],
    }[interpolation]
    expected = np.asarray(values, dtype=np.float32)[np.array(expected_source)]
    assert geometry.uvs.shape == (4, 3, 2)
    assert np.array_equal(geometry.uvs, expected)


def test_indexed_primvars_are_flattened_through_their_indices():
    stage = new_stage()
    m = _two_quads(stage)
    pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                              UsdGeom.Tokens.uniform)
    pv.Set([(1, 0, 0), (0, 0, 1)])
    pv.SetIndices([1, 0])  # face 0 blue, face 1 red
    geometry = MeshReader(m.GetPrim()).read(DEFAULT)
    face0 = geometry.colors[geometry.topo.tri_face == 0]
    face1 = geometry.colors[geometry.topo.tri_face == 1]
    assert np.all(face0 == [0, 0, 1]) and np.all(face1 == [1, 0, 0])


def test_a_primvar_of_the_wrong_length_is_dropped_with_a_warning_not_the_prim():
    stage = new_stage()
    m = _two_quads(stage)
    UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                         UsdGeom.Tokens.vertex).Set([(0, 0)] * 3)
    geometry = MeshReader(m.GetPrim()).read(DEFAULT)
    assert geometry.uvs is None
    assert any("primvars:st" in w and "needs 6" in w for w in geometry.warnings)


def test_authored_normals_win_and_primvars_normals_win_over_the_normals_attribute():
    stage = new_stage()
    m = _two_quads(stage)
    m.CreateNormalsAttr([(0, 0, 1)] * 6)
    m.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    geometry = MeshReader(m.GetPrim()).read(DEFAULT)
    assert np.all(geometry.normals == [0, 0, 1])
    UsdGeom.PrimvarsAPI(m).CreatePrimvar("normals", Sdf.ValueTypeNames.Normal3fArray,
                                         UsdGeom.Tokens.uniform).Set([(1, 0, 0), (0, 1, 0)])
    geometry = MeshReader(m.GetPrim()).read(DEFAULT)
    assert np.all(geometry.normals[geometry.topo.tri_face == 0] == [1, 0, 0])
    assert np.all(geometry.normals[geometry.topo.tri_face == 1] == [0, 1, 0])


def test_subdivision_meshes_get_smooth_normals_and_none_meshes_flat_shading():
    stage = new_stage()
    # A tent: two quads meeting at a ridge along y at x = 1, z = 1.
    pts = [(0, 0, 0), (1, 0, 1), (2, 0, 0), (0, 1, 0), (1, 1, 1), (2, 1, 0)]
    flat = mesh(stage, "/Flat", pts, [4, 4], [0, 1, 4, 3, 1, 2, 5, 4], scheme="none")
    smooth = mesh(stage, "/Smooth", pts, [4, 4], [0, 1, 4, 3, 1, 2, 5, 4], scheme="catmullClark")
    assert MeshReader(flat.GetPrim()).read(DEFAULT).normals is None
    geometry = MeshReader(smooth.GetPrim()).read(DEFAULT)
    assert geometry.normals_computed
    # On the ridge the smooth normal is the average of both faces': straight up in +z.
    ridge = geometry.topo.corner_point == 1
    assert np.allclose(geometry.normals[ridge], [0, 0, 1], atol=1e-6)
    assert np.allclose(np.linalg.norm(geometry.normals, axis=2), 1.0, atol=1e-6)


def test_a_mesh_with_nan_points_is_skipped_naming_file_and_prim_and_the_rest_renders():
    stage = new_stage()
    bad = quad(stage, "/World/Bad")
    bad.GetPointsAttr().Set([(0, 0, 0), (float("nan"), 0, 0), (1, 1, 0), (0, 1, 0)])
    quad(stage, "/World/Good")
    delegate, sink = populate(stage, file="scene.usda")
    assert len(sink.instances) == 1
    assert delegate.prim_paths[sink.instances[0].prim_id] == "/World/Good"
    [problem] = [p for p in delegate.problems if p.skipped]
    assert problem.prim == "/World/Bad" and problem.file == "scene.usda"
    assert "NaN" in problem.message and "skipped" in problem.message


def test_a_mesh_with_out_of_range_indices_is_skipped():
    stage = new_stage()
    m = quad(stage, "/World/Bad")
    m.GetFaceVertexIndicesAttr().Set([0, 1, 2, 9])
    delegate, sink = populate(stage)
    assert sink.instances == []
    assert any(p.skipped and p.prim == "/World/Bad" and "index 9" in p.message
               for p in delegate.problems)


def _read_gprim(stage, path, type_name, **attrs):
    prim = stage.DefinePrim(path, type_name)
    for name, value in attrs.items():
        prim.GetAttribute(name).Set(value)
    return GprimReader(prim).read(DEFAULT)


def test_sphere_tessellation_lies_on_the_sphere_with_radial_normals():
    geometry = _read_gprim(new_stage(), "/S", "Sphere", radius=2.5)
    r = np.linalg.norm(geometry.points, axis=1)
    assert np.allclose(r, 2.5, rtol=1e-6)
    corner_points = geometry.points[geometry.topo.corner_point]
    assert np.allclose(geometry.normals, corner_points / 2.5, atol=1e-6)
    # Area of the inscribed polyhedron within 0.2% of 4 pi r^2 (96 x 48 segments).
    area = 0.5 * np.linalg.norm(face_normals(geometry.points, geometry.topo.corner_point), axis=1).sum()
    assert area == pytest.approx(4 * math.pi * 2.5 ** 2, rel=2e-3)


def test_cube_spans_its_size_and_faces_outward():
    geometry = _read_gprim(new_stage(), "/C", "Cube", size=3.0)
    assert np.allclose(geometry.points.min(0), -1.5) and np.allclose(geometry.points.max(0), 1.5)
    fn = face_normals(geometry.points, geometry.topo.corner_point)
    centers = geometry.points[geometry.topo.corner_point].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", fn, centers) > 0)
    assert len(geometry.topo.tri_face) == 12


@pytest.mark.parametrize("axis, index", [("X", 0), ("Y", 1), ("Z", 2)])
def test_cylinder_cone_and_capsule_follow_their_axis(axis, index):
    stage = new_stage()
    cyl = _read_gprim(stage, "/Cyl", "Cylinder", radius=0.5, height=4.0, axis=axis)
    assert cyl.points[:, index].min() == pytest.approx(-2.0)
    assert cyl.points[:, index].max() == pytest.approx(2.0)
    others = [i for i in range(3) if i != index]
    assert np.linalg.norm(cyl.points[:, others], axis=1).max() == pytest.approx(0.5, rel=1e-6)
    cone = _read_gprim(stage, "/Cone", "Cone", radius=1.0, height=2.0, axis=axis)
    apex = cone.points[np.argmax(cone.points[:, index])]
    assert apex[index] == pytest.approx(1.0) and np.allclose(apex[others], 0.0, atol=1e-9)
    cap = _read_gprim(stage, "/Cap", "Capsule", radius=0.5, height=1.0, axis=axis)
    # Total length is height + 2 radius along the axis.
    assert cap.points[:, index].max() - cap.points[:, index].min() == pytest.approx(2.0)


def test_plane_is_double_sided_by_default_and_spans_width_and_length():
    stage = new_stage()
    geometry = _read_gprim(stage, "/P", "Plane", width=4.0, length=2.0, axis="Y")
    assert geometry.double_sided
    # axis Y: width along X, length along Z, normal +Y.
    assert np.ptp(geometry.points[:, 0]) == pytest.approx(4.0)
    assert np.ptp(geometry.points[:, 2]) == pytest.approx(2.0)
    assert np.allclose(geometry.normals, [0, 1, 0])
    fn = face_normals(geometry.points, geometry.topo.corner_point)
    assert np.all(fn[:, 1] > 0)


def test_display_color_fallback_material_uses_the_constant_color_in_the_rendering_space():
    stage = new_stage()
    sphere = UsdGeom.Sphere.Define(stage, "/S")
    sphere.CreateDisplayColorAttr([(0.8, 0.2, 0.1)])
    sphere.CreateDisplayOpacityAttr([0.5])
    color = ColorManager("lin_ap1_scene")
    delegate, sink = populate(stage, color=color)
    [material] = sink.materials
    assert not material.use_vertex_color
    assert material.diffuse_color == pytest.approx(REC709_TO_ACESCG @ (0.8, 0.2, 0.1),
                                                   abs=ACESCG_TOLERANCE)
    assert material.opacity == pytest.approx(0.5)
    assert sink.meshes[0].colors is None


def test_varying_display_color_becomes_vertex_colors():
    stage = new_stage()
    m = _two_quads(stage)
    pv = m.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform)
    pv.Set([(1, 0, 0), (0, 1, 0)])
    delegate, sink = populate(stage)
    [material] = sink.materials
    assert material.use_vertex_color
    colors = sink.meshes[0].colors
    assert colors.shape == (4, 3, 3)
    assert np.all(colors[:2] == [1, 0, 0]) and np.all(colors[2:] == [0, 1, 0])


def test_expand_primvar_rejects_short_arrays():
    topo = triangulate(np.array([3]), np.arange(3), 3, False)
    with pytest.raises(ValueError, match="needs 3"):
        expand_primvar(np.zeros((2, 3)), "vertex", topo)


def test_animated_points_are_read_per_time():
    stage = new_stage()
    m = quad(stage, "/Q")
    attr = m.GetPointsAttr()
    base = np.array(attr.Get(), dtype=np.float64)
    for t in (1, 2):
        attr.Set([Gf.Vec3f(*(p + [0, t, 0])) for p in base], t)
    reader = MeshReader(m.GetPrim())
    geometry = reader.read(1)
    assert reader.points_vary()
    points, normals = reader.read_points(2, geometry.topo, False)
    assert np.allclose(points[:, 1], 2.0)


def test_a_mesh_without_faces_is_ignored_with_a_warning():
    stage = new_stage()
    empty = UsdGeom.Mesh.Define(stage, "/Empty")
    empty.CreatePointsAttr([(0, 0, 0), (1, 0, 0)])
    delegate, sink = populate(stage)
    assert sink.meshes == [] and sink.instances == []
    assert any(p.prim == "/Empty" and "no faces" in p.message and not p.skipped
               for p in delegate.problems)


def test_display_color_is_inherited_from_an_ancestor_and_per_instance():
    stage = new_stage()
    proto = UsdGeom.Xform.Define(stage, "/Proto")
    quad(stage, "/Proto/Leaf")
    UsdGeom.Sphere.Define(stage, "/Proto/Ball")
    stage.GetPrimAtPath("/Proto").SetSpecifier(Sdf.SpecifierClass)
    for i, color in enumerate([(1, 0, 0), (0, 0, 1)]):
        inst = UsdGeom.Xform.Define(stage, f"/Inst{i}")
        inst.GetPrim().GetInherits().AddInherit("/Proto")
        inst.GetPrim().SetInstanceable(True)
        UsdGeom.PrimvarsAPI(inst).CreatePrimvar(
            "displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set([color])
    del proto
    delegate, sink = populate(stage)
    by_path = {delegate.prim_paths[i.prim_id]: i for i in sink.instances}
    for path, color in (("/Inst0/Leaf", (1, 0, 0)), ("/Inst1/Leaf", (0, 0, 1)),
                        ("/Inst1/Ball", (0, 0, 1))):
        mesh = sink.meshes[by_path[path].geometry]
        assert sink.materials[int(mesh.material_ids[0])].diffuse_color == pytest.approx(color)
