"""UsdGeom.Mesh and the gprims (Sphere, Cube, Cylinder, Cone, Capsule, Plane) as
triangle meshes for the core.

Meshes: faces of any valence are fan-triangulated (as Hydra does); `orientation =
leftHanded` reverses the winding so the core always gets counter-clockwise fronts;
primvars (normals, st, displayColor) of every interpolation, indexed or not, become
per-triangle-corner arrays. Meshes are not subdivided: a `catmullClark` (USD's default)
or `loop` mesh without authored normals gets smooth vertex normals, a `none` mesh flat
shading. Bad data (NaN points, out-of-range indices, counts that do not add up) skips the
prim with a message naming it; bad primvars are dropped with a warning.

Gprims are tessellated in object space with analytic normals and a (u, v) `st`, finely
enough to look round at film resolution (a sphere: 96 x 48 quads).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from renderer._usd import Usd, UsdGeom
from renderer.delegate.subdiv import MAX_LEVEL, Refinement, refine
from renderer.delegate.types import MeshData

GPRIM_TYPES = (UsdGeom.Sphere, UsdGeom.Cube, UsdGeom.Cylinder, UsdGeom.Cone,
               UsdGeom.Capsule, UsdGeom.Plane)
# Segments around / along round gprims: ~9K triangles for a sphere, smooth silhouettes.
ROUND_SEGMENTS = 96
SPHERE_RINGS = 48


class PrimSkipped(Exception):
    """The prim's data cannot be rendered; the message says why."""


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


@dataclass
class MeshGeometry:
    """The geometry part of a mesh prim, before materials: what set_mesh_points needs."""

    points: np.ndarray
    topo: Topology
    normals: np.ndarray | None  # per corner
    uvs: np.ndarray | None
    colors: np.ndarray | None  # per corner, authored space (converted by the caller)
    color_attr: Usd.Attribute | None
    constant_color: tuple[float, float, float] | None  # a single displayColor, authored space
    opacity: float | None  # constant displayOpacity
    double_sided: bool
    warnings: list[str]
    normals_computed: bool  # smooth normals derived from points (recompute on deform)
    tri_base_face: np.ndarray | None = None  # authored face of each triangle (subdivision)
    base_face_count: int | None = None

    @property
    def material_faces(self) -> tuple[np.ndarray, int]:
        """(authored face of each triangle, authored face count): what GeomSubsets and
        uniform bindings index, whether or not the mesh was refined."""
        if self.tri_base_face is None:
            return self.topo.tri_face, self.topo.face_count
        return self.tri_base_face, int(self.base_face_count)


def _inherited_primvar(api: UsdGeom.PrimvarsAPI, name: str,
                       authored: set[str] | None = None) -> UsdGeom.Primvar | None:
    """The prim's own primvar, else a constant one inherited from an ancestor (USD's
    primvar inheritance: e.g. displayColor authored on an asset's root Xform)."""
    own = _primvar(api, name, authored)
    if own is not None:
        return own
    pv = api.FindPrimvarWithInheritance(name)
    return pv if pv and pv.HasValue() else None


def _primvar(api: UsdGeom.PrimvarsAPI, name: str,
             authored: set[str] | None = None) -> UsdGeom.Primvar | None:
    # Checking the authored names first skips building Primvar objects for primvars
    # the prim does not have (most meshes have few): a measurable share of load time.
    if authored is not None and f"primvars:{name}" not in authored:
        return None
    pv = api.GetPrimvar(name)
    return pv if pv and pv.HasValue() else None


def _read_primvar(pv: UsdGeom.Primvar, time: Usd.TimeCode, topo: Topology, dtype,
                  width: int, refinement: Refinement | None = None,
                  base_topo: Topology | None = None) -> np.ndarray:
    values = pv.ComputeFlattened(time)
    if values is None:
        raise ValueError("has no value")
    array = np.asarray(values, dtype=dtype)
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


SUBDIVISION_LEVEL_PRIMVAR = "tessera:subdivisionLevel"


class MeshReader:
    """Reads one UsdGeom.Mesh prim; knows which of its attributes vary in time.

    A `catmullClark` mesh is refined `subdivision_level` times (the RenderSettings'
    `tessera:subdivisionLevel`, or the mesh's own constant primvar
    `primvars:tessera:subdivisionLevel`); level 0, the default, renders the control
    cage with smooth normals, as Hydra does."""

    def __init__(self, prim: Usd.Prim, subdivision_level: int = 0):
        self.prim = prim
        self.mesh = UsdGeom.Mesh(prim)
        self.primvars = UsdGeom.PrimvarsAPI(prim)
        self.default_level = subdivision_level
        self._refinement: Refinement | None = None
        self._base_point_count = 0
        self.skinning = None  # a delegate.skel.SkinnedMesh when UsdSkel deforms the mesh

    def _points(self, time: Usd.TimeCode, warnings: list[str] | None) -> np.ndarray:
        """The mesh's points at a time: as authored, or skinned (skeleton space)."""
        value = self.mesh.GetPointsAttr().Get(time)
        if self.skinning is not None and value is not None:
            skinned = self.skinning.skin(value, time)
            if skinned is not None:
                return skinned
            if warnings is not None:
                warnings.append("UsdSkel could not skin the mesh (check jointIndices/"
                                "jointWeights); rendered undeformed")
        return np.asarray(value if value is not None else [], dtype=np.float32).reshape(-1, 3)

    def points_vary(self) -> bool:
        if self.skinning is not None and self.skinning.varies():
            return True
        return self.mesh.GetPointsAttr().ValueMightBeTimeVarying()

    def structure_attrs(self) -> list[Usd.Attribute]:
        """Attributes whose change over time needs a rebuild, not a refit (only authored
        ones: an attribute without opinions cannot vary)."""
        authored = set(self.prim.GetAuthoredPropertyNames())
        attrs = [self.prim.GetAttribute(name) for name in
                 ("faceVertexCounts", "faceVertexIndices", "orientation", "doubleSided")
                 if name in authored]
        for name in ("st", "displayColor", "displayOpacity"):
            if f"primvars:{name}" not in authored:
                continue
            pv = self.primvars.GetPrimvar(name)
            if pv:
                attrs.append(pv.GetAttr())
                if pv.GetIndicesAttr():
                    attrs.append(pv.GetIndicesAttr())
        return attrs

    def read(self, time: Usd.TimeCode) -> MeshGeometry:
        mesh = self.mesh
        early: list[str] = []
        points = self._points(time, early)
        # One reduction: any NaN or infinity makes the sum non-finite.
        if not np.isfinite(points.sum(dtype=np.float64)):
            bad = int(np.argwhere(~np.isfinite(points).all(axis=1))[0][0])
            raise PrimSkipped(f"points has NaN or infinite values (first at point {bad})")
        counts = mesh.GetFaceVertexCountsAttr().Get(time)
        indices = mesh.GetFaceVertexIndicesAttr().Get(time)
        counts = np.asarray(counts if counts is not None else [], dtype=np.int64)
        indices = np.asarray(indices if indices is not None else [], dtype=np.int64)
        left = mesh.GetOrientationAttr().Get(time) == UsdGeom.Tokens.leftHanded
        topo = triangulate_cached(counts, indices, len(points), left)  # validates too
        warnings: list[str] = early
        if self.skinning is not None:
            warnings.extend(self.skinning.warnings())
        authored = set(self.prim.GetAuthoredPropertyNames())
        if topo.dropped_faces:
            warnings.append(f"{topo.dropped_faces} faces with fewer than 3 vertices ignored")
        scheme = mesh.GetSubdivisionSchemeAttr().Get(time)
        level = self._level(time, scheme, authored, warnings)
        base_topo, refinement = topo, None
        self._base_point_count = len(points)
        if level > 0 and len(topo.tri_face):
            refinement = refine(counts, indices, len(points), level)
            points = refinement.points(points)
            topo = triangulate(refinement.counts, refinement.indices, refinement.point_count, left)
        self._refinement = refinement
        normals = None
        computed = False
        pv = _primvar(self.primvars, "normals", authored)
        source = pv
        try:
            if refinement is not None:
                pass  # subdivision surfaces ignore authored normals (UsdGeomMesh)
            elif pv is not None:
                normals = _read_primvar(pv, time, topo, np.float32, 3)
            elif "normals" in authored and mesh.GetNormalsAttr().HasValue():
                attr = mesh.GetNormalsAttr()
                source = attr
                values = np.asarray(attr.Get(time), dtype=np.float32).reshape(-1, 3)
                if not np.all(np.isfinite(values)):
                    raise ValueError("has NaN or infinite values")
                normals = expand_primvar(values, mesh.GetNormalsInterpolation(), topo)
        except ValueError as error:
            warnings.append(f"{'primvars:normals' if source is pv else 'normals'} {error}; "
                            "ignored (normals derived from points)")
            normals = None
        triangles = topo.corner_point
        if normals is None and scheme != UsdGeom.Tokens.none and len(triangles):
            normals = smooth_normals(points, topo)
            computed = True
        uvs = None
        st = _primvar(self.primvars, "st", authored)
        if st is not None:
            try:
                uvs = _read_primvar(st, time, topo, np.float32, 2, refinement, base_topo)
            except ValueError as error:
                warnings.append(f"primvars:st {error}; ignored")
        colors, color_attr, constant = None, None, None
        dc = _inherited_primvar(self.primvars, "displayColor", authored)
        if dc is not None:
            try:
                values = np.asarray(dc.ComputeFlattened(time), dtype=np.float32).reshape(-1, 3)
                if not np.all(np.isfinite(values)):
                    raise ValueError("has NaN or infinite values")
                if len(values) and (dc.GetInterpolation() == "constant" or
                                    bool(np.all(values == values[0]))):
                    # One color for the whole prim: no per-corner array needed.
                    constant = (float(values[0, 0]), float(values[0, 1]), float(values[0, 2]))
                else:
                    interpolation = dc.GetInterpolation()
                    if refinement is not None:
                        expand_primvar(values, interpolation, base_topo)  # length check
                        values = refinement.primvar(values, interpolation)
                    colors = expand_primvar(values, interpolation, topo).astype(np.float32)
                color_attr = dc.GetAttr()
            except ValueError as error:
                warnings.append(f"primvars:displayColor {error}; ignored")
        opacity = None
        do = _inherited_primvar(self.primvars, "displayOpacity", authored)
        if do is not None:
            values = do.ComputeFlattened(time)
            if values is not None and len(values):
                opacity = float(values[0])
                if len({float(v) for v in values}) > 1:
                    warnings.append("varying displayOpacity is not supported; its first value "
                                    "is used for the whole prim")
        geometry = MeshGeometry(points, topo, normals, uvs, colors, color_attr, constant, opacity,
                                bool(mesh.GetDoubleSidedAttr().Get(time)), warnings, computed)
        if refinement is not None:
            geometry.tri_base_face = refinement.base_face[topo.tri_face]
            geometry.base_face_count = base_topo.face_count
        return geometry

    def _level(self, time: Usd.TimeCode, scheme: str, authored: set[str],
               warnings: list[str]) -> int:
        level = self.default_level
        name = f"primvars:{SUBDIVISION_LEVEL_PRIMVAR}"
        if name in authored:
            value = self.prim.GetAttribute(name).Get(time)
            if value is not None:
                level = int(value)
        if level <= 0:
            return 0
        if scheme != UsdGeom.Tokens.catmullClark:
            return 0  # none/bilinear/loop meshes are not refined
        if level > MAX_LEVEL:
            warnings.append(f"subdivision level {level} clamped to {MAX_LEVEL}")
            level = MAX_LEVEL
        return level

    def read_points(self, time: Usd.TimeCode, topo: Topology,
                    recompute_normals: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Points (and derived normals) at another time, for a refit."""
        points = self._points(time, None)
        expected = self._base_point_count if self._refinement is not None else topo.point_count
        if len(points) != expected:
            raise PrimSkipped(f"point count changes over time ({expected} -> {len(points)})")
        if not np.all(np.isfinite(points)):
            raise PrimSkipped("points has NaN or infinite values at this time")
        if self._refinement is not None:
            refined = self._refinement.points(points)
            return refined, smooth_normals(refined, topo)
        normals = None
        pv = _primvar(self.primvars, "normals")
        if pv is not None and pv.ValueMightBeTimeVarying():
            try:
                normals = _read_primvar(pv, time, topo, np.float32, 3)
            except ValueError:
                normals = None
        if normals is None and recompute_normals:
            normals = smooth_normals(points, topo)
        return points, normals


# -- gprims ------------------------------------------------------------------------------

def _axis_frame(axis: str) -> np.ndarray:
    """Rows map a local Z-up frame to the gprim's axis (USD's X, Y or Z)."""
    if axis == "X":
        return np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=np.float64)
    if axis == "Y":
        return np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
    return np.eye(3)


@dataclass
class Tessellation:
    """An indexed triangle mesh with per-vertex normals and st."""

    points: np.ndarray  # (N, 3) float64
    normals: np.ndarray  # (N, 3)
    uvs: np.ndarray  # (N, 2)
    triangles: np.ndarray  # (T, 3) int64, CCW seen from outside

    def transformed(self, frame: np.ndarray) -> Tessellation:
        return Tessellation(self.points @ frame, self.normals @ frame, self.uvs, self.triangles)


def _grid_triangles(rows: int, cols: int, offset: int = 0) -> np.ndarray:
    """Two CCW triangles per cell of a (rows+1) x (cols+1) vertex grid, u along cols."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    v00 = offset + r * (cols + 1) + c
    v01 = v00 + 1
    v10 = v00 + cols + 1
    v11 = v10 + 1
    tris = np.stack([np.stack([v00, v01, v11], -1), np.stack([v00, v11, v10], -1)], axis=2)
    return tris.reshape(-1, 3)


def _revolve(profile: np.ndarray, profile_normals: np.ndarray, v: np.ndarray,
             segments: int = ROUND_SEGMENTS) -> Tessellation:
    """Surface of revolution about +Z of a profile given as (radius, z) rows from bottom
    to top, with (nr, nz) normals; u goes around counter-clockwise seen from +Z."""
    u = np.linspace(0.0, 1.0, segments + 1)
    phi = 2.0 * math.pi * u
    cos, sin = np.cos(phi), np.sin(phi)
    rad, z = profile[:, 0][:, None], profile[:, 1][:, None]
    nr, nz = profile_normals[:, 0][:, None], profile_normals[:, 1][:, None]
    points = np.stack([rad * cos, rad * sin, np.broadcast_to(z, (rad * cos).shape)], -1)
    normals = np.stack([nr * cos, nr * sin, np.broadcast_to(nz, (rad * cos).shape)], -1)
    uv = np.stack(np.broadcast_arrays(u[None, :], v[:, None]), -1)
    rows = len(profile) - 1
    return Tessellation(points.reshape(-1, 3), normals.reshape(-1, 3), uv.reshape(-1, 2),
                        _grid_triangles(rows, segments))


def _disk(radius: float, z: float, up: bool, segments: int = ROUND_SEGMENTS) -> Tessellation:
    """A flat cap as a triangle fan around a center vertex."""
    phi = 2.0 * math.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(phi), radius * np.sin(phi), np.full(segments, z)], -1)
    points = np.vstack([[0.0, 0.0, z], ring])
    normals = np.tile([0.0, 0.0, 1.0 if up else -1.0], (segments + 1, 1))
    uvs = np.vstack([[0.5, 0.5], 0.5 + 0.5 * np.stack([np.cos(phi), np.sin(phi)], -1)])
    i = np.arange(segments)
    j = (i + 1) % segments
    tris = np.stack([np.zeros(segments, dtype=np.int64), i + 1, j + 1], -1)
    if not up:
        tris = tris[:, [0, 2, 1]]
    return Tessellation(points, normals, uvs, tris)


def _merge(parts: list[Tessellation]) -> Tessellation:
    offset = 0
    tris = []
    for part in parts:
        tris.append(part.triangles + offset)
        offset += len(part.points)
    return Tessellation(np.vstack([p.points for p in parts]), np.vstack([p.normals for p in parts]),
                        np.vstack([p.uvs for p in parts]), np.vstack(tris))


def tessellate_sphere(radius: float) -> Tessellation:
    theta = np.linspace(-0.5 * math.pi, 0.5 * math.pi, SPHERE_RINGS + 1)  # latitude
    profile_n = np.stack([np.cos(theta), np.sin(theta)], -1)
    profile_n[0] = (0.0, -1.0)
    profile_n[-1] = (0.0, 1.0)
    profile = profile_n * radius
    profile[0, 0] = profile[-1, 0] = 0.0
    return _revolve(profile, profile_n, (theta - theta[0]) / math.pi)


def tessellate_cylinder(radius_bottom: float, radius_top: float, height: float,
                        caps: bool = True) -> Tessellation:
    """A (truncated) cone/cylinder along Z from -height/2 to height/2."""
    h = 0.5 * height
    slope = radius_bottom - radius_top  # normal tilts up as the radius shrinks
    length = math.hypot(height, slope) or 1.0
    n = np.array([height / length, slope / length])
    profile = np.array([[radius_bottom, -h], [radius_top, h]])
    side = _revolve(profile, np.array([n, n]), np.array([0.0, 1.0]))
    parts = [side]
    if caps and radius_bottom > 0:
        parts.append(_disk(radius_bottom, -h, up=False))
    if caps and radius_top > 0:
        parts.append(_disk(radius_top, h, up=True))
    return _merge(parts)


def tessellate_capsule(radius_bottom: float, radius_top: float, height: float) -> Tessellation:
    """A cylinder of `height` (excluding the caps) with hemispherical ends (the USD
    Capsule: total length height + 2 radius)."""
    h = 0.5 * height
    half = SPHERE_RINGS // 2
    lat_b = np.linspace(-0.5 * math.pi, 0.0, half + 1)
    lat_t = np.linspace(0.0, 0.5 * math.pi, half + 1)
    nb = np.stack([np.cos(lat_b), np.sin(lat_b)], -1)
    nt = np.stack([np.cos(lat_t), np.sin(lat_t)], -1)
    pb = nb * radius_bottom + [0.0, -h]
    pt = nt * radius_top + [0.0, h]
    pb[0, 0] = 0.0
    pt[-1, 0] = 0.0
    profile = np.vstack([pb, pt])
    normals = np.vstack([nb, nt])
    normals[0] = (0.0, -1.0)
    normals[-1] = (0.0, 1.0)
    z = profile[:, 1]
    v = (z - z[0]) / ((z[-1] - z[0]) or 1.0)
    return _revolve(profile, normals, v)


def tessellate_cube(size: float) -> Tessellation:
    h = 0.5 * size
    parts = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u_axis = np.zeros(3)
            u_axis[(axis + 1) % 3] = 1.0
            v_axis = np.cross(n, u_axis)
            corners = np.array([
                n * h - u_axis * h - v_axis * h, n * h + u_axis * h - v_axis * h,
                n * h + u_axis * h + v_axis * h, n * h - u_axis * h + v_axis * h])
            parts.append(Tessellation(corners, np.tile(n, (4, 1)),
                                      np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64),
                                      np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)))
    return _merge(parts)


def tessellate_plane(width: float, length: float) -> Tessellation:
    """USD Plane with axis Z: width along X, length along Y, facing +Z."""
    w, h = 0.5 * width, 0.5 * length
    points = np.array([[-w, -h, 0], [w, -h, 0], [w, h, 0], [-w, h, 0]], dtype=np.float64)
    return Tessellation(points, np.tile([0.0, 0.0, 1.0], (4, 1)),
                        np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64),
                        np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64))


def _get(attr: Usd.Attribute, time: Usd.TimeCode, default):
    value = attr.Get(time) if attr else None
    return default if value is None else value


def _plane_frame(axis: str) -> np.ndarray:
    """Plane's axis is its normal: map local Z to it keeping (width, length) on the
    remaining axes in order (X: Y,Z; Y: Z,X... as UsdGeomPlane's extent computation)."""
    if axis == "X":
        return np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]], dtype=np.float64)
    if axis == "Y":
        return np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=np.float64)
    return np.eye(3)


def _drop_degenerate(t: Tessellation) -> Tessellation:
    """Remove the zero-area triangles a revolved profile has at its poles."""
    p = t.points
    area2 = np.linalg.norm(np.cross(p[t.triangles[:, 1]] - p[t.triangles[:, 0]],
                                    p[t.triangles[:, 2]] - p[t.triangles[:, 0]]), axis=1)
    scale = float(np.abs(p).max()) if len(p) else 0.0
    keep = area2 > 1e-12 * max(scale * scale, 1e-30)
    return Tessellation(t.points, t.normals, t.uvs, t.triangles[keep])


def tessellate_gprim(prim: Usd.Prim, time: Usd.TimeCode) -> Tessellation:
    """The tessellation of a gprim at a time, in its object space."""
    return _drop_degenerate(_tessellate_gprim(prim, time))


def _tessellate_gprim(prim: Usd.Prim, time: Usd.TimeCode) -> Tessellation:
    if prim.IsA(UsdGeom.Sphere):
        return tessellate_sphere(float(_get(UsdGeom.Sphere(prim).GetRadiusAttr(), time, 1.0)))
    if prim.IsA(UsdGeom.Cube):
        return tessellate_cube(float(_get(UsdGeom.Cube(prim).GetSizeAttr(), time, 2.0)))
    if prim.IsA(UsdGeom.Plane):
        plane = UsdGeom.Plane(prim)
        t = tessellate_plane(float(_get(plane.GetWidthAttr(), time, 2.0)),
                             float(_get(plane.GetLengthAttr(), time, 2.0)))
        return t.transformed(_plane_frame(str(_get(plane.GetAxisAttr(), time, "Z"))))
    if prim.IsA(UsdGeom.Cone):
        cone = UsdGeom.Cone(prim)
        t = tessellate_cylinder(float(_get(cone.GetRadiusAttr(), time, 1.0)), 0.0,
                                float(_get(cone.GetHeightAttr(), time, 2.0)))
        return t.transformed(_axis_frame(str(_get(cone.GetAxisAttr(), time, "Z"))))
    if prim.IsA(UsdGeom.Cylinder) or prim.GetTypeName() == "Cylinder_1":
        radius = _get(prim.GetAttribute("radius"), time, 1.0)
        bottom = float(_get(prim.GetAttribute("radiusBottom"), time, radius))
        top = float(_get(prim.GetAttribute("radiusTop"), time, radius))
        t = tessellate_cylinder(bottom, top, float(_get(prim.GetAttribute("height"), time, 2.0)))
        return t.transformed(_axis_frame(str(_get(prim.GetAttribute("axis"), time, "Z"))))
    if prim.IsA(UsdGeom.Capsule) or prim.GetTypeName() == "Capsule_1":
        radius = _get(prim.GetAttribute("radius"), time, 0.5)
        bottom = float(_get(prim.GetAttribute("radiusBottom"), time, radius))
        top = float(_get(prim.GetAttribute("radiusTop"), time, radius))
        t = tessellate_capsule(bottom, top, float(_get(prim.GetAttribute("height"), time, 1.0)))
        return t.transformed(_axis_frame(str(_get(prim.GetAttribute("axis"), time, "Z"))))
    raise PrimSkipped(f"{prim.GetTypeName()} is not a gprim Tessera tessellates")


def is_gprim(prim: Usd.Prim) -> bool:
    return any(prim.IsA(t) for t in GPRIM_TYPES) or prim.GetTypeName() in ("Cylinder_1", "Capsule_1")


GPRIM_PARAMS = ("radius", "radiusTop", "radiusBottom", "height", "size", "width", "length", "axis")


class GprimReader:
    """A gprim read as a MeshGeometry, so the scene treats it like any mesh."""

    def __init__(self, prim: Usd.Prim):
        self.prim = prim
        self.gprim = UsdGeom.Gprim(prim)
        self.primvars = UsdGeom.PrimvarsAPI(prim)

    def _param_attrs(self) -> list[Usd.Attribute]:
        return [a for a in (self.prim.GetAttribute(n) for n in GPRIM_PARAMS) if a]

    def points_vary(self) -> bool:
        return any(a.ValueMightBeTimeVarying() for a in self._param_attrs())

    def structure_attrs(self) -> list[Usd.Attribute]:
        attrs = [self.gprim.GetDoubleSidedAttr(), self.gprim.GetOrientationAttr()]
        for name in ("displayColor", "displayOpacity"):
            pv = self.primvars.GetPrimvar(name)
            if pv:
                attrs.append(pv.GetAttr())
        if self.prim.GetAttribute("axis"):
            attrs.append(self.prim.GetAttribute("axis"))
        return attrs

    def read(self, time: Usd.TimeCode) -> MeshGeometry:
        t = tessellate_gprim(self.prim, time)
        left = self.gprim.GetOrientationAttr().Get(time) == UsdGeom.Tokens.leftHanded
        tris = t.triangles[:, [0, 2, 1]] if left else t.triangles
        counts = np.full(len(tris), 3, dtype=np.int64)
        topo = triangulate(counts, tris.reshape(-1), len(t.points), False)
        normals = t.normals[topo.corner_point].astype(np.float32)
        uvs = t.uvs[topo.corner_point].astype(np.float32)
        warnings: list[str] = []
        color_attr, constant, opacity = None, None, None
        dc = _inherited_primvar(self.primvars, "displayColor")
        if dc is not None:
            values = np.asarray(dc.ComputeFlattened(time), dtype=np.float32).reshape(-1, 3)
            if dc.GetInterpolation() != "constant" and len(values) > 1:
                warnings.append("non-constant displayColor on a gprim: its first value is used")
            if len(values) and np.all(np.isfinite(values[0])):
                constant = (float(values[0, 0]), float(values[0, 1]), float(values[0, 2]))
                color_attr = dc.GetAttr()
        do = _inherited_primvar(self.primvars, "displayOpacity")
        if do is not None:
            values = do.ComputeFlattened(time)
            if values is not None and len(values):
                opacity = float(values[0])
        return MeshGeometry(t.points.astype(np.float32), topo, normals, uvs, None, color_attr,
                            constant, opacity, bool(self.gprim.GetDoubleSidedAttr().Get(time)), warnings,
                            False)

    def read_points(self, time: Usd.TimeCode, topo: Topology,
                    recompute_normals: bool) -> tuple[np.ndarray, np.ndarray | None]:
        geometry = self.read(time)
        if geometry.topo.point_count != topo.point_count:
            raise PrimSkipped("tessellation changes over time")
        return geometry.points, geometry.normals


def reader_for(prim: Usd.Prim, subdivision_level: int = 0) -> MeshReader | GprimReader | None:
    if prim.IsA(UsdGeom.Mesh):
        return MeshReader(prim, subdivision_level)
    if is_gprim(prim):
        return GprimReader(prim)
    return None


def build_mesh_data(geometry: MeshGeometry, material_ids: np.ndarray,
                    colors: np.ndarray | None) -> MeshData:
    """The core's arrays for a geometry; `colors` already in the rendering space (only
    when a material of the mesh uses vertex colors)."""
    return MeshData(
        points=np.ascontiguousarray(geometry.points, dtype=np.float32),
        triangles=np.ascontiguousarray(geometry.topo.corner_point, dtype=np.uint32),
        material_ids=np.ascontiguousarray(material_ids, dtype=np.uint32),
        normals=geometry.normals,
        uvs=geometry.uvs,
        colors=colors,
    )
