"""What meshes hand the core for shading programs: the primvars a program reads, per
corner, from every interpolation (indexed too, colours converted), `uvs` from the normal
map's st and MikkTSpace-like tangents with their handedness on mirrored uvs."""

import numpy as np
from shadingkit import compile_stage, material_of, stage_from_usda, usda, warnings_of
from stagekit import REC709_TO_ACESCG

from tessera.renderer._usd import Usd
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.mesh.primvars import export_primvars
from tessera.renderer.delegate.mesh.reader import MeshReader
from tessera.renderer.delegate.mesh.tangents import corner_tangents

# Two quads side by side: faces (0 1 4 3) and (1 2 5 4); fan triangles (0 1 4), (0 4 3),
# (1 2 5), (1 5 4): corner face-vertices (0 1 2), (0 2 3), (4 5 6), (4 6 7).
TWO_QUADS = """
def Mesh "Quads"
{
    int[] faceVertexCounts = [4, 4]
    int[] faceVertexIndices = [0, 1, 4, 3, 1, 2, 5, 4]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)]
    uniform token subdivisionScheme = "none"
    float primvars:k = 0.5 (interpolation = "constant")
    float2[] primvars:per_face = [(1, 2), (3, 4)] (interpolation = "uniform")
    float3[] primvars:per_point = [(0, 0, 0), (1, 1, 1), (2, 2, 2), (3, 3, 3), (4, 4, 4), (5, 5, 5)] (
        interpolation = "vertex")
    float[] primvars:varying = [0, 10, 20, 30, 40, 50] (interpolation = "varying")
    float4[] primvars:corners = [(0, 0, 0, 0), (1, 1, 1, 1), (2, 2, 2, 2)] (
        interpolation = "faceVarying")
    int[] primvars:corners:indices = [0, 1, 2, 0, 1, 1, 2, 2]
    color3f[] primvars:tint = [(1, 0, 0), (0, 1, 0)] (interpolation = "uniform")
    int[] primvars:ids = [3, 4] (interpolation = "uniform")
}
"""
CORNER_POINTS = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
CORNER_FV = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
TRI_FACE = np.array([0, 0, 1, 1])


def _export(tmp_path, names, rendering="lin_rec709_scene"):
    stage = stage_from_usda(tmp_path, "#usda 1.0\n" + TWO_QUADS)
    reader = MeshReader(stage.GetPrimAtPath("/Quads"))
    geometry = reader.read(Usd.TimeCode.Default())
    return export_primvars(reader, geometry, names, Usd.TimeCode.Default(),
                           ColorManager(rendering))


def test_primvars_of_every_interpolation_become_per_corner_arrays(tmp_path):
    names = {"k": 1, "per_face": 2, "per_point": 3, "varying": 1, "corners": 4, "ids": 1}
    out, warnings = _export(tmp_path, names)
    assert warnings == [] and set(out) == set(names)
    assert all(a.dtype == np.float32 and a.shape[:2] == (4, 3) for a in out.values())
    assert np.all(out["k"] == 0.5) and out["k"].shape == (4, 3, 1)
    assert np.array_equal(out["per_face"][:, 0], np.array([[1, 2], [1, 2], [3, 4], [3, 4]]))
    assert np.array_equal(out["per_point"][:, :, 0], CORNER_POINTS)
    assert np.array_equal(out["varying"][:, :, 0], CORNER_POINTS * 10)
    fv_values = np.array([0, 1, 2, 0, 1, 1, 2, 2])  # the indexed primvar, flattened
    assert np.array_equal(out["corners"][:, :, 3], fv_values[CORNER_FV])
    assert np.array_equal(out["ids"][:, :, 0], np.array([[3] * 3, [3] * 3, [4] * 3, [4] * 3]))


def test_colour_primvars_are_converted_into_the_rendering_space(tmp_path):
    out, _ = _export(tmp_path, {"tint": 3}, "lin_ap1_scene")
    face_colour = np.array([(1, 0, 0), (0, 1, 0)], dtype=np.float64)[TRI_FACE]
    expected = (REC709_TO_ACESCG @ face_colour.T).T
    assert np.allclose(out["tint"][:, 0], expected, atol=1e-5)


def test_missing_primvars_are_left_to_the_readers_fallback(tmp_path):
    out, warnings = _export(tmp_path, {"nothing": 2})
    assert out == {} and warnings == []


# -- tangents -----------------------------------------------------------------------------

def _grid(flip_left=False):
    """Two triangles per unit square over x in [-1, 1], y in [0, 1], uv = (x, y) or, on
    the left half when `flip_left`, mirrored uv = (-x, y)."""
    points = np.array([(-1, 0, 0), (0, 0, 0), (1, 0, 0), (-1, 1, 0), (0, 1, 0), (1, 1, 0)],
                      dtype=np.float64)
    tris = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    uv = points[:, :2].copy()
    corner_uv = uv[tris]
    if flip_left:
        corner_uv[:2, :, 0] = -corner_uv[:2, :, 0]
    return tris, points[tris], corner_uv


def test_tangents_follow_dp_du_with_positive_handedness():
    tris, p, uv = _grid()
    t = corner_tangents(tris, p, uv, None)
    assert t.shape == (4, 3, 4) and t.dtype == np.float32
    assert np.allclose(t[:, :, :3], (1, 0, 0)) and np.all(t[:, :, 3] == 1)


def test_mirrored_uvs_flip_the_handedness_and_are_not_averaged_across_the_seam():
    tris, p, uv = _grid(flip_left=True)
    t = corner_tangents(tris, p, uv, None)
    # Left half: u grows towards -x, so T = -x and w = -1 keeps B = w cross(N, T) = +y.
    assert np.allclose(t[:2, :, :3], (-1, 0, 0)) and np.all(t[:2, :, 3] == -1)
    assert np.allclose(t[2:, :, :3], (1, 0, 0)) and np.all(t[2:, :, 3] == 1)
    n = np.array([0.0, 0.0, 1.0])
    bitangent = t[:, :, 3:] * np.cross(n, t[:, :, :3])
    assert np.allclose(bitangent, (0, 1, 0), atol=1e-6)  # dP/dv everywhere


def test_tangents_are_orthogonal_to_curved_normals():
    tris, p, uv = _grid()
    normals = p.copy()
    normals[:, :, 2] = 1.0
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    t = corner_tangents(tris, p, uv, normals.astype(np.float32))
    assert np.allclose(np.einsum("tci,tci->tc", t[:, :, :3], normals), 0, atol=1e-6)
    assert np.allclose(np.linalg.norm(t[:, :, :3], axis=2), 1, atol=1e-6)


def test_a_normal_map_gives_the_mesh_uvs_from_its_st_and_tangents(tmp_path):
    body = """
def Material "M"
{
    token outputs:surface.connect = </M/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        normal3f inputs:normal.connect = </M/Normal.outputs:rgb>
        token outputs:surface
    }
    def Shader "Normal"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./flat.png@
        token inputs:sourceColorSpace = "raw"
        float4 inputs:scale = (2, 2, 2, 1)
        float4 inputs:bias = (-1, -1, -1, 0)
        float2 inputs:st.connect = </M/Uv2.outputs:result>
        float3 outputs:rgb
    }
    def Shader "Uv2"
    {
        uniform token info:id = "UsdPrimvarReader_float2"
        string inputs:varname = "uv2"
        float2 outputs:result
    }
}
"""
    from shadingkit import write_image
    write_image(tmp_path / "flat.png", np.full((4, 4, 3), (128, 128, 255), np.uint8))
    text = usda(body, "/M").replace(
        'float2[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")',
        'float2[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")\n'
        '    float2[] primvars:uv2 = [(1, 0), (0, 0), (0, 1), (1, 1)] (interpolation = "vertex")')
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    _, program = material_of(sink)
    assert program.normal_st == "uv2" and program.binds_normal
    mesh = sink.meshes[0]
    uv2 = np.array([(1, 0), (0, 0), (0, 1), (1, 1)], dtype=np.float32)
    assert np.array_equal(mesh.uvs, uv2[mesh.triangles])
    assert mesh.tangents.shape == (2, 3, 4)
    # uv2 runs u along -x: mirrored, T = -x, w = -1.
    assert np.allclose(mesh.tangents[:, :, :3], (-1, 0, 0)) and np.all(mesh.tangents[:, :, 3] == -1)
    assert "uv2" in mesh.primvars
    assert warnings_of(delegate, "/Quad0") == []


def test_a_normal_map_on_a_mesh_without_its_st_is_warned(tmp_path):
    body = """
def Material "M"
{
    token outputs:surface.connect = </M/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        normal3f inputs:normal.connect = </M/Pv.outputs:result>
        token outputs:surface
    }
    def Shader "Pv"
    {
        uniform token info:id = "UsdPrimvarReader_normal"
        string inputs:varname = "bent"
        normal3f outputs:result
    }
}
"""
    text = usda(body, "/M").replace("primvars:st", "primvars:other")
    delegate, sink = compile_stage(stage_from_usda(tmp_path, text))
    (warning,) = warnings_of(delegate, "/Quad0")
    assert "no 2-component primvar 'st'" in warning
    assert sink.meshes[0].tangents is None
