"""Mesh topology for the core: fan triangulation of faces of any valence, primvars of
every interpolation expanded to triangle corners, and smooth vertex normals.

Faces are fan-triangulated (as Hydra does); `orientation = leftHanded` reverses the
winding so the core always gets counter-clockwise fronts. A primvar (normals, st,
displayColor), indexed or not, becomes a per-triangle-corner array.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tessera.renderer._usd import Usd, UsdGeom
from tessera.renderer.delegate.mesh.subdiv import Refinement


class PrimSkipped(Exception):
    """The prim's data cannot be rendered; the message says why."""


class TopologyChanged(PrimSkipped):
    """The prim's points no longer fit the topology the core holds (another point count,
    another tessellation): a refit cannot take it, the scene is rebuilt."""


@dataclass
class Topology:
    """A fan triangulation: for each triangle, its face-vertex corners."""

    corner_fv: np.ndarray  # int64 (T, 3): face-vertex index of each corner
    corner_point: np.ndarray  # int64 (T, 3): point index of each corner
    tri_face: np.ndarray  # int64 (T,): the face each triangle comes from
    face_count: int
    face_vertex_count: int
    point_count: int
    dropped_faces: int  # faces with fewer than 3 vertices
    fv_point: np.ndarray  # int64 (F,): faceVertexIndices
    fv_face: np.ndarray  # int64 (F,): the face of each face-vertex
    _normal_plan: tuple | None = None  # smooth_normals' index arrays, built on first use

    def normal_plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(first triangle of each face that has one, those faces, scatter slots of the
        face-vertices): what smooth_normals needs, computed once per topology."""
        if self._normal_plan is None:
            has = np.flatnonzero(np.bincount(self.tri_face, minlength=self.face_count))
            first = np.searchsorted(self.tri_face, has) if len(has) else has
            slots = (self.fv_point[:, None] * 3 + np.arange(3)).reshape(-1)
            self._normal_plan = (first, has, slots)
        return self._normal_plan


_TOPOLOGY_CACHE: dict[tuple, Topology] = {}
_TOPOLOGY_CACHE_LIMIT = 4096


def triangulate_cached(counts: np.ndarray, indices: np.ndarray, point_count: int,
                       left_handed: bool) -> Topology:
    """triangulate(), remembered by topology: stages often hold many copies of one asset
    that are not instanced (scattered rocks, repeated furniture)."""
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    indices = np.asarray(indices, dtype=np.int64).reshape(-1)
    key = (hash(counts.tobytes()), hash(indices.tobytes()), len(counts), len(indices),
           point_count, left_handed)
    topo = _TOPOLOGY_CACHE.get(key)
    if topo is None or not (np.array_equal(topo.fv_point, indices)):
        topo = triangulate(counts, indices, point_count, left_handed)
        if len(_TOPOLOGY_CACHE) >= _TOPOLOGY_CACHE_LIMIT:
            _TOPOLOGY_CACHE.clear()
        _TOPOLOGY_CACHE[key] = topo
    return topo


def triangulate(counts: np.ndarray, indices: np.ndarray, point_count: int,
                left_handed: bool) -> Topology:
    """Fan-triangulate faces given by faceVertexCounts/faceVertexIndices.

    Raises PrimSkipped on data that cannot describe a mesh (indices out of range, counts
    that do not add up to the index count)."""
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    indices = np.asarray(indices, dtype=np.int64).reshape(-1)
    if np.any(counts < 0):
        raise PrimSkipped("faceVertexCounts has negative entries")
    if int(counts.sum()) != len(indices):
        raise PrimSkipped(
            f"faceVertexCounts adds up to {int(counts.sum())} but faceVertexIndices has "
            f"{len(indices)} entries")
    if len(indices) and (indices.min() < 0 or indices.max() >= point_count):
        bad = int(indices[(indices < 0) | (indices >= point_count)][0])
        raise PrimSkipped(
            f"faceVertexIndices has index {bad} out of range for {point_count} points")
    starts = np.concatenate(([0], np.cumsum(counts)[:-1])) if len(counts) else counts
    valid = counts >= 3
    tris_per_face = np.where(valid, counts - 2, 0)
    total = int(tris_per_face.sum())
    tri_face = np.repeat(np.arange(len(counts), dtype=np.int64), tris_per_face)
    # k = 0 .. n-3 within each face: position of the triangle in its fan.
    first_tri = np.concatenate(([0], np.cumsum(tris_per_face)[:-1])) if len(counts) else counts
    k = np.arange(total, dtype=np.int64) - np.repeat(first_tri, tris_per_face)
    base = starts[tri_face]
    corner_fv = np.empty((total, 3), dtype=np.int64)
    corner_fv[:, 0] = base
    if left_handed:  # clockwise in USD's sense: reverse so the core sees CCW fronts
        corner_fv[:, 1] = base + k + 2
        corner_fv[:, 2] = base + k + 1
    else:
        corner_fv[:, 1] = base + k + 1
        corner_fv[:, 2] = base + k + 2
    fv_face = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
    return Topology(corner_fv, indices[corner_fv], tri_face, len(counts), len(indices),
                    point_count, int((~valid).sum()), indices, fv_face)


def expand_primvar(values: np.ndarray, interpolation: str, topo: Topology) -> np.ndarray:
    """Per-triangle-corner values (T, 3, k) from a flattened primvar; raises ValueError
    when its length does not fit its interpolation."""
    values = np.asarray(values)
    if values.ndim == 1:
        values = values[:, None]
    expected = {
        "constant": 1, "uniform": topo.face_count, "vertex": topo.point_count,
        "varying": topo.point_count, "faceVarying": topo.face_vertex_count,
    }.get(interpolation)
    if expected is None:
        raise ValueError(f"unknown interpolation {interpolation!r}")
    if len(values) < expected or (interpolation == "constant" and len(values) < 1):
        raise ValueError(
            f"has {len(values)} values, {interpolation} interpolation needs {expected}")
    if interpolation == "constant":
        return np.broadcast_to(values[0], (len(topo.tri_face), 3, values.shape[1])).copy()
    if interpolation == "uniform":
        return np.repeat(values[topo.tri_face][:, None, :], 3, axis=1)
    if interpolation in ("vertex", "varying"):
        return values[topo.corner_point]
    return values[topo.corner_fv]


def face_normals(points: np.ndarray, triangles: np.ndarray, dtype=np.float64) -> np.ndarray:
    """Unnormalised triangle normals (length = twice the area)."""
    p = np.asarray(points, dtype=dtype)
    a = p[triangles[:, 0]]
    e1 = p[triangles[:, 1]] - a
    e2 = p[triangles[:, 2]] - a
    # The cross product written out: np.cross costs more than the math on small meshes.
    out = np.empty_like(e1)
    out[:, 0] = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
    out[:, 1] = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
    out[:, 2] = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    return out


def smooth_normals(points: np.ndarray, topo: Topology) -> np.ndarray:
    """Smooth vertex normals, per corner (T, 3, 3) float32.

    Each polygon contributes its area vector (the sum of its fan triangles' normals, i.e.
    Newell's normal) once to each of its vertices, so the result does not depend on how
    the polygon was split into triangles."""
    triangles = topo.corner_point
    # float32 is plenty for directions that are normalised below.
    fn = face_normals(points, triangles, np.float32)
    first, faces, slots = topo.normal_plan()
    polygon = np.zeros((topo.face_count, 3))
    if len(first):
        # A face's triangles are contiguous: reduceat sums each fan in one call.
        polygon[faces] = np.add.reduceat(fn, first, axis=0)
    acc = np.bincount(slots, weights=polygon[topo.fv_face].reshape(-1),
                      minlength=3 * len(points)).reshape(-1, 3)
    length = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    degenerate = length == 0
    if degenerate.any():
        length[degenerate] = 1.0
    vn = (acc / length[:, None]).astype(np.float32)
    corner_normals = vn[triangles]
    # A vertex whose faces cancel (a fin) has no normal: use its own polygon's.
    if degenerate.any():
        zero = degenerate[triangles]
        pn = polygon[topo.tri_face]
        pl = np.sqrt(np.einsum("ij,ij->i", pn, pn))[:, None]
        pn = np.divide(pn, pl, out=np.zeros_like(pn), where=pl > 0)
        corner_normals[zero] = np.repeat(pn[:, None, :], 3, axis=1)[zero].astype(np.float32)
    return corner_normals


def inherited_primvar(api: UsdGeom.PrimvarsAPI, name: str,
                       authored: set[str] | None = None) -> UsdGeom.Primvar | None:
    """The prim's own primvar, else a constant one inherited from an ancestor (USD's
    primvar inheritance: e.g. displayColor authored on an asset's root Xform)."""
    own = find_primvar(api, name, authored)
    if own is not None:
        return own
    pv = api.FindPrimvarWithInheritance(name)
    return pv if pv and pv.HasValue() else None


def find_primvar(api: UsdGeom.PrimvarsAPI, name: str,
             authored: set[str] | None = None) -> UsdGeom.Primvar | None:
    # Checking the authored names first skips building Primvar objects for primvars
    # the prim does not have (most meshes have few): a measurable share of load time.
    if authored is not None and f"primvars:{name}" not in authored:
        return None
    pv = api.GetPrimvar(name)
    return pv if pv and pv.HasValue() else None


def interpolation_is_scalar(pv: UsdGeom.Primvar, width: int, array: np.ndarray) -> bool:
    """A tuple-valued primvar authored as a single value (`float2 primvars:x = (1, 2)`)."""
    return width > 1 and not pv.GetTypeName().isArray and len(array) == width


def flattened(pv: UsdGeom.Primvar, time: Usd.TimeCode):
    """The primvar's values per element (indices applied), one value of its type per
    element whatever its `elementSize`: Tessera reads no tuples of values, and assets that
    author an elementSize equal to the array's length (Maya exports do; arnold-usd's test
    1485) render with their values, as Arnold renders them. None: no value, or an index out
    of range."""
    if pv.GetElementSize() <= 1:
        return pv.ComputeFlattened(time)
    values = pv.Get(time)
    if values is None:
        return None
    indices = pv.GetIndices(time)
    if not indices:
        return values
    array, index = np.asarray(values), np.asarray(indices)
    if index.min() < 0 or index.max() >= len(array):
        return None
    return array[index]


def element_size_note(pv: UsdGeom.Primvar) -> str | None:
    """The warning for a primvar whose elementSize is not read, or None."""
    size = pv.GetElementSize()
    if size <= 1:
        return None
    return (f"{pv.GetAttr().GetName()} has elementSize {size}: Tessera reads one value per "
            "element (elementSize 1), as Arnold does")


def read_primvar(pv: UsdGeom.Primvar, time: Usd.TimeCode, topo: Topology, dtype,
                  width: int, refinement: Refinement | None = None,
                  base_topo: Topology | None = None) -> np.ndarray:
    values = flattened(pv, time)
    if values is None:
        raise ValueError("has no value")
    array = np.asarray(values, dtype=dtype)
    if array.ndim == 0 or (array.ndim == 1 and interpolation_is_scalar(pv, width, array)):
        array = array.reshape(1, -1)  # a non-array (constant) primvar: one value
    if array.ndim == 1 and width > 1:
        array = array.reshape(-1, width)
    if not np.all(np.isfinite(array)):
        raise ValueError("has NaN or infinite values")
    interpolation = pv.GetInterpolation()
    if refinement is not None and interpolation != "constant":
        # Check the length against the authored topology, then refine the values.
        expand_primvar(array, interpolation, base_topo)
        array = refinement.primvar(array, interpolation)
    return expand_primvar(array, interpolation, topo).astype(np.float32)
