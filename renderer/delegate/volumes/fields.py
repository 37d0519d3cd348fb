"""Volume fields: `field:<name>` relationships to OpenVDBAsset prims, resolved to a file
and a grid at a time, and loaded through the sink.

USD in (UsdVol, "Working With Volumes"): a `Volume` gprim names its fields with
`field:<name>` relationships to `OpenVDBAsset` prims; each asset gives `filePath` (time
samples for sequences, or a frame token such as `$F4`, `<F>`, `%04d` or `####` that is
expanded with the frame), `fieldName` (the grid in the file), `fieldIndex` and
`fieldDataType`. The relationship names are what the shader refers to
(renderer/delegate/volumes/shader.py).

The file is checked here before the sink loads it, so a missing VDB is reported with the
field, the asset prim and the anchored path whether or not the core is built. Every
failure is a FieldError whose message names the field, the OpenVDBAsset and the file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from tessera.renderer import sandbox
from tessera.renderer._usd import Ar, Sdf, Usd, UsdVol
from tessera.renderer.delegate.sink import SceneSink, VolumeGrid
from tessera.renderer.frames import expand_frame_tokens, has_frame_token

# The roles a field can play; these need a vector (float3) grid, the others a scalar one.
VECTOR_ROLES = ("color",)
# The emission fields tried, in order, when the shader's emissionField is empty:
# Houdini's pyro name, then the generic one.
DEFAULT_EMISSION_FIELDS = ("flame", "emission")
VELOCITY_FIELDS = {"vel", "v", "velocity", "vel.x", "vel.y", "vel.z"}
_SCALAR_DATA_TYPES = {"half", "float", "double"}
_VECTOR_DATA_TYPES = {"half3", "float3", "double3"}
# A "#" run is the padded frame number (Nuke/RenderMan sequences: smoke.####.vdb).
_HASHES = re.compile(r"#+")


@dataclass
class FieldRef:
    """One `field:<name>` relationship resolved to its asset at a time."""

    name: str  # the relationship name without "field:"
    asset: str  # the OpenVDBAsset prim path
    file: str  # the anchored, resolved path ("" if none authored)
    authored_file: str  # as authored (before frame tokens and anchoring)
    grid: str  # fieldName, or the relationship name when fieldName is empty
    data_type: str
    index: int  # fieldIndex, -1 when not authored: the first grid of that name


class FieldError(Exception):
    """A field cannot be used; the message names the field, the asset and the file."""


def frame_of(time: Usd.TimeCode, stage: Usd.Stage) -> float:
    """The frame number frame tokens expand to at `time` (the stage's start frame, or 1,
    for the default time)."""
    if not time.IsDefault():
        return float(time.GetValue())
    return float(stage.GetStartTimeCode()) if stage.HasAuthoredTimeCodeRange() else 1.0


def expand_sequence_path(path: str, frame: float) -> str:
    """A file path with its frame tokens replaced: renderer.frames' husk tokens ($F4,
    <F>, %04d, $FF) and "#" runs (one # per digit)."""
    path = _HASHES.sub(lambda m: "%0" + str(len(m.group(0))) + "d", path)
    return expand_frame_tokens(path, frame) if has_frame_token(path) else path


def _authoring_layer(attr: Usd.Attribute, time: Usd.TimeCode) -> Sdf.Layer | None:
    stack = attr.GetPropertyStack(time)
    return stack[0].layer if stack else None


def resolve_file(attr: Usd.Attribute, time: Usd.TimeCode, frame: float) -> tuple[str, str]:
    """(resolved or anchored path, authored path) of an asset attribute at a time.

    Paths are resolved as the rest of the delegate does (SdfAssetPath.resolvedPath,
    anchored to the layer that authored the value). A path with frame tokens cannot be
    resolved by Ar before expansion, so it is expanded first and then anchored to the
    authoring layer and resolved. An unresolvable path comes back anchored, for the
    message that names it."""
    value = attr.Get(time)
    if value is None:
        return "", ""
    authored = value.path if isinstance(value, Sdf.AssetPath) else str(value)
    if not authored:
        return "", ""
    expanded = expand_sequence_path(authored, frame)
    if expanded == authored and isinstance(value, Sdf.AssetPath) and value.resolvedPath:
        return value.resolvedPath, authored
    layer = _authoring_layer(attr, time)
    anchored = Sdf.ComputeAssetPathRelativeToLayer(layer, expanded) if layer else expanded
    resolved = str(Ar.GetResolver().Resolve(anchored))
    return (resolved or anchored), authored


def where(ref: FieldRef, role: str) -> str:
    """How messages name a field: relationship, role, asset prim, grid and file."""
    return f"field:{ref.name} ({role}, OpenVDBAsset {ref.asset}, grid {ref.grid!r} in {ref.file})"


def field_ref(stage: Usd.Stage, name: str, target: Sdf.Path, time: Usd.TimeCode,
              frame: float, role: str) -> FieldRef:
    """The field `name` (a relationship to `target`) for `role`, resolved at a time; a
    FieldError if the target is not an OpenVDBAsset, names no existing file, or declares
    a data type the role cannot use."""
    asset_prim = stage.GetPrimAtPath(target)
    named = f"field:{name} ({role})"
    if not asset_prim:
        raise FieldError(f"{named}: target {target} does not exist")
    if not asset_prim.IsA(UsdVol.OpenVDBAsset):
        raise FieldError(f"{named}: {target} is a {asset_prim.GetTypeName() or 'typeless'} "
                         "prim; only OpenVDBAsset fields are supported")
    asset = UsdVol.OpenVDBAsset(asset_prim)
    file, authored = resolve_file(asset.GetFilePathAttr(), time, frame)
    grid = str(asset.GetFieldNameAttr().Get(time) or "") or name
    data_type = str(asset.GetFieldDataTypeAttr().Get(time) or "")
    index_attr = asset.GetFieldIndexAttr()
    index = int(index_attr.Get(time)) if index_attr.HasAuthoredValue() else -1
    ref = FieldRef(name, str(target), file, authored, grid, data_type, index)
    named = where(ref, role)
    if not file:
        raise FieldError(f"{named}: filePath is not authored at this time")
    # The job's asset roots first (renderer/sandbox.py): outside them the answer is the
    # same whether the file exists or not. `filePath` may be typed string, not asset.
    sandbox.check_readable(file, what=f"VDB file of field:{name} ({role}, OpenVDBAsset {target})")
    if not Path(file).is_file():
        authored_note = "" if authored == file else f" (filePath @{authored}@)"
        raise FieldError(f"{named}: the file does not exist{authored_note}")
    if data_type:
        vector = role in VECTOR_ROLES
        expected = _VECTOR_DATA_TYPES if vector else _SCALAR_DATA_TYPES
        if data_type not in expected:
            raise FieldError(f"{named}: fieldDataType is {data_type!r} but {role} needs "
                             f"{'a vector (float3)' if vector else 'a scalar (float)'} grid")
    return ref


def field_grid_name(stage: Usd.Stage, name: str, target: Sdf.Path,
                    time: Usd.TimeCode, frame: float) -> tuple[str, str] | None:
    """(file, grid) a field names at a time, without checking them; None if its target is
    not an OpenVDBAsset. What decides whether the core's copy is still current."""
    asset = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(target))
    if not asset:
        return None
    file, _ = resolve_file(asset.GetFilePathAttr(), time, frame)
    return file, str(asset.GetFieldNameAttr().Get(time) or "") or name


def load_field(sink: SceneSink, ref: FieldRef, role: str) -> VolumeGrid:
    """The field's grid loaded through the sink, or a FieldError naming it. The core
    raises FileNotFoundError, KeyError (no such grid) and ValueError (a file OpenVDB
    cannot read, an unsupported value type, an empty grid): renderer/core/README.md."""
    named = where(ref, role)
    # Checked again as it is opened: a file swapped for a link since field_ref is refused.
    real = sandbox.check_readable(ref.file, what=f"VDB file of field:{ref.name} ({role}, OpenVDBAsset {ref.asset})")
    try:
        grid = sink.load_grid(real, ref.grid, ref.index)
    except FileNotFoundError as error:
        raise FieldError(f"{named}: the file cannot be opened ({error})") from None
    except KeyError as error:
        detail = error.args[0] if error.args else str(error)
        raise FieldError(f"{named}: no such grid in the file ({detail})") from None
    except ValueError as error:
        raise FieldError(f"{named}: {error}") from None
    expected = "vec3" if role in VECTOR_ROLES else "float"
    if grid.value_type != expected:
        raise FieldError(f"{named}: the grid holds {grid.value_type} values; {role} needs "
                         f"a {expected} grid")
    if grid.active_voxels == 0:
        raise FieldError(f"{named}: the grid is empty (no active voxels)")
    return grid


def might_change(stage: Usd.Stage, volume: Usd.Prim) -> bool:
    """Whether a field of the volume can name another file at another time: a
    time-sampled filePath or one with frame tokens."""
    for target in UsdVol.Volume(volume).GetFieldPaths().values():
        asset = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(target))
        if not asset:
            continue
        attr = asset.GetFilePathAttr()
        if attr.ValueMightBeTimeVarying():
            return True
        value = attr.Get()
        if value is not None and expand_sequence_path(value.path, 0.0) != value.path:
            return True
    return False


def volume_files(stage: Usd.Stage, frames: list[float]) -> dict[str, list[str]]:
    """The VDB files the stage's OpenVDBAsset prims name at `frames`, by asset prim path
    (resolved, or anchored when they do not exist). For tools that gather a job's
    assets: UsdUtils.ComputeAllDependencies follows time samples but cannot resolve a
    frame-token path such as smoke.$F4.vdb."""
    found: dict[str, list[str]] = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdVol.OpenVDBAsset):
            continue
        attr = UsdVol.OpenVDBAsset(prim).GetFilePathAttr()
        files = {resolve_file(attr, Usd.TimeCode(f), f)[0] for f in frames}
        found[str(prim.GetPath())] = sorted(f for f in files if f)
    return found
