"""Catmull-Clark refinement of catmullClark meshes (opt-in by tessera:subdivisionLevel):
stencils against hand-computed values, boundaries, primvars and materials through levels."""

import numpy as np
import pytest
from stagekit import DEFAULT, bind, mesh, new_stage, populate, preview_material

from tessera.renderer._usd import Sdf, Usd, UsdGeom, UsdShade
from tessera.renderer.delegate.mesh.reader import MeshReader
from tessera.renderer.delegate.mesh.subdiv import refine

CUBE_POINTS = [(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1),
               (-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)]
CUBE_COUNTS = [4] * 6
CUBE_INDICES = [0, 3, 2, 1, 4, 5, 6, 7, 0, 1, 5, 4, 1, 2, 6, 5, 2, 3, 7, 6, 3, 0, 4, 7]
# The outward axis of each face above: (axis, sign).
CUBE_FACE_AXES = [(2, -1), (2, 1), (1, -1), (0, 1), (1, 1), (0, -1)]


def test_one_level_of_a_cube_matches_the_catmull_clark_rules():
    ref = refine(np.array(CUBE_COUNTS), np.array(CUBE_INDICES), 8, 1)
    assert ref.point_count == 8 + 12 + 6 and len(ref.counts) == 24
    assert np.all(ref.counts == 4)
    points = ref.points(np.array(CUBE_POINTS, dtype=np.float32))
    # A valence-3 corner: (Q + 2R + (n - 3) S) / n = (1/3 + 4/3) / 3 = 5/9 per axis.
    assert np.allclose(points[6], [5 / 9] * 3)
    # An edge point: (v0 + v1 + f0 + f1) / 4, e.g. the edge (1,1,-1)-(1,1,1): (0.75, 0.75, 0).
    edge_points = points[8:20]
    assert any(np.allclose(p, [0.75, 0.75, 0.0]) for p in edge_points)
    # Face points are the face centers.
    assert any(np.allclose(p, [0, 0, 1]) for p in points[20:])
    # The refined cube is symmetric and closed: every edge has two faces.
    assert np.allclose(points.mean(axis=0), 0.0, atol=1e-12)
    assert np.all(ref.levels[0].edge_faces == 2)


def test_more_levels_shrink_the_cube_towards_its_limit_surface():
    radii = []
    for level in (1, 2, 3):
        ref = refine(np.array(CUBE_COUNTS), np.array(CUBE_INDICES), 8, level)
        p = ref.points(np.array(CUBE_POINTS, dtype=np.float32))
        assert len(ref.counts) == 6 * 4 ** level
        radii.append(float(np.linalg.norm(p[6])))  # vertex points keep their indices
    # Corners move inwards monotonically, by less each level (they converge).
    assert radii[0] > radii[1] > radii[2] > 0.5
    assert radii[0] - radii[1] > radii[1] - radii[2] > 0
    assert radii[0] == pytest.approx(np.sqrt(3) * 5 / 9)


def test_open_boundaries_follow_edge_and_corner_rules():
    # A flat 2 x 2 quad grid in z = 0.
    pts = [(x, y, 0) for y in range(3) for x in range(3)]
    quads = [0, 1, 4, 3, 1, 2, 5, 4, 3, 4, 7, 6, 4, 5, 8, 7]
    ref = refine(np.array([4] * 4), np.array(quads), 9, 2)
    p = ref.points(np.array(pts, dtype=np.float32))
    assert np.allclose(p[:, 2], 0.0)  # stays flat
    # Corners (one face) stay put; boundary edges stay on the border lines.
    for corner in (0, 2, 6, 8):
        assert np.allclose(p[corner], pts[corner])
    assert p[:, 0].min() == pytest.approx(0.0) and p[:, 0].max() == pytest.approx(2.0)
    # The mid-edge boundary vertex (1, 0): (6 S + E1 + E2) / 8 with E on the line.
    assert np.allclose(p[1], [1.0, 0.0, 0.0])


def _cube_stage(level=None, scheme="catmullClark"):
    stage = new_stage()
    m = mesh(stage, "/Cube", CUBE_POINTS, CUBE_COUNTS, CUBE_INDICES, scheme=scheme)
    if level is not None:
        UsdGeom.PrimvarsAPI(m).CreatePrimvar("tessera:subdivisionLevel", Sdf.ValueTypeNames.Int,
                                             UsdGeom.Tokens.constant).Set(level)
    return stage, m


def test_the_level_comes_from_settings_or_the_meshs_primvar_and_only_for_catmull_clark():
    stage, m = _cube_stage()
    assert len(MeshReader(m.GetPrim()).read(DEFAULT).topo.tri_face) == 12
    assert len(MeshReader(m.GetPrim(), 1).read(DEFAULT).topo.tri_face) == 48
    stage, m = _cube_stage(level=2)
    assert len(MeshReader(m.GetPrim(), 1).read(DEFAULT).topo.tri_face) == 192
    stage, m = _cube_stage(scheme="none")
    assert len(MeshReader(m.GetPrim(), 3).read(DEFAULT).topo.tri_face) == 12


def test_uniform_primvars_and_geom_subsets_follow_their_parent_faces():
    stage, m = _cube_stage(level=1)
    pv = m.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform)
    colors = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (0, 1, 1), (1, 0, 1)]
    pv.Set(colors)
    top = preview_material(stage, "/Looks/Top", diffuseColor=(0.5, 0.5, 0.5))
    subset = UsdShade.MaterialBindingAPI(m.GetPrim()).CreateMaterialBindSubset(
        "top", [1], UsdGeom.Tokens.face)
    bind(subset.GetPrim(), top)
    delegate, sink = populate(stage)
    data = sink.meshes[0]
    assert len(data.triangles) == 48
    # Each refined triangle lies over its parent face: the dominant coordinate of its
    # centroid is that face's outward axis (worked out from the geometry, not taken from
    # the refinement's own bookkeeping).
    centroids = data.points[data.triangles].mean(axis=1)
    axis = np.argmax(np.abs(centroids), axis=1)
    sign = np.sign(centroids[np.arange(len(centroids)), axis]).astype(int)
    base = np.array([CUBE_FACE_AXES.index((int(a), int(s))) for a, s in zip(axis, sign)])
    assert np.all(np.bincount(base, minlength=6) == 8)
    # Triangles of authored face 1 carry the subset's material, the others the fallback.
    top_id = next(i for i, d in enumerate(sink.materials) if d.diffuse_color == pytest.approx((0.5,) * 3))
    assert np.all((data.material_ids == top_id) == (base == 1))
    # The vertex colors of every refined triangle are its parent face's color.
    expected = np.array(colors, dtype=np.float32)[base]
    assert np.allclose(data.colors, expected[:, None, :])


def test_face_varying_st_is_refined_bilinearly():
    stage, m = _cube_stage(level=1)
    st = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                              UsdGeom.Tokens.faceVarying)
    st.Set([(0, 0), (1, 0), (1, 1), (0, 1)] * 6)
    geometry = MeshReader(m.GetPrim()).read(DEFAULT)
    uv = geometry.uvs.reshape(-1, 2)
    values = {tuple(np.round(v, 6)) for v in uv}
    # Corners, edge midpoints and the face center of the unit square.
    assert values == {(a, b) for a in (0.0, 0.5, 1.0) for b in (0.0, 0.5, 1.0)}


def test_a_subdivided_mesh_gets_smooth_normals_and_deforms_by_refit():
    stage, m = _cube_stage(level=2)
    attr = m.GetPointsAttr()
    attr.Set(CUBE_POINTS, 1)
    attr.Set([(2 * x, 2 * y, 2 * z) for x, y, z in CUBE_POINTS], 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    normals = sink.meshes[0].normals.reshape(-1, 3)
    corners = sink.meshes[0].points[sink.meshes[0].triangles].reshape(-1, 3)
    # Smooth normals of a convex blob point outwards.
    assert np.all(np.einsum("ij,ij->i", normals, corners) > 0)
    first = sink.meshes[0].points.copy()
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and stats.meshes_refit == 1
    assert np.allclose(sink.meshes[0].points, 2 * first, rtol=1e-5)
