"""The mesh adapter: UsdGeom.Mesh prims and gprims to core meshes and their instances.

Each prim becomes a core geometry (per-face material ids from its binding and
`materialBind` GeomSubsets, else the displayColor fallback material) and an instance with
its world transform (UsdGeom.XformCache: every xformOp kind and `!resetXformStack!`).
Instance proxies of one prototype share one core geometry when their material bindings
agree; skinned meshes (UsdSkel) are placed by their Skeleton and never shared.

Between frames: moved prims get `set_instance_transform`, deforming meshes
`set_mesh_points` (a BLAS refit). A new point count or tessellation cannot be refit:
`update` raises RebuildNeeded. Topology, primvars and materials are tracked as structure
(SyncContext.track) and rebuild the scene on the frames where they differ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tessera.renderer._usd import Usd, UsdGeom
from tessera.renderer.delegate import materials as mat
from tessera.renderer.delegate.bounds import Bounds, transform_bounds
from tessera.renderer.delegate.mesh.gprims import GprimReader, is_gprim
from tessera.renderer.delegate.mesh.primvars import export_primvars
from tessera.renderer.delegate.mesh.reader import MeshGeometry, MeshReader
from tessera.renderer.delegate.mesh.tangents import corner_tangents
from tessera.renderer.delegate.mesh.topology import PrimSkipped, Topology, TopologyChanged
from tessera.renderer.delegate.records import MeshData
from tessera.renderer.delegate.skel import SkelBindings
from tessera.renderer.delegate.sync import RebuildNeeded, SyncContext, UpdateStats

# lin_rec709, when displayColor is not authored (UsdGeomGprim's fallback).
DEFAULT_DISPLAY_COLOR = (0.18, 0.18, 0.18)

GeometryReader = MeshReader | GprimReader


def reader_for(prim: Usd.Prim, subdivision_level: int = 0) -> GeometryReader | None:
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


def _listed(values: np.ndarray, shown: int = 8) -> str:
    """Some values of an array, and how many more, for a warning."""
    head = ", ".join(str(int(v)) for v in values[:shown])
    return head + (f", ... {len(values) - shown} more" if len(values) > shown else "")


@dataclass
class GeometryRecord:
    geometry_id: int
    path: str
    reader: GeometryReader
    topo: Topology
    normals_computed: bool
    bounds: Bounds | None
    points_vary: bool
    double_sided: bool


@dataclass
class InstanceRecord:
    instance_id: int
    geometry: GeometryRecord
    prim: Usd.Prim
    xform: np.ndarray
    xform_varies: bool


class MeshAdapter:
    """Meshes and gprims of one core scene (a PrimAdapter, renderer/delegate/sync.py)."""

    def __init__(self, context: SyncContext, skel: SkelBindings):
        self.context = context
        self.skel = skel
        self.instances: list[InstanceRecord] = []
        self.geometries: dict[tuple, GeometryRecord] = {}
        self._material_ids: dict[str, int] = {}
        self.emissive = False  # some geometry has a material with an emissiveColor
        self._materials = mat.MaterialReader(context.color, context.file)
        self._fallbacks: dict[tuple, mat.ResolvedMaterial] = {}
        self._native_instance_index: dict[str, dict[str, int]] = {}

    @staticmethod
    def accepts(prim: Usd.Prim) -> bool:
        return prim.IsA(UsdGeom.Mesh) or is_gprim(prim)

    # -- populate -----------------------------------------------------------------------

    def populate(self, prim: Usd.Prim, time: Usd.TimeCode) -> None:
        """One mesh or gprim prim: its geometry (shared between instance proxies of a
        prototype when their materials agree) and an instance at its world transform."""
        ctx = self.context
        reader = reader_for(prim, ctx.options.subdivision_level)
        share_key = None
        instance_id = 0
        skinned = self.skel.get(prim) if isinstance(reader, MeshReader) else None
        if prim.IsInstanceProxy():
            share_key = str(prim.GetPrimInPrototype().GetPath())
            per_proto = self._native_instance_index.setdefault(share_key, {})
            instance_id = per_proto.setdefault(str(prim.GetPath()), len(per_proto))
        placed = prim
        if skinned is not None:
            # Skinned points are in skeleton space: the Skeleton places them, and each
            # instance has its own pose, so nothing is shared.
            reader.skinning = skinned
            share_key = None
            placed = skinned.skel_prim
        record = self.geometry(prim, reader, time, share_key)
        if record is None:
            return
        xform = ctx.world(placed)
        instance = ctx.sink.add_instance(record.geometry_id, xform,
                                         ctx.prim_id(str(prim.GetPath())), instance_id,
                                         record.double_sided, False)
        self.instances.append(InstanceRecord(instance, record, placed, xform,
                                             ctx.xform_varies(placed)))

    def geometry(self, prim: Usd.Prim, reader: GeometryReader, time: Usd.TimeCode,
                 share_key: str | None) -> GeometryRecord | None:
        """The core geometry of a mesh prim (also the point instancers' prototypes);
        None if the prim is skipped (the problem is reported)."""
        ctx = self.context
        path = str(prim.GetPath())
        try:
            geometry = reader.read(time)
        except PrimSkipped as error:
            ctx.problem(f"{error}; prim skipped", path, skipped=True)
            return None
        for warning in geometry.warnings:
            ctx.problem(warning, path)
        for attr in reader.structure_attrs():
            ctx.track(attr, time)
        if len(geometry.topo.tri_face) == 0:
            ctx.problem("the mesh has no faces to render; ignored", path)
            return None
        tri_face, face_count = geometry.material_faces  # authored faces (subdivision-safe)
        face_material = np.zeros(face_count, dtype=np.int64)
        resolved = [self._resolve_material(prim, path, geometry, time)]
        for subset in mat.material_subsets(prim):
            indices = subset.GetIndicesAttr().Get(time)
            if indices is None:
                continue
            indices = np.asarray(indices, dtype=np.int64)
            bad = (indices < 0) | (indices >= face_count)
            if bad.any():
                # A few bad indices (often from a mesh edited after its subsets were
                # made) should not lose the material of every face the subset names.
                ctx.problem(f"GeomSubset {subset.GetPrim().GetName()} has indices outside "
                            f"0..{face_count - 1} ({_listed(indices[bad])}); they are "
                            "ignored, its other faces keep its material", path)
                indices = indices[~bad]
            resolved.append(self._resolve_material(subset.GetPrim(), path, geometry, time))
            face_material[indices] = len(resolved) - 1
            ctx.track(subset.GetIndicesAttr(), time)
        ids = [self._material_id(r) for r in resolved]
        key = (share_key or path, tuple(ids))
        record = self.geometries.get(key)
        if record is not None:
            return record
        colors = None
        if any(r.desc.use_vertex_color for r in resolved):
            colors = self._vertex_colors(geometry)
        material_ids = np.asarray(ids, dtype=np.uint32)[face_material[tri_face]]
        data = build_mesh_data(geometry, material_ids, colors)
        programs = [r.program for r in resolved if r.program is not None]
        if programs:
            self._shading_arrays(data, reader, geometry, programs, time, path)
        geometry_id = ctx.sink.add_mesh(data)
        record = GeometryRecord(geometry_id, path, reader, geometry.topo,
                                geometry.normals_computed, data.bounds(), reader.points_vary(),
                                geometry.double_sided)
        self.geometries[key] = record
        return record

    def _shading_arrays(self, data: MeshData, reader: GeometryReader, geometry: MeshGeometry,
                        programs: list, time: Usd.TimeCode, path: str) -> None:
        """The primvars the mesh's programs read, and for normal maps the `uvs` and
        `tangents` of the normal map's st primvar (docs/textures.md)."""
        ctx = self.context
        wanted: dict[str, int] = {}
        for program in programs:
            for name, width in program.primvars:
                wanted[name] = max(width, wanted.get(name, 0))
        normal_sts = list(dict.fromkeys((p.normal_st or "st") for p in programs if p.binds_normal))
        for name in normal_sts:
            wanted.setdefault(name, 2)
        primvars, warnings = export_primvars(reader, geometry, wanted, time, ctx.color)
        for warning in warnings:
            ctx.problem(warning, path)
        api = UsdGeom.PrimvarsAPI(reader.prim)
        for name in primvars:
            pv = api.GetPrimvar(name)
            if pv and pv.GetAttr().HasAuthoredValue():
                ctx.track(pv.GetAttr(), time)
                if pv.GetIndicesAttr().HasAuthoredValue():
                    ctx.track(pv.GetIndicesAttr(), time)
        data.primvars = primvars or None
        if not normal_sts:
            return
        if len(normal_sts) > 1:
            ctx.problem(f"the mesh's materials read normal maps through different st primvars "
                        f"({', '.join(normal_sts)}); tangents follow {normal_sts[0]}", path)
        st = primvars.get(normal_sts[0])
        if st is None or st.shape[2] < 2:
            ctx.problem(f"a material binds a normal map but the mesh has no 2-component "
                        f"primvar {normal_sts[0]!r}: no tangents; the normal map has no "
                        "frame to follow", path)
            return
        data.uvs = np.ascontiguousarray(st[:, :, :2], dtype=np.float32)
        corners = geometry.topo.corner_point
        data.tangents = corner_tangents(corners, np.asarray(geometry.points)[corners], data.uvs,
                                        geometry.normals)

    def _vertex_colors(self, geometry: MeshGeometry) -> np.ndarray:
        """Per-corner displayColor in the rendering space."""
        color = self.context.color
        source = color.source_space(geometry.color_attr) if geometry.color_attr \
            else "lin_rec709_scene"
        if geometry.colors is not None:
            return color.array_to_rendering(geometry.colors, source)
        constant = color.to_rendering(
            geometry.constant_color or DEFAULT_DISPLAY_COLOR,
            source if geometry.constant_color else "lin_rec709_scene")
        colors = np.broadcast_to(np.float32(constant), (len(geometry.topo.tri_face), 3, 3))
        return np.ascontiguousarray(colors, dtype=np.float32)

    # -- materials ----------------------------------------------------------------------

    def _material_id(self, resolved: mat.ResolvedMaterial) -> int:
        found = self._material_ids.get(resolved.key)
        if found is None:
            found = self.context.sink.add_material(resolved.desc, resolved.program, resolved.openpbr)
            self._material_ids[resolved.key] = found
            self.emissive = self.emissive or mat.is_emissive(resolved)
        return found

    def _resolve_material(self, target: Usd.Prim, mesh_path: str, geometry: MeshGeometry,
                          time: Usd.TimeCode) -> mat.ResolvedMaterial:
        """The material of a prim or subset, or the displayColor fallback."""
        ctx = self.context
        material = mat.bound_material(target, ctx.options.material_binding_purposes)
        if material:
            resolved = self._materials.read(material, time)
            if resolved is not None:
                for warning in resolved.warnings:
                    ctx.problem(warning, resolved.path)
                for attr in resolved.time_varying:
                    ctx.track(attr, time)
                return resolved
            ctx.problem(f"material {material.GetPath()}: "
                        f"{self._materials.last_warning or 'unsupported material'}", mesh_path)
        return self._fallback_material(geometry)

    def _fallback_material(self, geometry: MeshGeometry) -> mat.ResolvedMaterial:
        color = self.context.color
        source = color.source_space(geometry.color_attr) if geometry.color_attr else \
            "lin_rec709_scene"
        if geometry.colors is not None:  # varying displayColor: vertex colors
            return self._materials.display_color_material(None, geometry.opacity)
        constant = geometry.constant_color or DEFAULT_DISPLAY_COLOR
        key = (constant, source, geometry.opacity)
        found = self._fallbacks.get(key)
        if found is None:  # most prims share a few display colors: convert each once
            found = self._materials.display_color_material(
                color.to_rendering(constant, source), geometry.opacity)
            self._fallbacks[key] = found
        return found

    # -- frames -------------------------------------------------------------------------

    def time_varying(self) -> bool:
        return any(i.xform_varies for i in self.instances) or any(
            g.points_vary for g in self.geometries.values())

    def update(self, time: Usd.TimeCode, stats: UpdateStats) -> None:
        """Refit the meshes whose points vary, move the instances whose transform
        changed. A mesh whose points no longer fit its topology raises RebuildNeeded; one
        whose points are bad at this time keeps its previous shape (a frame problem)."""
        ctx = self.context
        for record in {id(g): g for g in self.geometries.values() if g.points_vary}.values():
            try:
                points, normals = record.reader.read_points(time, record.topo,
                                                            record.normals_computed)
            except TopologyChanged as error:
                raise RebuildNeeded(f"{record.path}: {error}") from error
            except PrimSkipped as error:
                ctx.frame_problem(f"{error}; its previous shape is kept", record.path,
                                  skipped=True)
                continue
            ctx.sink.set_mesh_points(record.geometry_id, points, normals)
            record.bounds = (points.min(axis=0), points.max(axis=0)) if len(points) else None
            stats.meshes_refit += 1
        for instance in self.instances:
            xform = ctx.moved(instance.prim, instance.xform) if instance.xform_varies else None
            if xform is not None:
                instance.xform = xform
                ctx.sink.set_instance_transform(instance.instance_id, xform)
                stats.instances_moved += 1

    # -- queries ------------------------------------------------------------------------

    def world_bounds(self) -> list[Bounds]:
        boxes = [transform_bounds(i.geometry.bounds, i.xform) for i in self.instances]
        return [b for b in boxes if b is not None]
