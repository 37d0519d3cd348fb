"""The stage walk: USD prims to a core scene through the prim adapters, and frames.

`StageDelegate.populate(time)` walks the composed stage once: prims that are inactive,
invisible (`visibility`, inherited) or of a purpose not in the RenderSettings'
`includedPurposes` are pruned with their subtrees; instanceable prims are walked through
their instance proxies; every other prim goes to the adapter of its family: meshes and
gprims (mesh/adapter.py), point instancers (instancers.py, which walk their prototypes
themselves), UsdLux lights (lights.py) and UsdVol volumes (volumes/adapter.py). SkelRoots
resolve their skinning (skel.py) before their meshes are walked.

`update(time)` rebuilds the scene when a structural attribute recorded during the walk
(visibility, topology, materials, primvars: SyncContext.track) differs at `time`, or an
adapter says it must; otherwise each adapter brings only what varies to `time`.
"""

from __future__ import annotations

from collections.abc import Callable

from tessera.renderer._usd import Usd
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.bounds import Bounds, union
from tessera.renderer.delegate.instancers import InstancerAdapter
from tessera.renderer.delegate.lights import UNSUPPORTED_LIGHTS, LightAdapter
from tessera.renderer.delegate.mesh.adapter import MeshAdapter
from tessera.renderer.delegate.sink import SceneSink
from tessera.renderer.delegate.skel import SkelBindings, is_skel_root
from tessera.renderer.delegate.sync import (
    DelegateOptions,
    PrimAdapter,
    RebuildNeeded,
    SyncContext,
    UpdateStats,
)
from tessera.renderer.delegate.volumes.adapter import VolumeAdapter
from tessera.renderer.errors import PrimProblem

# Prim types with no renderable meaning yet: reported once per type.
UNSUPPORTED_GEOMETRY = ("BasisCurves", "NurbsCurves", "HermiteCurves", "Points",
                        "NurbsPatch", "TetMesh")


class StageDelegate:
    """Keeps one core scene in sync with a USD stage across frames."""

    def __init__(self, stage: Usd.Stage, file: str, color: ColorManager,
                 options: DelegateOptions, sink_factory: Callable[[], SceneSink]):
        self.stage = stage
        self.file = file
        self.color = color
        self.options = options
        self.sink_factory = sink_factory
        self._context: SyncContext | None = None

    @property
    def sink(self) -> SceneSink | None:
        return self._context.sink if self._context else None

    @property
    def problems(self) -> list[PrimProblem]:
        """Problems of the scene as built (reported once per session)."""
        return self._context.problems if self._context else []

    @property
    def frame_problems(self) -> list[PrimProblem]:
        """Problems met by the last update only."""
        return self._context.frame_problems if self._context else []

    @property
    def prim_paths(self) -> list[str]:
        """The prim path of each primId (0: no prim)."""
        return self._context.prim_paths if self._context else [""]

    def close(self) -> None:
        """Drop the core scene (the next update builds a new one)."""
        self._context = None

    # -- populate -----------------------------------------------------------------------

    def populate(self, time: Usd.TimeCode) -> SceneSink:
        """Build a new core scene of the stage at `time` (committed by the caller after
        the camera is set)."""
        ctx = self._context = SyncContext(self.stage, self.file, self.color, self.options,
                                          self.sink_factory(), time)
        skel = SkelBindings()
        self._meshes = MeshAdapter(ctx, skel)
        self._lights = LightAdapter(ctx)
        self._instancers = InstancerAdapter(ctx, self._meshes, self._lights)
        self._volumes = VolumeAdapter(ctx)
        # In the order their updates run: meshes before the instances placed on them,
        # instancers before the lights they move.
        self._adapters: list[PrimAdapter] = [self._meshes, self._instancers, self._lights,
                                             self._volumes]
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        iterator = iter(Usd.PrimRange(self.stage.GetPseudoRoot(), predicate))
        for prim in iterator:
            if prim.IsPseudoRoot():
                continue
            if not ctx.renderable(prim, time):
                iterator.PruneChildren()
                continue
            if is_skel_root(prim):  # resolve skinning, then walk its children as usual
                for message in skel.populate(prim):
                    ctx.problem(message, str(prim.GetPath()))
            if InstancerAdapter.accepts(prim):
                if ctx.purpose_included(prim):
                    self._instancers.populate(prim, time)
                iterator.PruneChildren()
                continue
            geometric = next((a for a in (self._volumes, self._meshes) if a.accepts(prim)), None)
            if geometric is not None:
                if ctx.purpose_included(prim):
                    geometric.populate(prim, time)
                continue
            if LightAdapter.accepts(prim):
                self._lights.populate(prim, time)
                continue
            type_name = str(prim.GetTypeName())
            if type_name in UNSUPPORTED_GEOMETRY or type_name in UNSUPPORTED_LIGHTS:
                ctx.unsupported[type_name] += 1
        for type_name, count in sorted(ctx.unsupported.items()):
            ctx.problem(f"{count} {type_name} prim(s) ignored: {type_name} is not supported "
                        "yet (docs/usd-support.md)", None)
        if not (self._lights.records or self._meshes.emissive
                or any(v.emits for v in self._volumes.records)):
            if self.options.default_lights:
                self._lights.add_default_rig()
                ctx.problem("the stage has no light; it is lit by the default light rig "
                            "(default lights are on; docs/lights.md)", None)
            else:
                ctx.problem("the stage has no light (no UsdLux light, emissive material or "
                            "emissive volume): it renders black; add lights, or render with "
                            "the default light rig (tessera render --default-lights, "
                            "docs/lights.md)", None)
        if not self._meshes.instances and not any(
                r.instance_ids for r in self._instancers.records) and not self._volumes.records:
            ctx.problem("the stage has no renderable geometry; rendering lights and "
                        "background only", None)
        return ctx.sink

    # -- frames -------------------------------------------------------------------------

    def time_varying(self) -> bool:
        """Whether anything the core holds can change with time."""
        ctx = self._context
        return ctx is not None and (ctx.has_structure() or any(
            adapter.time_varying() for adapter in self._adapters))

    def update(self, time: Usd.TimeCode) -> UpdateStats:
        """Bring the core scene to `time`, touching only what varies."""
        ctx = self._context
        if ctx is None:
            self.populate(time)
            return UpdateStats(rebuilt=True)
        if ctx.time == time:
            return UpdateStats()
        if ctx.structure_changed(time) or self._volumes.needs_rebuild(time):
            self.populate(time)
            return UpdateStats(rebuilt=True)
        ctx.set_time(time)
        stats = UpdateStats()
        try:
            for adapter in self._adapters:
                adapter.update(time, stats)
        except RebuildNeeded:
            self.populate(time)
            return UpdateStats(rebuilt=True)
        return stats

    # -- queries ------------------------------------------------------------------------

    def world_bounds(self) -> Bounds | None:
        if self._context is None:
            return None
        return union(self._meshes.world_bounds() + self._instancers.world_bounds()
                     + self._volumes.world_bounds())
