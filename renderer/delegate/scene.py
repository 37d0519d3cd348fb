"""The stage walk: USD prims to a core scene, and what changes between frames.

`StageDelegate.populate(time)` walks the composed stage once: prims that are inactive,
invisible (`visibility`, inherited) or of a purpose not in the RenderSettings'
`includedPurposes` are pruned with their subtrees; meshes and gprims become geometry plus
an instance with their world transform (UsdGeom.XformCache: every xformOp kind and
`!resetXformStack!`); instanceable prims are walked through their instance proxies, and
the prototype's meshes are added to the core once and instanced (when their material
bindings agree); PointInstancers instance their prototypes' meshes with
ComputeInstanceTransformsAtTime, honouring `invisibleIds` and nested instancers;
UsdLux lights become core lights.

While walking, it records what might vary in time (ValueMightBeTimeVarying /
TransformMightBeTimeVarying). `update(time)` then touches only that: moved prims get
`set_instance_transform`, deforming meshes `set_mesh_points` (a BLAS refit), changing
lights `set_light`. Changes the core cannot take incrementally (topology, visibility,
materials, primvars, instance counts) rebuild the core scene, on the frames where the
values actually differ.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from renderer._usd import Usd, UsdGeom, UsdRender, UsdShade
from renderer.color import ColorManager
from renderer.delegate import materials as mat
from renderer.delegate.lights import UNSUPPORTED_LIGHTS, LightReader, is_light
from renderer.delegate.mesh import (
    GprimReader,
    MeshGeometry,
    MeshReader,
    PrimSkipped,
    Topology,
    build_mesh_data,
    reader_for,
)
from renderer.delegate.skel import SkelBindings, is_skel_root
from renderer.delegate.types import SceneSink
from renderer.delegate.volumes import VolumeAdapter, is_volume
from renderer.errors import PrimProblem

# Prim types with no renderable meaning yet: reported once per type.
UNSUPPORTED_GEOMETRY = ("BasisCurves", "NurbsCurves", "HermiteCurves", "Points",
                        "NurbsPatch", "TetMesh")
DEFAULT_DISPLAY_COLOR = (0.18, 0.18, 0.18)
_GEOMETRY_TYPES = {"Mesh", "Xform", "Scope", "Sphere", "Cube", "Cylinder", "Cone", "Capsule",
                   "Plane", "PointInstancer", ""}  # lin_rec709, when displayColor is not authored


@dataclass
class DelegateOptions:
    included_purposes: list[str] = field(default_factory=lambda: ["default", "render"])
    material_binding_purposes: list[str] = field(default_factory=lambda: ["full", ""])
    subdivision_level: int = 0  # tessera:subdivisionLevel: refine catmullClark meshes


@dataclass
class GeometryRecord:
    geometry_id: int
    path: str
    reader: MeshReader | GprimReader
    topo: Topology
    normals_computed: bool
    bounds: tuple[np.ndarray, np.ndarray] | None
    points_vary: bool
    double_sided: bool


@dataclass
class InstanceRecord:
    instance_id: int
    geometry: GeometryRecord
    prim: Usd.Prim
    xform: np.ndarray
    xform_varies: bool


@dataclass
class Template:
    """A mesh inside a prototype, relative to the prototype root's parent space."""

    geometry: GeometryRecord
    rel: np.ndarray
    path: str


@dataclass
class InstancerGroup:
    """The core instances of one prototype mesh placed by one instancer."""

    template: Template
    selection: np.ndarray  # instancer indices of the instances (visible, this prototype)
    instance_ids: list[int]


@dataclass
class InstancerRecord:
    prim: Usd.Prim
    groups: list[InstancerGroup]
    signature: tuple  # (protoIndices, mask) at populate time
    varies: bool

    @property
    def instance_ids(self) -> list[int]:
        return [i for g in self.groups for i in g.instance_ids]


@dataclass
class LightRecord:
    light_id: int
    reader: LightReader
    prim_id: int
    varies: bool


@dataclass
class UpdateStats:
    rebuilt: bool = False
    instances_moved: int = 0
    meshes_refit: int = 0
    lights_updated: int = 0
    volumes_moved: int = 0


def _matrix(m) -> np.ndarray:
    return np.array(m, dtype=np.float64)


def _same(a, b) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return np.array_equal(np.asarray(a), np.asarray(b))


def transform_bounds(bounds, xform: np.ndarray):
    if bounds is None:
        return None
    lo, hi = bounds
    corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    world = corners @ xform
    return world[:, :3].min(axis=0), world[:, :3].max(axis=0)


class StageDelegate:
    """Keeps one core scene in sync with a USD stage across frames."""

    def __init__(self, stage: Usd.Stage, file: str, color: ColorManager,
                 options: DelegateOptions, sink_factory: Callable[[], SceneSink]):
        self.stage = stage
        self.file = file
        self.color = color
        self.options = options
        self.sink_factory = sink_factory
        self.sink: SceneSink | None = None
        self.time: Usd.TimeCode | None = None
        self._reset()

    # -- state --------------------------------------------------------------------------

    def _reset(self) -> None:
        self.problems: list[PrimProblem] = []
        self.frame_problems: list[PrimProblem] = []  # problems of the last update only
        self.prim_paths: list[str] = [""]  # primId 0: no prim (background)
        self.cameras: list[Usd.Prim] = []
        self.instances: list[InstanceRecord] = []
        self.instancers: list[InstancerRecord] = []
        self.lights: list[LightRecord] = []
        self.geometries: dict[tuple, GeometryRecord] = {}
        self._material_ids: dict[str, int] = {}
        self._materials = mat.MaterialReader(self.color, self.file)
        self._fallbacks: dict[tuple, mat.ResolvedMaterial] = {}
        self._skel = SkelBindings()
        self._structure: list[tuple[Usd.Attribute, object]] = []
        self._structure_seen: set[str] = set()
        self._xform_vary_memo: dict[str, bool] = {}
        self._proto_templates: dict[str, list[Template]] = {}
        self._shared_ids: dict[str, int] = {}
        self._native_instance_index: dict[str, dict[str, int]] = {}
        self._unsupported: Counter[str] = Counter()
        self._always_rebuild = False
        self._warned: set[tuple[str, str]] = set()
        self._volumes = VolumeAdapter(self.stage, self.color, self._problem,
                                      self.options.material_binding_purposes)

    def _problem(self, message: str, prim: str | None, skipped: bool = False) -> None:
        key = (message, prim or "")
        if key in self._warned:
            return
        self._warned.add(key)
        self.problems.append(PrimProblem(message, self.file, prim, skipped))

    def _track(self, attr: Usd.Attribute | None, time: Usd.TimeCode) -> None:
        """Remember a structural attribute that may vary, with its value now."""
        if not attr or not attr.IsValid() or not attr.ValueMightBeTimeVarying():
            return
        key = str(attr.GetPath())
        if key in self._structure_seen:
            return
        self._structure_seen.add(key)
        self._structure.append((attr, attr.Get(time)))

    # -- populate -----------------------------------------------------------------------

    def populate(self, time: Usd.TimeCode) -> SceneSink:
        """Build a new core scene of the stage at `time` (committed by the caller after
        the camera is set)."""
        self._reset()
        self.time = time
        self.sink = self.sink_factory()
        self._xf = UsdGeom.XformCache(time)
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        iterator = iter(Usd.PrimRange(self.stage.GetPseudoRoot(), predicate))
        for prim in iterator:
            if prim.IsPseudoRoot():
                continue
            if not self._renderable(prim, time):
                iterator.PruneChildren()
                continue
            if is_skel_root(prim):  # resolve skinning, then walk its children as usual
                for message in self._skel.populate(prim):
                    self._problem(message, str(prim.GetPath()))
            if prim.IsA(UsdGeom.PointInstancer):
                if self._purpose_included(prim):
                    self._add_instancer(prim, time)
                iterator.PruneChildren()
                continue
            if is_volume(prim):
                if self._purpose_included(prim):
                    path = str(prim.GetPath())
                    self._volumes.add(self.sink, prim, time,
                                      _matrix(self._xf.GetLocalToWorldTransform(prim)),
                                      self._prim_id(path), self._xform_varies(prim))
                continue
            reader = reader_for(prim, self.options.subdivision_level)
            if reader is not None:
                if self._purpose_included(prim):
                    self._add_prim_instance(prim, reader, time)
                continue
            if is_light(prim):
                self._add_light(prim, time)
                continue
            if prim.IsA(UsdGeom.Camera):
                self.cameras.append(prim)
                continue
            type_name = str(prim.GetTypeName())
            if type_name in UNSUPPORTED_GEOMETRY or type_name in UNSUPPORTED_LIGHTS:
                self._unsupported[type_name] += 1
        for type_name, count in sorted(self._unsupported.items()):
            self._problem(f"{count} {type_name} prim(s) ignored: {type_name} is not supported "
                          "yet (docs/usd-support.md)", None)
        if not self.instances and not any(i.instance_ids for i in self.instancers) and \
                not self._volumes.records:
            self._problem("the stage has no renderable geometry; rendering lights and "
                          "background only", None)
        return self.sink

    def _renderable(self, prim: Usd.Prim, time: Usd.TimeCode) -> bool:
        """False for subtrees that never render: shading networks, render settings,
        invisible prims, excluded purposes. Records time-varying visibility."""
        type_name = prim.GetTypeName()
        if type_name in _GEOMETRY_TYPES:
            pass  # the common case, without the IsA lookups below
        elif prim.IsA(UsdShade.Material) or prim.IsA(UsdShade.NodeGraph) or \
                prim.IsA(UsdShade.Shader) or prim.IsA(UsdRender.SettingsBase) or \
                prim.IsA(UsdRender.Var) or type_name == "RenderPass":
            return False
        imageable = UsdGeom.Imageable(prim)
        if not imageable:
            return True
        visibility = imageable.GetVisibilityAttr()
        self._track(visibility, time)
        if visibility.Get(time) == UsdGeom.Tokens.invisible:
            return False
        purpose_attr = imageable.GetPurposeAttr()
        if purpose_attr.HasAuthoredValue():
            # Purpose does not prune: a descendant's own authored purpose overrides the
            # inherited one (UsdGeomImageable.ComputePurpose), so leaves decide.
            self._track(purpose_attr, time)
        return True

    def _purpose_included(self, prim: Usd.Prim) -> bool:
        return UsdGeom.Imageable(prim).ComputePurpose() in self.options.included_purposes

    def _xform_varies(self, prim: Usd.Prim) -> bool:
        if not prim or prim.IsPseudoRoot():
            return False
        key = str(prim.GetPath())
        memo = self._xform_vary_memo.get(key)
        if memo is not None:
            return memo
        xformable = UsdGeom.Xformable(prim)
        varies = False
        resets = False
        if xformable:
            varies = xformable.TransformMightBeTimeVarying()
            resets = xformable.GetResetXformStack()
        if not varies and not resets:
            varies = self._xform_varies(prim.GetParent())
        self._xform_vary_memo[key] = varies
        return varies

    def _prim_id(self, path: str) -> int:
        self.prim_paths.append(path)
        return len(self.prim_paths) - 1

    # -- materials ----------------------------------------------------------------------

    def _material_id(self, resolved: mat.ResolvedMaterial) -> int:
        found = self._material_ids.get(resolved.key)
        if found is None:
            found = self.sink.add_material(resolved.desc)
            self._material_ids[resolved.key] = found
        return found

    def _resolve_material(self, target: Usd.Prim, mesh_path: str, geometry: MeshGeometry,
                          time: Usd.TimeCode) -> mat.ResolvedMaterial:
        """The material of a prim or subset, or the displayColor fallback."""
        material = mat.bound_material(target, self.options.material_binding_purposes)
        if material:
            resolved = self._materials.read(material, time)
            if resolved is not None:
                for warning in resolved.warnings:
                    self._problem(warning, resolved.path)
                for attr in resolved.time_varying:
                    self._track(attr, time)
                return resolved
            self._problem(f"material {material.GetPath()}: "
                          f"{self._materials.last_warning or 'unsupported material'}", mesh_path)
        return self._fallback_material(geometry)

    def _fallback_material(self, geometry: MeshGeometry) -> mat.ResolvedMaterial:
        source = self.color.source_space(geometry.color_attr) if geometry.color_attr else \
            "lin_rec709_scene"
        if geometry.colors is not None:  # varying displayColor: vertex colors
            return self._materials.display_color_material(None, geometry.opacity)
        constant = geometry.constant_color or DEFAULT_DISPLAY_COLOR
        key = (constant, source, geometry.opacity)
        found = self._fallbacks.get(key)
        if found is None:  # most prims share a few display colors: convert each once
            found = self._materials.display_color_material(
                self.color.to_rendering(constant, source), geometry.opacity)
            self._fallbacks[key] = found
        return found

    # -- geometry -----------------------------------------------------------------------

    def _geometry(self, prim: Usd.Prim, reader: MeshReader | GprimReader,
                  time: Usd.TimeCode, share_key: str | None) -> GeometryRecord | None:
        """The core geometry of a mesh prim (shared between instances of one prototype
        when their materials agree); None if the prim is skipped."""
        path = str(prim.GetPath())
        try:
            geometry = reader.read(time)
        except PrimSkipped as error:
            self._problem(f"{error}; prim skipped", path, skipped=True)
            return None
        for warning in geometry.warnings:
            self._problem(warning, path)
        for attr in reader.structure_attrs():
            self._track(attr, time)
        if len(geometry.topo.tri_face) == 0:
            self._problem("the mesh has no faces to render; ignored", path)
            return None
        tri_face, face_count = geometry.material_faces  # authored faces (subdivision-safe)
        face_material = np.zeros(face_count, dtype=np.int64)
        resolved = [self._resolve_material(prim, path, geometry, time)]
        for subset in mat.material_subsets(prim):
            indices = subset.GetIndicesAttr().Get(time)
            if indices is None:
                continue
            indices = np.asarray(indices, dtype=np.int64)
            if len(indices) and (indices.min() < 0 or indices.max() >= face_count):
                self._problem("GeomSubset indices out of range; subset ignored",
                              str(subset.GetPath()))
                continue
            resolved.append(self._resolve_material(subset.GetPrim(), path, geometry, time))
            face_material[indices] = len(resolved) - 1
            self._track(subset.GetIndicesAttr(), time)
        ids = [self._material_id(r) for r in resolved]
        key = (share_key or path, tuple(ids))
        record = self.geometries.get(key)
        if record is not None:
            return record
        colors = None
        if any(r.desc.use_vertex_color for r in resolved):
            source = self.color.source_space(geometry.color_attr) if geometry.color_attr \
                else "lin_rec709_scene"
            if geometry.colors is not None:
                colors = self.color.array_to_rendering(geometry.colors, source)
            else:
                constant = self.color.to_rendering(
                    geometry.constant_color or DEFAULT_DISPLAY_COLOR,
                    source if geometry.constant_color else "lin_rec709_scene")
                colors = np.broadcast_to(np.float32(constant), (len(geometry.topo.tri_face), 3, 3))
                colors = np.ascontiguousarray(colors, dtype=np.float32)
        material_ids = np.asarray(ids, dtype=np.uint32)[face_material[tri_face]]
        data = build_mesh_data(geometry, material_ids, colors)
        geometry_id = self.sink.add_mesh(data)
        record = GeometryRecord(geometry_id, path, reader, geometry.topo,
                                geometry.normals_computed, data.bounds(), reader.points_vary(),
                                geometry.double_sided)
        self.geometries[key] = record
        return record

    def _add_prim_instance(self, prim: Usd.Prim, reader, time: Usd.TimeCode) -> None:
        share_key = None
        instance_id = 0
        skinned = self._skel.get(prim) if isinstance(reader, MeshReader) else None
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
        record = self._geometry(prim, reader, time, share_key)
        if record is None:
            return
        xform = _matrix(self._xf.GetLocalToWorldTransform(placed))
        instance = self.sink.add_instance(record.geometry_id, xform, self._prim_id(str(prim.GetPath())),
                                          instance_id, record.double_sided, False)
        self.instances.append(InstanceRecord(instance, record, placed, xform,
                                             self._xform_varies(placed)))

    # -- point instancers ---------------------------------------------------------------

    def _templates(self, root: Usd.Prim, time: Usd.TimeCode, depth: int = 0) -> list[Template]:
        """Meshes under a prototype root, relative to the root's parent space."""
        key = str(root.GetPath())
        if key in self._proto_templates:
            return self._proto_templates[key]
        templates: list[Template] = []
        if depth > 8:
            self._problem("point instancers nested more than 8 deep; ignored", key, skipped=True)
            return templates
        parent = root.GetParent()
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        iterator = iter(Usd.PrimRange(root, predicate))
        for prim in iterator:
            if not self._renderable(prim, time):
                iterator.PruneChildren()
                continue
            if UsdGeom.Xformable(prim) and UsdGeom.Xformable(prim).TransformMightBeTimeVarying():
                self._always_rebuild = True  # animated prototypes: rebuild per frame
            rel, _ = self._xf.ComputeRelativeTransform(prim, parent)
            rel = _matrix(rel)
            if prim.IsA(UsdGeom.PointInstancer):
                iterator.PruneChildren()
                inner = self._instancer_placements(prim, time, depth + 1)
                if inner is None:
                    continue
                matrices, indices, mask, inner_templates = inner
                inner_rel, _ = self._xf.ComputeRelativeTransform(prim, parent)
                inner_rel = _matrix(inner_rel)
                for i, proto_index in enumerate(indices):
                    if mask and not mask[i]:
                        continue
                    for t in inner_templates[proto_index]:
                        templates.append(Template(t.geometry, t.rel @ matrices[i] @ inner_rel,
                                                  t.path))
                if self._instancer_varies(prim):
                    self._always_rebuild = True
                continue
            reader = reader_for(prim, self.options.subdivision_level)
            if reader is not None and self._purpose_included(prim):
                record = self._geometry(prim, reader, time, str(prim.GetPath()))
                if record is not None:
                    if record.points_vary:
                        self._always_rebuild = True
                    templates.append(Template(record, rel, str(prim.GetPath())))
            elif is_light(prim):
                self._problem("lights inside point-instancer prototypes are ignored",
                              str(prim.GetPath()))
            elif is_volume(prim):
                self._problem("volumes inside point-instancer prototypes are ignored",
                              str(prim.GetPath()))
        self._proto_templates[key] = templates
        return templates

    def _instancer_varies(self, prim: Usd.Prim) -> bool:
        pi = UsdGeom.PointInstancer(prim)
        attrs = [pi.GetPositionsAttr(), pi.GetOrientationsAttr(), pi.GetOrientationsfAttr()
                 if hasattr(pi, "GetOrientationsfAttr") else None, pi.GetScalesAttr(),
                 pi.GetProtoIndicesAttr(), pi.GetInvisibleIdsAttr(), pi.GetIdsAttr()]
        return any(a and a.ValueMightBeTimeVarying() for a in attrs) or self._xform_varies(prim)

    def _instancer_placements(self, prim: Usd.Prim, time: Usd.TimeCode, depth: int):
        """(instance matrices, protoIndices, mask, templates per prototype) or None."""
        pi = UsdGeom.PointInstancer(prim)
        path = str(prim.GetPath())
        protos = pi.GetPrototypesRel().GetForwardedTargets()
        indices = pi.GetProtoIndicesAttr().Get(time)
        if not protos or indices is None or len(indices) == 0:
            return None
        indices = [int(i) for i in indices]
        if min(indices) < 0 or max(indices) >= len(protos):
            self._problem(f"protoIndices reference prototype {max(indices)} but only "
                          f"{len(protos)} prototypes exist; instancer skipped", path, skipped=True)
            return None
        matrices = pi.ComputeInstanceTransformsAtTime(
            time, time, UsdGeom.PointInstancer.ExcludeProtoXform,
            UsdGeom.PointInstancer.IgnoreMask)
        if len(matrices) != len(indices):
            self._problem("positions/orientations/scales do not match protoIndices; instancer "
                          "skipped", path, skipped=True)
            return None
        mask = list(pi.ComputeMaskAtTime(time) or [])
        templates = []
        for target in protos:
            proto = self.stage.GetPrimAtPath(target)
            if not proto:
                self._problem(f"prototype {target} does not exist", path, skipped=True)
                templates.append([])
                continue
            templates.append(self._templates(proto, time, depth))
        return np.asarray(matrices, dtype=np.float64).reshape(-1, 4, 4), indices, mask, templates

    def _add_instancer(self, prim: Usd.Prim, time: Usd.TimeCode) -> None:
        placements = self._instancer_placements(prim, time, 0)
        varies = self._instancer_varies(prim)
        if placements is None:
            if varies:
                self._always_rebuild = True
            return
        matrices, indices, mask, templates = placements
        world = _matrix(self._xf.GetLocalToWorldTransform(prim))
        proto = np.asarray(indices, dtype=np.int64)
        visible = np.flatnonzero(np.asarray(mask, dtype=bool)) if mask else np.arange(len(proto))
        groups: list[InstancerGroup] = []
        for proto_index, proto_templates in enumerate(templates):
            selection = visible[proto[visible] == proto_index]
            if not len(selection):
                continue
            placed = matrices[selection]
            for template in proto_templates:
                # All instances of this prototype mesh at once: rel @ instance @ world.
                xforms = template.rel @ placed @ world
                # primId names the prototype prim; instanceId says which instance.
                prim_id = self._shared_prim_id(template.path)
                ids = self._add_instances(template.geometry, xforms, prim_id, selection)
                groups.append(InstancerGroup(template, selection, ids))
        self.instancers.append(InstancerRecord(
            prim, groups, (proto.tobytes(), np.asarray(mask, dtype=bool).tobytes()), varies))

    def _shared_prim_id(self, path: str) -> int:
        found = self._shared_ids.get(path)
        if found is None:
            found = self._shared_ids[path] = self._prim_id(path)
        return found

    def _add_instances(self, geometry: GeometryRecord, xforms: np.ndarray, prim_id: int,
                       instance_ids: np.ndarray) -> list[int]:
        batch = getattr(self.sink, "add_instances", None)
        if batch is not None:
            return list(batch(geometry.geometry_id, xforms, prim_id, instance_ids,
                              geometry.double_sided))
        return [self.sink.add_instance(geometry.geometry_id, xform, prim_id, int(i),
                                       geometry.double_sided, False)
                for xform, i in zip(xforms, instance_ids)]

    def _update_instancer(self, record: InstancerRecord, time: Usd.TimeCode) -> int | None:
        """Move an instancer's instances; None when the instance set changed."""
        pi = UsdGeom.PointInstancer(record.prim)
        indices = pi.GetProtoIndicesAttr().Get(time)
        proto = np.asarray(indices if indices is not None else [], dtype=np.int64)
        mask = np.asarray(pi.ComputeMaskAtTime(time) or [], dtype=bool)
        if (proto.tobytes(), mask.tobytes()) != record.signature:
            return None
        matrices = pi.ComputeInstanceTransformsAtTime(
            time, time, UsdGeom.PointInstancer.ExcludeProtoXform,
            UsdGeom.PointInstancer.IgnoreMask)
        if len(matrices) != len(proto):
            return None
        matrices = np.asarray(matrices, dtype=np.float64).reshape(-1, 4, 4)
        world = _matrix(self._xf.GetLocalToWorldTransform(record.prim))
        moved = 0
        for group in record.groups:
            xforms = group.template.rel @ matrices[group.selection] @ world
            batch = getattr(self.sink, "set_instance_transforms", None)
            if batch is not None:
                batch(group.instance_ids, xforms)
            else:
                for instance, xform in zip(group.instance_ids, xforms):
                    self.sink.set_instance_transform(instance, xform)
            moved += len(group.instance_ids)
        return moved

    # -- lights -------------------------------------------------------------------------

    def _add_light(self, prim: Usd.Prim, time: Usd.TimeCode) -> None:
        reader = LightReader(prim, self.color)
        path = str(prim.GetPath())
        if reader.kind is None:
            self._unsupported[str(prim.GetTypeName()) or "LightAPI prim"] += 1
            return
        prim_id = self._prim_id(path)
        reading = reader.read(time, _matrix(self._xf.GetLocalToWorldTransform(prim)), prim_id)
        for warning in reading.warnings:
            self._problem(warning, path)
        light_id = self.sink.add_light(reading.desc)
        self.lights.append(LightRecord(light_id, reader, prim_id,
                                       reader.time_varying() or self._xform_varies(prim)))

    # -- frames -------------------------------------------------------------------------

    def time_varying(self) -> bool:
        """Whether anything the core holds can change with time."""
        return bool(self._always_rebuild or self._structure
                    or any(i.xform_varies for i in self.instances)
                    or any(g.points_vary for g in self.geometries.values())
                    or any(i.varies for i in self.instancers)
                    or any(light.varies for light in self.lights)
                    or self._volumes.time_varying())

    def update(self, time: Usd.TimeCode) -> UpdateStats:
        """Bring the core scene to `time`, touching only what varies."""
        if self.sink is None:
            self.populate(time)
            return UpdateStats(rebuilt=True)
        if self.time == time:
            return UpdateStats()
        self.frame_problems = []
        structure_changed = self._always_rebuild or any(
            not _same(attr.Get(time), value) for attr, value in self._structure)
        if structure_changed or self._volumes.needs_rebuild(time):
            self.populate(time)
            return UpdateStats(rebuilt=True)
        self.time = time
        self._xf = UsdGeom.XformCache(time)
        stats = UpdateStats()
        for record in {id(g): g for g in self.geometries.values() if g.points_vary}.values():
            try:
                points, normals = record.reader.read_points(time, record.topo,
                                                            record.normals_computed)
            except PrimSkipped as error:
                if "changes over time" in str(error):
                    self.populate(time)
                    return UpdateStats(rebuilt=True)
                # Reported for this frame only (frame_problems), not for the whole session.
                self.frame_problems.append(PrimProblem(
                    f"frame {time.GetValue():g}: {error}; its previous shape is kept",
                    self.file, record.path, skipped=True))
                continue
            self.sink.set_mesh_points(record.geometry_id, points, normals)
            record.bounds = (points.min(axis=0), points.max(axis=0)) if len(points) else None
            stats.meshes_refit += 1
        for instance in self.instances:
            if not instance.xform_varies:
                continue
            xform = _matrix(self._xf.GetLocalToWorldTransform(instance.prim))
            if not np.array_equal(xform, instance.xform):
                instance.xform = xform
                self.sink.set_instance_transform(instance.instance_id, xform)
                stats.instances_moved += 1
        for record in self.instancers:
            if not record.varies:
                continue
            moved = self._update_instancer(record, time)
            if moved is None:
                self.populate(time)
                return UpdateStats(rebuilt=True)
            stats.instances_moved += moved
        for light in self.lights:
            if not light.varies:
                continue
            reading = light.reader.read(
                time, _matrix(self._xf.GetLocalToWorldTransform(light.reader.prim)), light.prim_id)
            self.sink.set_light(light.light_id, reading.desc)
            stats.lights_updated += 1
        stats.volumes_moved = self._volumes.update(
            self.sink, self._xf,
            lambda message, prim, skipped=False: self.frame_problems.append(
                PrimProblem(f"frame {time.GetValue():g}: {message}", self.file, prim, skipped)))
        return stats

    # -- queries ------------------------------------------------------------------------

    def world_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        boxes = [transform_bounds(i.geometry.bounds, i.xform) for i in self.instances]
        boxes = [b for b in boxes if b is not None]
        extra = self._instancer_bounds()
        boxes.extend(extra)
        boxes.extend(self._volumes.world_bounds())
        if not boxes:
            return None
        return (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))

    def _instancer_bounds(self):
        boxes = []
        for record in self.instancers:
            bound = UsdGeom.Imageable(record.prim).ComputeWorldBound(
                self.time, UsdGeom.Tokens.default_, UsdGeom.Tokens.render)
            box = bound.ComputeAlignedRange()
            if not box.IsEmpty():
                boxes.append((np.array(box.GetMin()), np.array(box.GetMax())))
        return boxes

