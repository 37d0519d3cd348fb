"""UsdGeom.Mesh prims read as triangle meshes (MeshGeometry), at a time.

Primvars (normals, st, displayColor) become per-triangle-corner arrays
(renderer/delegate/mesh/topology.py). A `catmullClark` (USD's default) or `loop` mesh
without authored normals gets smooth vertex normals, a `none` mesh flat shading; a
`catmullClark` mesh is refined when a subdivision level asks for it (subdiv.py). Bad data
(NaN points, out-of-range indices, counts that do not add up) skips the prim with a
message naming it; bad primvars are dropped with a warning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tessera.renderer._usd import Usd, UsdGeom
from tessera.renderer.delegate.mesh.subdiv import MAX_LEVEL, Refinement, refine
from tessera.renderer.delegate.mesh.topology import (
    PrimSkipped,
    Topology,
    TopologyChanged,
    element_size_note,
    expand_primvar,
    find_primvar,
    inherited_primvar,
    read_primvar,
    smooth_normals,
    triangulate,
    triangulate_cached,
)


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
        self._topo, self._base_topo = topo, base_topo
        normals = None
        computed = False
        pv = find_primvar(self.primvars, "normals", authored)
        source = pv
        try:
            if refinement is not None:
                pass  # subdivision surfaces ignore authored normals (UsdGeomMesh)
            elif pv is not None:
                normals = read_primvar(pv, time, topo, np.float32, 3)
                note = element_size_note(pv)
                if note:
                    warnings.append(note)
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
        st = find_primvar(self.primvars, "st", authored)
        if st is not None:
            try:
                uvs = read_primvar(st, time, topo, np.float32, 2, refinement, base_topo)
                note = element_size_note(st)
                if note:
                    warnings.append(note)
            except ValueError as error:
                warnings.append(f"primvars:st {error}; ignored")
        colors, color_attr, constant = None, None, None
        dc = inherited_primvar(self.primvars, "displayColor", authored)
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
        do = inherited_primvar(self.primvars, "displayOpacity", authored)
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

    def read_program_primvar(self, pv: UsdGeom.Primvar, time: Usd.TimeCode,
                             width: int) -> np.ndarray:
        """A primvar a shading program reads, per corner of the last read() (refined
        with the mesh); ValueError when it does not fit the topology."""
        return read_primvar(pv, time, self._topo, np.float32, width, self._refinement,
                            self._base_topo)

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
            raise TopologyChanged(f"point count changes over time ({expected} -> {len(points)})")
        if not np.all(np.isfinite(points)):
            raise PrimSkipped("points has NaN or infinite values at this time")
        if self._refinement is not None:
            refined = self._refinement.points(points)
            return refined, smooth_normals(refined, topo)
        normals = None
        pv = find_primvar(self.primvars, "normals")
        if pv is not None and pv.ValueMightBeTimeVarying():
            try:
                normals = read_primvar(pv, time, topo, np.float32, 3)
            except ValueError:
                normals = None
        if normals is None and recompute_normals:
            normals = smooth_normals(points, topo)
        return points, normals
