"""What the adapters of one core scene share, and the interface each adapter has.

A `SyncContext` lives from one `StageDelegate.populate` to the next: the sink, the
transform cache of the current time, the primId table, the problems met, and the
structural attributes that would need a rebuild if their value changed.

Each prim-family adapter (mesh/adapter.py, instancers.py, lights.py, volumes/adapter.py)
has the same small interface, as a Hydra prim adapter does (Populate, TrackVariability,
UpdateForTime): `accepts(prim)` says whether a prim is of its family, `populate(prim,
time)` adds one prim to the sink, `time_varying()` says whether anything it added can
change with time, and `update(time, stats)` brings what varies to `time`, touching
nothing else. A change the core cannot take in place raises
`RebuildNeeded`; the stage delegate then rebuilds the scene on that frame.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from tessera.renderer._usd import Usd, UsdGeom, UsdRender, UsdShade
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.sink import SceneSink
from tessera.renderer.errors import PrimProblem

# Prim types whose subtrees are walked without the IsA lookups of `renderable`.
_GEOMETRY_TYPES = {"Mesh", "Xform", "Scope", "Sphere", "Cube", "Cylinder", "Cone", "Capsule",
                   "Plane", "PointInstancer", ""}

# How adapters report a problem: (message, prim path or None, whether the prim is skipped).
Report = Callable[[str, str | None, bool], None]


@dataclass
class DelegateOptions:
    included_purposes: list[str] = field(default_factory=lambda: ["default", "render"])
    material_binding_purposes: list[str] = field(default_factory=lambda: ["full", ""])
    subdivision_level: int = 0  # tessera:subdivisionLevel: refine catmullClark meshes
    # Light a stage that has no light with the default rig (lights.default_light_rig).
    default_lights: bool = False


@dataclass
class UpdateStats:
    rebuilt: bool = False
    instances_moved: int = 0
    meshes_refit: int = 0
    lights_updated: int = 0
    volumes_moved: int = 0


class RebuildNeeded(Exception):
    """An adapter met a change the core cannot take in place (an instancer's instance
    set, a mesh's point count): the scene is rebuilt at that time."""


class PrimAdapter(Protocol):
    @staticmethod
    def accepts(prim: Usd.Prim) -> bool: ...
    def populate(self, prim: Usd.Prim, time: Usd.TimeCode) -> None: ...
    def time_varying(self) -> bool: ...
    def update(self, time: Usd.TimeCode, stats: UpdateStats) -> None: ...


def _same(a: object, b: object) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # arrays compare element-wise
        return np.array_equal(np.asarray(a), np.asarray(b))


class SyncContext:
    """The state of one core scene that every adapter reads and adds to."""

    def __init__(self, stage: Usd.Stage, file: str, color: ColorManager,
                 options: DelegateOptions, sink: SceneSink, time: Usd.TimeCode):
        self.stage = stage
        self.file = file
        self.color = color
        self.options = options
        self.sink = sink
        self.time = time
        self.xf = UsdGeom.XformCache(time)
        self.problems: list[PrimProblem] = []
        self.frame_problems: list[PrimProblem] = []  # problems of the last update only
        self.prim_paths: list[str] = [""]  # primId 0: no prim (background)
        # Set by an adapter whose data changes in ways it cannot follow (an animated
        # prototype of a point instancer): every new time rebuilds the scene.
        self.always_rebuild = False
        # Prims of types not rendered yet, by type: reported once per type after the walk.
        self.unsupported: Counter[str] = Counter()
        self._structure: list[tuple[Usd.Attribute, object]] = []
        self._structure_seen: set[str] = set()
        self._xform_vary_memo: dict[str, bool] = {}
        self._warned: set[tuple[str, str]] = set()

    # -- time -----------------------------------------------------------------------------

    def set_time(self, time: Usd.TimeCode) -> None:
        self.time = time
        self.xf = UsdGeom.XformCache(time)
        self.frame_problems = []

    def world(self, prim: Usd.Prim) -> np.ndarray:
        """The prim's local-to-world matrix at the current time, float64 (4, 4)."""
        return np.array(self.xf.GetLocalToWorldTransform(prim), dtype=np.float64)

    def moved(self, prim: Usd.Prim, held: np.ndarray) -> np.ndarray | None:
        """The prim's world matrix now if it differs from the `held` one, else None."""
        xform = self.world(prim)
        return None if np.array_equal(xform, held) else xform

    # -- problems -------------------------------------------------------------------------

    def problem(self, message: str, prim: str | None, skipped: bool = False) -> None:
        """A problem of the session (reported once, however many frames meet it)."""
        key = (message, prim or "")
        if key in self._warned:
            return
        self._warned.add(key)
        self.problems.append(PrimProblem(message, self.file, prim, skipped))

    def frame_problem(self, message: str, prim: str | None, skipped: bool = False) -> None:
        """A problem met while updating to the current time: it belongs to that frame."""
        self.frame_problems.append(PrimProblem(
            f"frame {self.time.GetValue():g}: {message}", self.file, prim, skipped))

    # -- prims ----------------------------------------------------------------------------

    def prim_id(self, path: str) -> int:
        self.prim_paths.append(path)
        return len(self.prim_paths) - 1

    def purpose_included(self, prim: Usd.Prim) -> bool:
        return UsdGeom.Imageable(prim).ComputePurpose() in self.options.included_purposes

    def renderable(self, prim: Usd.Prim, time: Usd.TimeCode) -> bool:
        """False for subtrees that never render: shading networks, render settings,
        invisible prims. Records time-varying visibility and purpose. (Purpose does not
        prune: a descendant's own authored purpose overrides the inherited one,
        UsdGeomImageable.ComputePurpose, so the leaves decide.)"""
        type_name = prim.GetTypeName()
        if type_name not in _GEOMETRY_TYPES and (
                prim.IsA(UsdShade.Material) or prim.IsA(UsdShade.NodeGraph) or
                prim.IsA(UsdShade.Shader) or prim.IsA(UsdRender.SettingsBase) or
                prim.IsA(UsdRender.Var) or type_name == "RenderPass"):
            return False
        imageable = UsdGeom.Imageable(prim)
        if not imageable:
            return True
        visibility = imageable.GetVisibilityAttr()
        self.track(visibility, time)
        if visibility.Get(time) == UsdGeom.Tokens.invisible:
            return False
        purpose_attr = imageable.GetPurposeAttr()
        if purpose_attr.HasAuthoredValue():
            self.track(purpose_attr, time)
        return True

    def xform_varies(self, prim: Usd.Prim) -> bool:
        """Whether the prim's world transform might change with time (its own ops, or an
        ancestor's up to a `!resetXformStack!`)."""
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
            varies = self.xform_varies(prim.GetParent())
        self._xform_vary_memo[key] = varies
        return varies

    # -- structure ------------------------------------------------------------------------

    def track(self, attr: Usd.Attribute | None, time: Usd.TimeCode) -> None:
        """Remember a structural attribute that may vary (topology, visibility, a material
        input, subset indices), with its value now: a change of it rebuilds the scene."""
        if not attr or not attr.IsValid() or not attr.ValueMightBeTimeVarying():
            return
        key = str(attr.GetPath())
        if key in self._structure_seen:
            return
        self._structure_seen.add(key)
        self._structure.append((attr, attr.Get(time)))

    def has_structure(self) -> bool:
        return bool(self.always_rebuild or self._structure)

    def structure_changed(self, time: Usd.TimeCode) -> bool:
        return self.always_rebuild or any(
            not _same(attr.Get(time), value) for attr, value in self._structure)
