"""The volume adapter: UsdVol Volume prims to core volumes.

A Volume's shader (shader.py) says which of its fields (fields.py) it reads; their grids
are loaded through the sink (`_core.load_vdb_grid`, cached by the core per file and
grid). A bad density field skips the volume (the render is partial), a bad secondary
field (temperature, emission, color) is dropped with a warning; each is a problem naming
the volume, the field, the OpenVDBAsset and the file. A volume that emits by temperature
makes the adapter hand the core the blackbody table (blackbody.py) once.

Between frames: a moving volume gets `set_volume_transform`; a volume whose files, grids
or shader differ (the next file of a sequence, an animated shader input) is refilled in
place with `set_volume`, or emptied for a frame whose file is bad. A volume skipped when
the scene was built that could now be added makes `needs_rebuild` true.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from tessera.renderer._usd import Usd, UsdGeom, UsdVol
from tessera.renderer.delegate.bounds import Bounds, transform_bounds
from tessera.renderer.delegate.materials import bound_material
from tessera.renderer.delegate.records import VolumeDesc
from tessera.renderer.delegate.sink import Box
from tessera.renderer.delegate.sync import Report, SyncContext, UpdateStats
from tessera.renderer.delegate.volumes.blackbody import BLACKBODY_MAX_KELVIN, blackbody_table
from tessera.renderer.delegate.volumes.fields import (
    DEFAULT_EMISSION_FIELDS,
    VELOCITY_FIELDS,
    FieldError,
    field_grid_name,
    field_ref,
    frame_of,
    load_field,
    might_change,
    where,
)
from tessera.renderer.delegate.volumes.shader import (
    ShaderReading,
    default_shader,
    read_volume_shader,
    shader_varies,
    volume_shader_of,
)


def is_volume(prim: Usd.Prim) -> bool:
    return prim.IsA(UsdVol.Volume)


def _ignore(message: str, prim: str | None, skipped: bool = False) -> None:
    """A Report that drops what it is told: for a signature, the fields are only looked at."""


def _emits_by_shader(desc: VolumeDesc) -> bool:
    return max(desc.shader.emission) > 0 or (desc.temperature is not None
                                             and desc.shader.blackbody > 0)


def _emits(desc: VolumeDesc) -> bool:
    """Whether the medium emits light: a medium emits sigma_a x Le (docs/volumes.md)."""
    return _emits_by_shader(desc) and max(desc.shader.absorption) > 0


@dataclass
class VolumeRecord:
    volume_id: int
    prim: Usd.Prim
    path: str
    xform: np.ndarray
    xform_varies: bool
    signature: tuple  # (files and grids, shader) the core holds; a change refills it
    local_bounds: Bounds | None
    prim_id: int = -1
    emits: bool = False  # the medium emits light (emission, or blackbody by temperature)


class VolumeAdapter:
    """Volumes of one core scene (a PrimAdapter, renderer/delegate/sync.py)."""

    def __init__(self, context: SyncContext):
        self.context = context
        self.records: list[VolumeRecord] = []
        # Volumes skipped on this frame, with what they named: a sequence with one bad
        # frame must come back on the next frame (needs_rebuild looks at these).
        self.skipped: list[tuple[Usd.Prim, tuple]] = []
        self._blackbody_set = False

    @staticmethod
    def accepts(prim: Usd.Prim) -> bool:
        return is_volume(prim)

    # -- populate -----------------------------------------------------------------------

    def populate(self, prim: Usd.Prim, time: Usd.TimeCode) -> None:
        """Add one Volume prim to the sink; a volume that cannot render is reported and
        remembered, to be added on a later frame where it can."""
        ctx = self.context
        path = str(prim.GetPath())
        prim_id = ctx.prim_id(path)
        signature = self._signature(prim, time, frame_of(time, ctx.stage))
        desc = self._describe(prim, time, ctx.world(prim), prim_id, ctx.problem)
        if desc is None:
            self.skipped.append((prim, signature))
            return
        volume_id = ctx.sink.add_volume(desc)
        self.records.append(VolumeRecord(volume_id, prim, path, desc.xform,
                                         ctx.xform_varies(prim), signature,
                                         self._local_bounds(desc, prim, time), prim_id,
                                         _emits(desc)))

    def _describe(self, prim: Usd.Prim, time: Usd.TimeCode, xform: np.ndarray, prim_id: int,
                  report: Report) -> VolumeDesc | None:
        """The core's description of a Volume at `time` (grids loaded through the sink);
        None when it cannot render (the problem goes to `report`)."""
        ctx = self.context
        path = str(prim.GetPath())
        reading = self._shader(prim, time)
        for warning in reading.warnings:
            report(warning, path, False)
        fields = UsdVol.Volume(prim).GetFieldPaths()
        frame = frame_of(time, ctx.stage)
        field_names = {str(k) for k in fields}
        for name in sorted(field_names):
            if name in VELOCITY_FIELDS:
                report(f"field:{name} is a velocity field: motion blur from velocity "
                       "is not supported; ignored", path, False)
        desc = VolumeDesc(shader=reading.desc, xform=np.asarray(xform, dtype=np.float64),
                          prim_id=prim_id)
        wanted = self._wanted_fields(reading, field_names, path, report)
        if wanted is None:
            return None
        for role, name in wanted.items():
            try:
                ref = field_ref(ctx.stage, name, fields[name], time, frame, role)
                grid = load_field(ctx.sink, ref, role)
            except FieldError as error:
                skipped = role == "density"
                consequence = "volume skipped" if skipped else \
                    f"the volume is rendered without its {role} field"
                report(f"{error}; {consequence}", path, skipped)
                if skipped:
                    return None
                continue
            if grid.nan_voxels:
                # The core has already made them inactive (empty); say so, once per field.
                report(f"{where(ref, role)}: {grid.nan_voxels} NaN voxel(s) are treated as "
                       "empty", path, False)
            setattr(desc, role, grid)
        if desc.density is None:
            bounds = self._extent(prim, time)
            if bounds is None:
                report("volume has no density field and no extent to fill with the "
                       "constant density; volume skipped", path, True)
                return None
            desc.bounds = bounds
        if _emits_by_shader(desc) and max(desc.shader.absorption) <= 0:
            report("the shader emits but absorptionColor is 0: a medium emits "
                   "sigma_a x Le (docs/volumes.md), so this volume emits nothing; "
                   "give it absorption", path, False)
        if desc.temperature is not None and desc.shader.blackbody > 0 and not self._blackbody_set:
            ctx.sink.set_blackbody_table(blackbody_table(ctx.color), BLACKBODY_MAX_KELVIN)
            self._blackbody_set = True
        return desc

    def _shader(self, prim: Usd.Prim, time: Usd.TimeCode) -> ShaderReading:
        material = bound_material(prim, self.context.options.material_binding_purposes)
        if not material:
            return default_shader()
        shader, why = volume_shader_of(material)
        if shader is None:
            reading = default_shader()
            reading.warnings.append(f"material {material.GetPath()} {why}; the default "
                                    "volume (density field, white, isotropic) is used")
            return reading
        return read_volume_shader(shader, time, self.context.color)

    @staticmethod
    def _wanted_fields(reading: ShaderReading, available: set[str], path: str,
                       report: Report) -> dict[str, str] | None:
        """role -> field relationship name, for the fields this shader reads; None when
        the density field it names is missing (the volume is skipped)."""
        wanted: dict[str, str] = {}
        shader = reading.desc
        roles_in_use = {
            "density": True,
            "temperature": shader.blackbody > 0,
            "emission": max(shader.emission) > 0,
            "color": True,
        }
        listing = ", ".join(f"field:{n}" for n in sorted(available)) or "no fields"
        for role, in_use in roles_in_use.items():
            name = reading.fields.get(role, "")
            if not in_use:
                continue
            if role == "emission" and not name:
                name = next((n for n in DEFAULT_EMISSION_FIELDS if n in available), "")
            if not name:
                continue  # density "": a constant density over the extent
            if name in available:
                wanted[role] = name
            elif role == "density":
                report(f"the volume has no field:{name} to read density from (it has "
                       f"{listing}); set the shader's densityField to one of them; "
                       "volume skipped", path, True)
                return None
            elif role in reading.explicit:
                report(f"the volume has no field:{name} for {role} (it has {listing}); "
                       f"the volume is rendered without a {role} field", path, False)
        return wanted

    @staticmethod
    def _extent(prim: Usd.Prim, time: Usd.TimeCode) -> Box | None:
        extent = UsdGeom.Boundable(prim).GetExtentAttr().Get(time)
        if extent is None or len(extent) != 2:
            return None
        lo, hi = extent
        if any(hi[i] < lo[i] for i in range(3)):
            return None
        return (tuple(float(v) for v in lo), tuple(float(v) for v in hi))

    def _local_bounds(self, desc: VolumeDesc, prim: Usd.Prim, time: Usd.TimeCode) -> Bounds | None:
        box = desc.bounds
        if box is None and desc.density is not None:
            box = desc.density.world_bounds  # the grid's space is the volume's local space
        if box is None:
            box = self._extent(prim, time)
        if box is None:
            return None
        return np.array(box[0], dtype=np.float64), np.array(box[1], dtype=np.float64)

    # -- frames -------------------------------------------------------------------------

    def time_varying(self) -> bool:
        return any(r.xform_varies for r in self.records) or any(
            self._might_change(prim) for prim in self._tracked())

    def _tracked(self) -> list[Usd.Prim]:
        return [r.prim for r in self.records] + [prim for prim, _ in self.skipped]

    def _might_change(self, prim: Usd.Prim) -> bool:
        if might_change(self.context.stage, prim):
            return True
        material = bound_material(prim, self.context.options.material_binding_purposes)
        if not material:
            return False
        shader, _ = volume_shader_of(material)
        return shader is not None and shader_varies(shader)

    def needs_rebuild(self, time: Usd.TimeCode) -> bool:
        """Whether the scene must be rebuilt for `time`: a volume skipped so far names
        other files, grids or shader inputs now, and could be added. Held volumes are
        refilled in place by `update`."""
        frame = frame_of(time, self.context.stage)
        return any(self._might_change(prim) and self._signature(prim, time, frame) != signature
                   for prim, signature in self.skipped)

    def _signature(self, prim: Usd.Prim, time: Usd.TimeCode, frame: float) -> tuple:
        reading = self._shader(prim, time)
        fields = UsdVol.Volume(prim).GetFieldPaths()
        refs = []
        wanted = self._wanted_fields(reading, {str(k) for k in fields}, "", _ignore) or {}
        for role, name in wanted.items():
            named = field_grid_name(self.context.stage, name, fields[name], time, frame)
            if named is not None:
                refs.append((role, *named))
        return (tuple(sorted(refs)), dataclasses.astuple(reading.desc))

    def update(self, time: Usd.TimeCode, stats: UpdateStats) -> None:
        """Refill the volumes whose files, grids or shader changed (the next frame of a VDB
        sequence) and move those whose transform changed. Problems met while refilling
        belong to this frame (SyncContext.frame_problem)."""
        ctx = self.context
        frame = frame_of(time, ctx.stage)
        for record in self.records:
            if not self._might_change(record.prim):
                continue
            signature = self._signature(record.prim, time, frame)
            if signature == record.signature:
                continue
            xform = ctx.world(record.prim)
            desc = self._describe(record.prim, time, xform, record.prim_id, ctx.frame_problem)
            ctx.sink.set_volume(record.volume_id, desc)  # None: empty until a later frame
            record.signature = signature
            record.xform = xform
            if desc is not None:
                record.local_bounds = self._local_bounds(desc, record.prim, time)
            stats.volumes_moved += 1
        for record in self.records:
            xform = ctx.moved(record.prim, record.xform) if record.xform_varies else None
            if xform is not None:
                record.xform = xform
                ctx.sink.set_volume_transform(record.volume_id, xform)
                stats.volumes_moved += 1

    # -- queries ------------------------------------------------------------------------

    def world_bounds(self) -> list[Bounds]:
        boxes = [transform_bounds(r.local_bounds, r.xform) for r in self.records]
        return [b for b in boxes if b is not None]
