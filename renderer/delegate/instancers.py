"""The point-instancer adapter: UsdGeom.PointInstancer prims to instances of their
prototypes' meshes and lights.

Placements come from ComputeInstanceTransformsAtTime (positions, orientations, scales,
the prototype's own transform excluded), honouring `invisibleIds` and `inactiveIds`
(ComputeMaskAtTime); instancers nested inside prototypes are flattened, up to 8 deep.
All instances of one prototype mesh go to the core in one `add_instances` call; their
primId names the prototype prim and instanceId says which instance. A UsdLux light inside
a prototype becomes one core light per instance, at the instance's transform (lights.py,
`LightAdapter.place`), as an authored light would be.

Between frames: moved instances get `set_instance_transforms`, their lights `set_light`.
Another instance set (protoIndices or the mask) raises RebuildNeeded; an animated
prototype makes every frame a rebuild (SyncContext.always_rebuild).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from tessera.renderer._usd import Usd, UsdGeom
from tessera.renderer.delegate.bounds import Bounds
from tessera.renderer.delegate.lights import LightAdapter, LightReader, is_light
from tessera.renderer.delegate.mesh.adapter import GeometryRecord, MeshAdapter, reader_for
from tessera.renderer.delegate.sync import RebuildNeeded, SyncContext, UpdateStats
from tessera.renderer.delegate.volumes.adapter import is_volume

MAX_NESTING = 8


@dataclass
class Template:
    """A mesh or a light inside a prototype, relative to the prototype root's parent
    space: exactly one of `geometry` and `light` is set."""

    rel: np.ndarray
    path: str
    geometry: GeometryRecord | None = None
    light: LightReader | None = None


@dataclass
class InstancerGroup:
    """The core instances (or lights) of one prototype mesh (or light) placed by one
    instancer."""

    template: Template
    selection: np.ndarray  # instancer indices of the instances (visible, this prototype)
    instance_ids: list[int]  # core instance ids, or light ids for a light template


@dataclass
class InstancerRecord:
    prim: Usd.Prim
    groups: list[InstancerGroup]
    signature: tuple  # (protoIndices, mask) at populate time
    varies: bool

    @property
    def instance_ids(self) -> list[int]:
        """The core instances of meshes (not the lights)."""
        return [i for g in self.groups if g.template.geometry for i in g.instance_ids]


@dataclass
class Placements:
    matrices: np.ndarray  # float64 (N, 4, 4), instance to instancer space
    proto_indices: list[int]
    mask: list[bool]  # empty: all visible
    templates: list[list[Template]]  # per prototype


def _instance_transforms(pi: UsdGeom.PointInstancer, time: Usd.TimeCode) -> np.ndarray:
    matrices = pi.ComputeInstanceTransformsAtTime(
        time, time, UsdGeom.PointInstancer.ExcludeProtoXform, UsdGeom.PointInstancer.IgnoreMask)
    return np.asarray(matrices, dtype=np.float64).reshape(-1, 4, 4)


class InstancerAdapter:
    """Point instancers of one core scene (a PrimAdapter, renderer/delegate/sync.py)."""

    def __init__(self, context: SyncContext, meshes: MeshAdapter, lights: LightAdapter):
        self.context = context
        self.meshes = meshes
        self.lights = lights
        self.records: list[InstancerRecord] = []
        self._proto_templates: dict[str, list[Template]] = {}
        self._shared_ids: dict[str, int] = {}

    @staticmethod
    def accepts(prim: Usd.Prim) -> bool:
        return prim.IsA(UsdGeom.PointInstancer)

    # -- populate -----------------------------------------------------------------------

    def populate(self, prim: Usd.Prim, time: Usd.TimeCode) -> None:
        ctx = self.context
        placements = self._placements(prim, time, 0)
        varies = self._varies(prim)
        if placements is None:
            if varies:
                ctx.always_rebuild = True
            return
        world = ctx.world(prim)
        proto = np.asarray(placements.proto_indices, dtype=np.int64)
        mask = placements.mask
        visible = np.flatnonzero(np.asarray(mask, dtype=bool)) if mask else np.arange(len(proto))
        groups: list[InstancerGroup] = []
        for proto_index, proto_templates in enumerate(placements.templates):
            selection = visible[proto[visible] == proto_index]
            if not len(selection):
                continue
            placed = placements.matrices[selection]
            for template in proto_templates:
                # All instances of this prototype mesh (or light) at once:
                # rel @ instance @ world.
                xforms = template.rel @ placed @ world
                prim_id = self._shared_prim_id(template.path)
                if template.light is not None:
                    ids = self.lights.place(template.light, xforms, prim_id, time)
                else:
                    ids = ctx.sink.add_instances(template.geometry.geometry_id, xforms,
                                                 prim_id, selection,
                                                 template.geometry.double_sided)
                groups.append(InstancerGroup(template, selection, list(ids)))
        self.records.append(InstancerRecord(
            prim, groups, (proto.tobytes(), np.asarray(mask, dtype=bool).tobytes()), varies))

    def _shared_prim_id(self, path: str) -> int:
        found = self._shared_ids.get(path)
        if found is None:
            found = self._shared_ids[path] = self.context.prim_id(path)
        return found

    def _templates(self, root: Usd.Prim, time: Usd.TimeCode, depth: int) -> list[Template]:
        """Meshes under a prototype root, relative to the root's parent space."""
        ctx = self.context
        key = str(root.GetPath())
        if key in self._proto_templates:
            return self._proto_templates[key]
        templates: list[Template] = []
        if depth > MAX_NESTING:
            ctx.problem(f"point instancers nested more than {MAX_NESTING} deep; ignored", key,
                        skipped=True)
            return templates
        parent = root.GetParent()
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        iterator = iter(Usd.PrimRange(root, predicate))
        for prim in iterator:
            if not ctx.renderable(prim, time):
                iterator.PruneChildren()
                continue
            if UsdGeom.Xformable(prim) and UsdGeom.Xformable(prim).TransformMightBeTimeVarying():
                ctx.always_rebuild = True  # animated prototypes: rebuild per frame
            rel = np.array(ctx.xf.ComputeRelativeTransform(prim, parent)[0], dtype=np.float64)
            if prim.IsA(UsdGeom.PointInstancer):
                iterator.PruneChildren()
                inner = self._placements(prim, time, depth + 1)
                if inner is None:
                    continue
                for i, proto_index in enumerate(inner.proto_indices):
                    if inner.mask and not inner.mask[i]:
                        continue
                    for t in inner.templates[proto_index]:
                        templates.append(dataclasses.replace(
                            t, rel=t.rel @ inner.matrices[i] @ rel))
                if self._varies(prim):
                    ctx.always_rebuild = True
                continue
            reader = reader_for(prim, ctx.options.subdivision_level)
            if reader is not None and ctx.purpose_included(prim):
                record = self.meshes.geometry(prim, reader, time, str(prim.GetPath()))
                if record is not None:
                    if record.points_vary:
                        ctx.always_rebuild = True
                    templates.append(Template(rel, str(prim.GetPath()), geometry=record))
            elif is_light(prim):
                light = self.lights.reader(prim)
                if light is not None:
                    templates.append(Template(rel, str(prim.GetPath()), light=light))
            elif is_volume(prim):
                ctx.problem("volumes inside point-instancer prototypes are ignored",
                            str(prim.GetPath()))
        self._proto_templates[key] = templates
        return templates

    def _varies(self, prim: Usd.Prim) -> bool:
        pi = UsdGeom.PointInstancer(prim)
        attrs = [pi.GetPositionsAttr(), pi.GetOrientationsAttr(), pi.GetOrientationsfAttr(),
                 pi.GetScalesAttr(), pi.GetProtoIndicesAttr(), pi.GetInvisibleIdsAttr(),
                 pi.GetIdsAttr()]
        return any(a and a.ValueMightBeTimeVarying() for a in attrs) or \
            self.context.xform_varies(prim)

    def _placements(self, prim: Usd.Prim, time: Usd.TimeCode, depth: int) -> Placements | None:
        """Where the instancer puts which prototype; None if it places nothing (a bad
        instancer is reported)."""
        ctx = self.context
        pi = UsdGeom.PointInstancer(prim)
        path = str(prim.GetPath())
        protos = pi.GetPrototypesRel().GetForwardedTargets()
        indices = pi.GetProtoIndicesAttr().Get(time)
        if not protos or indices is None or len(indices) == 0:
            return None
        indices = [int(i) for i in indices]
        if min(indices) < 0 or max(indices) >= len(protos):
            ctx.problem(f"protoIndices reference prototype {max(indices)} but only "
                        f"{len(protos)} prototypes exist; instancer skipped", path, skipped=True)
            return None
        matrices = _instance_transforms(pi, time)
        if len(matrices) != len(indices):
            ctx.problem("positions/orientations/scales do not match protoIndices; instancer "
                        "skipped", path, skipped=True)
            return None
        mask = list(pi.ComputeMaskAtTime(time) or [])
        templates = []
        for target in protos:
            proto = ctx.stage.GetPrimAtPath(target)
            if not proto:
                ctx.problem(f"prototype {target} does not exist", path, skipped=True)
                templates.append([])
                continue
            templates.append(self._templates(proto, time, depth))
        return Placements(matrices, indices, mask, templates)

    # -- frames -------------------------------------------------------------------------

    def time_varying(self) -> bool:
        return any(r.varies for r in self.records)

    def update(self, time: Usd.TimeCode, stats: UpdateStats) -> None:
        """Move the instances of the instancers that vary; another instance set raises
        RebuildNeeded."""
        for record in self.records:
            if record.varies:
                stats.instances_moved += self._move(record, time)

    def _move(self, record: InstancerRecord, time: Usd.TimeCode) -> int:
        ctx = self.context
        pi = UsdGeom.PointInstancer(record.prim)
        path = record.prim.GetPath()
        indices = pi.GetProtoIndicesAttr().Get(time)
        proto = np.asarray(indices if indices is not None else [], dtype=np.int64)
        mask = np.asarray(pi.ComputeMaskAtTime(time) or [], dtype=bool)
        if (proto.tobytes(), mask.tobytes()) != record.signature:
            raise RebuildNeeded(f"{path}: the instance set changed")
        matrices = _instance_transforms(pi, time)
        if len(matrices) != len(proto):
            raise RebuildNeeded(f"{path}: the placements no longer match protoIndices")
        world = ctx.world(record.prim)
        moved = 0
        for group in record.groups:
            xforms = group.template.rel @ matrices[group.selection] @ world
            if group.template.light is not None:
                self.lights.move(group.instance_ids, xforms)  # counted as lights updated
            else:
                ctx.sink.set_instance_transforms(group.instance_ids, xforms)
                moved += len(group.instance_ids)
        return moved

    # -- queries ------------------------------------------------------------------------

    def world_bounds(self) -> list[Bounds]:
        boxes = []
        for record in self.records:
            bound = UsdGeom.Imageable(record.prim).ComputeWorldBound(
                self.context.time, UsdGeom.Tokens.default_, UsdGeom.Tokens.render)
            box = bound.ComputeAlignedRange()
            if not box.IsEmpty():
                boxes.append((np.array(box.GetMin()), np.array(box.GetMax())))
        return boxes
