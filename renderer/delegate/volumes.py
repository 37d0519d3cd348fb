"""UsdVol volumes to the core: Volume prims, their OpenVDB fields and the volume shader.

USD in (UsdVol, "Working With Volumes"): a `Volume` gprim names its fields with
`field:<name>` relationships to `OpenVDBAsset` prims; each asset gives `filePath` (time
samples for sequences, or a frame token such as `$F4`, `<F>`, `%04d` or `####` that is
expanded with the frame), `fieldName` (the grid in the file), `fieldIndex` and
`fieldDataType`. The relationship names are what the shader refers to: the
`TesseraVolume` shader (schemas/tessera/shaders/shaderDefs.usda, docs/volumes.md) names
the fields it reads with string inputs (`densityField = "density"` reads
`field:density`), and its other inputs are constants. A Volume without a material is
the default medium: density from `field:density`, white scattering, isotropic.

Grids are loaded through the sink (`_core.load_vdb_grid`, cached by the core per file
and grid); the file is checked here first, so a missing VDB is reported with the prim,
the asset prim, the field and the anchored path whether or not the core is built. Every
failure of a field is a PrimProblem naming the volume, the field, the OpenVDBAsset and
the file: a bad density field skips the volume (the render is partial), a bad secondary
field (temperature, emission, color) is dropped with a warning.

Between frames: a moving volume gets `set_volume_transform`. A change the core cannot
take incrementally (another file of a sequence, an animated shader input) makes
`needs_rebuild` true and the stage delegate rebuilds the scene on that frame.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from renderer._usd import SCHEMA_PLUGIN_DIR, Ar, Sdf, Sdr, Usd, UsdGeom, UsdShade, UsdVol
from renderer.color import ColorManager
from renderer.delegate.types import RecordingSink
from renderer.frames import expand_frame_tokens, has_frame_token

RENDER_CONTEXT = "tessera"
SHADER_ID = "TesseraVolume"
SHADER_DEFINITIONS = SCHEMA_PLUGIN_DIR / "shaders" / "shaderDefs.usda"

# The roles a field can play, and the value type the core must get for each.
SCALAR_ROLES = ("density", "temperature", "emission")
VECTOR_ROLES = ("color",)
# The emission fields tried, in order, when the shader's emissionField is empty:
# Houdini's pyro name, then the generic one.
DEFAULT_EMISSION_FIELDS = ("flame", "emission")
VELOCITY_FIELDS = {"vel", "v", "velocity", "vel.x", "vel.y", "vel.z"}
_SCALAR_DATA_TYPES = {"half", "float", "double"}
_VECTOR_DATA_TYPES = {"half3", "float3", "double3"}
# Blackbody table: temperatures 0..BLACKBODY_MAX_KELVIN in BLACKBODY_ENTRIES steps; the
# core clamps hotter voxels to the last entry.
BLACKBODY_ENTRIES = 1024
BLACKBODY_MAX_KELVIN = 12000.0
BLACKBODY_REFERENCE_KELVIN = 6500.0
# Henyey-Greenstein g is kept inside (-1, 1): |g| = 1 is a delta phase function that the
# phase sampling divides by zero on.
MAX_ANISOTROPY = 0.999
# A "#" run is the padded frame number (Nuke/RenderMan sequences: smoke.####.vdb).
_HASHES = re.compile(r"#+")


# -- what the core gets ------------------------------------------------------------------


@dataclass
class VolumeShaderDesc:
    """`_core.VolumeShader` (renderer/core/README.md, Volumes) field for field; colors in
    the rendering space."""

    density: float = 1.0
    scattering: tuple[float, float, float] = (1.0, 1.0, 1.0)
    absorption: tuple[float, float, float] = (0.0, 0.0, 0.0)
    emission: tuple[float, float, float] = (0.0, 0.0, 0.0)
    blackbody: float = 0.0
    temperature_scale: float = 1.0
    anisotropy: float = 0.0


@dataclass
class VolumeDesc:
    """One `scene.add_volume` call. Grids are the handles `sink.load_grid` returned."""

    shader: VolumeShaderDesc
    xform: np.ndarray  # float64 (4, 4) volume to world, USD layout
    density: Any = None
    temperature: Any = None
    emission: Any = None
    color: Any = None
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    prim_id: int = -1


class VolumeSink(Protocol):
    """The volume part of a scene sink (CoreSink and VolumeRecordingSink have it)."""

    def load_grid(self, path: str, grid: str, index: int = -1) -> Any: ...
    def add_volume(self, volume: VolumeDesc) -> int: ...
    def set_volume_transform(self, volume: int, xform: np.ndarray) -> None: ...
    def set_volume(self, volume_id: int, volume: VolumeDesc | None) -> None: ...
    def set_blackbody_table(self, table: np.ndarray, max_kelvin: float) -> None: ...


@dataclass
class GridRecord:
    """What VolumeRecordingSink hands back for a grid: it loads nothing."""

    path: str
    grid: str
    index: int = -1
    value_type: str | None = None  # unknown without the core
    world_bounds: tuple | None = None


@dataclass
class VolumeRecordingSink(RecordingSink):
    """RecordingSink with volumes, for tests and tools that run without the core. With
    `loader` (e.g. `_core.load_vdb_grid`) it loads real grids."""

    volumes: list[VolumeDesc] = field(default_factory=list)
    grids: list[GridRecord] = field(default_factory=list)
    blackbody_table: tuple[np.ndarray, float] | None = None
    loader: Callable[[str, str, int], Any] | None = None

    def load_grid(self, path: str, grid: str, index: int = -1) -> Any:
        if self.loader is not None:
            return self.loader(path, grid, index)
        record = GridRecord(path, grid, index)
        self.grids.append(record)
        return record

    def add_volume(self, volume: VolumeDesc) -> int:
        self.volumes.append(volume)
        self.calls.append(("add_volume", len(self.volumes) - 1))
        return len(self.volumes) - 1

    def set_volume_transform(self, volume: int, xform: np.ndarray) -> None:
        self.volumes[volume].xform = np.array(xform)
        self.calls.append(("set_volume_transform", volume))

    def set_volume(self, volume_id: int, volume: VolumeDesc | None) -> None:
        self.volumes[volume_id] = volume
        self.calls.append(("set_volume", volume_id))

    def set_blackbody_table(self, table: np.ndarray, max_kelvin: float) -> None:
        self.blackbody_table = (np.array(table), float(max_kelvin))


def accepts_volumes(sink: Any) -> bool:
    return all(hasattr(sink, name) for name in ("load_grid", "add_volume",
                                                 "set_volume_transform"))


# -- Sdr -----------------------------------------------------------------------------------


_registered = False


def register_shader_definitions() -> None:
    """Make Tessera's shaders known to usd-core's Sdr registry (idempotent).

    A codeless (resource) plugin cannot bring an Sdr discovery plugin, and the filesystem
    discovery names nodes after their file, so each Shader prim of shaderDefs.usda is
    handed to the registry as a discovery result, which UsdShade's shader-definition
    parser turns into an SdrShaderNode on first use."""
    global _registered
    if _registered:
        return
    registry = Sdr.Registry()
    if registry.GetShaderNodeByIdentifier(SHADER_ID) is None:
        stage = Usd.Stage.Open(str(SHADER_DEFINITIONS))
        for prim in stage.GetPseudoRoot().GetChildren():
            shader = UsdShade.Shader(prim)
            if not shader:
                continue
            for result in UsdShade.ShaderDefUtils.GetDiscoveryResults(
                    shader, stage.GetRootLayer().realPath):
                registry.AddDiscoveryResult(result)
    _registered = True


def shader_defaults() -> dict[str, Any]:
    """The TesseraVolume inputs' defaults as Sdr reports them (the definition is the one
    source of truth for defaults; VolumeShaderDesc's agree, tests check)."""
    register_shader_definitions()
    node = Sdr.Registry().GetShaderNodeByIdentifier(SHADER_ID)
    return {name: node.GetShaderInput(name).GetDefaultValue()
            for name in node.GetShaderInputNames()}


# -- blackbody -----------------------------------------------------------------------------


def _cie_y(wavelength_nm: np.ndarray) -> np.ndarray:
    """CIE 1931 ybar by the multi-lobe Gaussian fit of Wyman, Sloan and Shirley (2013),
    "Simple Analytic Approximations to the CIE XYZ Color Matching Functions", eq. 2."""
    lam = wavelength_nm

    def g(x, mu, s1, s2):
        return np.exp(-0.5 * ((x - mu) / np.where(x < mu, s1, s2)) ** 2)

    return 0.821 * g(lam, 568.8, 46.9, 40.5) + 0.286 * g(lam, 530.9, 16.3, 31.1)


def blackbody_luminance(kelvin: np.ndarray) -> np.ndarray:
    """Relative luminance of a blackbody (Planck's law weighted by ybar, summed over
    360-830 nm), in arbitrary but consistent units; 0 at 0 K."""
    kelvin = np.atleast_1d(np.asarray(kelvin, dtype=np.float64))
    lam = np.linspace(360.0, 830.0, 471)  # nm, 1 nm steps
    lam_m = lam * 1e-9
    c2 = 1.4387769e-2  # m K, second radiation constant hc/k
    with np.errstate(over="ignore", divide="ignore"):
        x = c2 / (lam_m[None, :] * np.maximum(kelvin[:, None], 1e-6))
        planck = 1.0 / (lam_m[None, :] ** 5 * np.expm1(np.minimum(x, 700.0)))
    planck[kelvin <= 0] = 0.0
    return planck @ _cie_y(lam)


def blackbody_table(color: ColorManager, entries: int = BLACKBODY_ENTRIES,
                    max_kelvin: float = BLACKBODY_MAX_KELVIN) -> np.ndarray:
    """(entries, 3) float32 emitted radiance of a blackbody at T = max_kelvin * i /
    (entries - 1), in the rendering space: UsdLux's colorTemperature tint (ColorManager
    .blackbody, luminance 1) times the blackbody's luminance relative to 6500 K. So
    blackbodyScale = 1 at 6500 K emits white of luminance 1 per unit density, and cooler
    gas is as much dimmer as Planck's law says (1500 K: 2.5e-6, docs/volumes.md)."""
    kelvin = np.linspace(0.0, max_kelvin, entries)
    relative = blackbody_luminance(kelvin) / blackbody_luminance(
        np.array([BLACKBODY_REFERENCE_KELVIN]))[0]
    table = np.zeros((entries, 3), dtype=np.float32)
    for i, (t, scale) in enumerate(zip(kelvin, relative)):
        if scale <= 0.0:
            continue
        # UsdLux's tint table starts at 1000 K; below it only the brightness falls.
        table[i] = np.float32(color.blackbody(max(float(t), 1000.0))) * np.float32(scale)
    return table


# -- reading -------------------------------------------------------------------------------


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


@dataclass
class VolumeRecord:
    volume_id: int
    prim: Usd.Prim
    path: str
    xform: np.ndarray
    xform_varies: bool
    signature: tuple  # (files and grids, shader) the core holds; a change refills it
    local_bounds: tuple[np.ndarray, np.ndarray] | None
    prim_id: int = -1


class FieldError(Exception):
    """A field cannot be used; the message names the field, the asset and the file."""


def _frame_of(time: Usd.TimeCode, stage: Usd.Stage) -> float:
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


def _color(value) -> tuple[float, float, float]:
    return (float(value[0]), float(value[1]), float(value[2]))


@dataclass
class ShaderReading:
    desc: VolumeShaderDesc
    fields: dict[str, str]  # role -> field relationship name ("" = none)
    explicit: set[str]  # roles whose field name was authored
    warnings: list[str]
    time_varying: list[Usd.Attribute]


# shader input -> (VolumeShaderDesc field or role, kind)
_NUMERIC_INPUTS = {
    "densityScale": "density",
    "blackbodyScale": "blackbody",
    "temperatureScale": "temperature_scale",
    "anisotropy": "anisotropy",
}
_COLOR_INPUTS = {
    "scatteringColor": "scattering",
    "absorptionColor": "absorption",
}
_FIELD_INPUTS = {
    "densityField": "density",
    "temperatureField": "temperature",
    "emissionField": "emission",
    "colorField": "color",
}


def default_shader() -> ShaderReading:
    """No material: density from field:density, white, isotropic (issue 3). Color and
    emission fields are not read without a material that asks for them."""
    return ShaderReading(VolumeShaderDesc(), {"density": "density", "temperature": "",
                                              "emission": "", "color": ""}, set(), [], [])


def read_volume_shader(shader: UsdShade.Shader, time: Usd.TimeCode,
                       color: ColorManager) -> ShaderReading:
    """A TesseraVolume shader's inputs as constants (interface connections followed)."""
    desc = VolumeShaderDesc()
    fields = {"density": "density", "temperature": "temperature", "emission": "",
              "color": "Cd"}
    explicit: set[str] = set()
    warnings: list[str] = []
    varying: list[Usd.Attribute] = []
    emission_color = (1.0, 1.0, 1.0)
    emission_scale = 0.0
    for shader_input in shader.GetInputs():
        name = shader_input.GetBaseName()
        sources = shader_input.GetValueProducingAttributes()
        attr = sources[0] if sources else shader_input.GetAttr()
        kind = UsdShade.Utils.GetBaseNameAndType(attr.GetName())[1]
        if kind == UsdShade.AttributeType.Output:
            warnings.append(f"input {name} is connected to {attr.GetPrim().GetPath()}: "
                            "TesseraVolume inputs are constants (name fields with the "
                            "*Field inputs); its default is used")
            continue
        value = attr.Get(time)
        if value is None:
            continue
        if attr.ValueMightBeTimeVarying():
            varying.append(attr)
        if name in _FIELD_INPUTS:
            fields[_FIELD_INPUTS[name]] = str(value)
            explicit.add(_FIELD_INPUTS[name])
        elif name in _NUMERIC_INPUTS:
            number = float(value)
            if not math.isfinite(number):
                warnings.append(f"input {name} is {number}; its default is used")
                continue
            setattr(desc, _NUMERIC_INPUTS[name], number)
        elif name in _COLOR_INPUTS or name == "emissionColor":
            rgb = color.attribute_color(attr, value)
            if not all(math.isfinite(c) for c in rgb):
                warnings.append(f"input {name} is not finite; its default is used")
                continue
            if name == "emissionColor":
                emission_color = rgb
            else:
                setattr(desc, _COLOR_INPUTS[name], rgb)
        elif name == "emissionScale":
            emission_scale = float(value) if math.isfinite(float(value)) else 0.0
        else:
            warnings.append(f"input {name} is not a TesseraVolume input; ignored")
    desc.emission = tuple(c * emission_scale for c in emission_color)  # type: ignore[assignment]
    # Coefficients are non-negative by definition (they are rates per unit length).
    for name, attr_name in (("densityScale", "density"), ("blackbodyScale", "blackbody"),
                            ("temperatureScale", "temperature_scale")):
        if getattr(desc, attr_name) < 0:
            warnings.append(f"input {name} is negative; 0 is used")
            setattr(desc, attr_name, 0.0)
    for name, attr_name in (("scatteringColor", "scattering"), ("absorptionColor", "absorption"),
                            ("emissionColor x emissionScale", "emission")):
        rgb = getattr(desc, attr_name)
        if min(rgb) < 0:
            warnings.append(f"{name} has negative components; they are clamped to 0")
            setattr(desc, attr_name, tuple(max(c, 0.0) for c in rgb))
    if abs(desc.anisotropy) > MAX_ANISOTROPY:
        warnings.append(f"input anisotropy {desc.anisotropy:g} is outside (-1, 1); "
                        f"clamped to {math.copysign(MAX_ANISOTROPY, desc.anisotropy):g}")
        desc.anisotropy = math.copysign(MAX_ANISOTROPY, desc.anisotropy)
    return ShaderReading(desc, fields, explicit, warnings, varying)


def volume_shader_of(material: UsdShade.Material) -> tuple[UsdShade.Shader | None, str | None]:
    """The material's volume shader, or (None, why)."""
    source = material.ComputeVolumeSource(RENDER_CONTEXT)
    shader = source[0] if source else None
    if not shader:
        return None, "has no volume output (outputs:volume)"
    shader_id = str(shader.GetShaderId() or "")
    if shader_id != SHADER_ID:
        return None, (f"volume shader {shader.GetPath()} is {shader_id or 'of no known id'}, "
                      f"not {SHADER_ID}")
    return shader, None


class VolumeAdapter:
    """The UsdVol adapter of one core scene (one StageDelegate.populate)."""

    def __init__(self, stage: Usd.Stage, color: ColorManager,
                 problem: Callable[[str, str | None, bool], None],
                 binding_purposes: list[str]):
        self.stage = stage
        self.color = color
        self.problem = problem
        self.binding_purposes = binding_purposes
        self.records: list[VolumeRecord] = []
        # Volumes skipped on this frame, with what they named: a sequence with one bad
        # frame must come back on the next frame (needs_rebuild looks at these too).
        self.skipped: list[tuple[Usd.Prim, tuple]] = []
        self._blackbody_set = False
        self._updates_in_place = False  # set once a sink that can replace volumes is seen

    # -- populate -----------------------------------------------------------------------

    def add(self, sink: Any, prim: Usd.Prim, time: Usd.TimeCode, xform: np.ndarray,
            prim_id: int, xform_varies: bool) -> VolumeRecord | None:
        """Add one Volume prim to the sink; None if it is skipped (the problem is
        reported)."""
        if not accepts_volumes(sink):
            self.problem("volumes are not supported by this scene sink; volume ignored",
                         str(prim.GetPath()), False)
            return None
        self._updates_in_place = hasattr(sink, "set_volume")
        signature = self._signature(prim, time, _frame_of(time, self.stage))
        record = self._add(sink, prim, time, xform, prim_id, xform_varies, signature)
        if record is not None:
            record.prim_id = prim_id
        if record is None:
            self.skipped.append((prim, signature))
        return record

    def _add(self, sink: Any, prim: Usd.Prim, time: Usd.TimeCode, xform: np.ndarray,
             prim_id: int, xform_varies: bool, signature: tuple) -> VolumeRecord | None:
        desc = self._describe(sink, prim, time, xform, prim_id)
        if desc is None:
            return None
        volume_id = sink.add_volume(desc)
        record = VolumeRecord(volume_id, prim, str(prim.GetPath()), desc.xform, xform_varies,
                              signature, self._local_bounds(desc, prim, time))
        self.records.append(record)
        return record

    def _describe(self, sink: Any, prim: Usd.Prim, time: Usd.TimeCode, xform: np.ndarray,
                  prim_id: int) -> VolumeDesc | None:
        """The core's description of a Volume at `time` (grids loaded through the sink);
        None when it cannot render (the problem is reported)."""
        path = str(prim.GetPath())
        reading = self._shader(prim, time)
        for warning in reading.warnings:
            self.problem(warning, path, False)
        fields = UsdVol.Volume(prim).GetFieldPaths()
        frame = _frame_of(time, self.stage)
        field_names = {str(k) for k in fields}
        for name in sorted(field_names):
            if name in VELOCITY_FIELDS:
                self.problem(f"field:{name} is a velocity field: motion blur from velocity "
                             "is not supported; ignored", path, False)
        desc = VolumeDesc(shader=reading.desc, xform=np.asarray(xform, dtype=np.float64),
                          prim_id=prim_id)
        wanted = self._wanted_fields(reading, field_names, path)
        if wanted is None:
            return None
        for role, name in wanted.items():
            try:
                ref = self._field_ref(prim, name, fields[name], time, frame, role)
                grid = self._load(sink, ref, role, path)
            except FieldError as error:
                skipped = role == "density"
                consequence = "volume skipped" if skipped else \
                    f"the volume is rendered without its {role} field"
                self.problem(f"{error}; {consequence}", path, skipped)
                if skipped:
                    return None
                continue
            setattr(desc, role, grid)
        if desc.density is None:
            bounds = self._extent(prim, time)
            if bounds is None:
                self.problem("volume has no density field and no extent to fill with the "
                             "constant density; volume skipped", path, True)
                return None
            desc.bounds = bounds
        emits = max(desc.shader.emission) > 0 or (desc.temperature is not None
                                                  and desc.shader.blackbody > 0)
        if emits and max(desc.shader.absorption) <= 0:
            self.problem("the shader emits but absorptionColor is 0: a medium emits "
                         "sigma_a x Le (docs/volumes.md), so this volume emits nothing; "
                         "give it absorption", path, False)
        if desc.temperature is not None and desc.shader.blackbody > 0 and not self._blackbody_set:
            sink.set_blackbody_table(blackbody_table(self.color), BLACKBODY_MAX_KELVIN)
            self._blackbody_set = True
        return desc

    def _shader(self, prim: Usd.Prim, time: Usd.TimeCode) -> ShaderReading:
        from renderer.delegate.materials import bound_material

        material = bound_material(prim, self.binding_purposes)
        if not material:
            return default_shader()
        shader, why = volume_shader_of(material)
        if shader is None:
            reading = default_shader()
            reading.warnings.append(f"material {material.GetPath()} {why}; the default "
                                    "volume (density field, white, isotropic) is used")
            return reading
        return read_volume_shader(shader, time, self.color)

    def _wanted_fields(self, reading: ShaderReading, available: set[str],
                       path: str) -> dict[str, str] | None:
        """role -> field relationship name, for the fields this shader reads."""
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
                self.problem(f"the volume has no field:{name} to read density from (it has "
                             f"{listing}); set the shader's densityField to one of them; "
                             "volume skipped", path, True)
                return None
            elif role in reading.explicit:
                self.problem(f"the volume has no field:{name} for {role} (it has {listing}); "
                             f"the volume is rendered without a {role} field", path, False)
        return wanted

    def _field_ref(self, volume: Usd.Prim, name: str, target: Sdf.Path, time: Usd.TimeCode,
                   frame: float, role: str) -> FieldRef:
        asset_prim = self.stage.GetPrimAtPath(target)
        where = f"field:{name} ({role})"
        if not asset_prim:
            raise FieldError(f"{where}: target {target} does not exist")
        if not asset_prim.IsA(UsdVol.OpenVDBAsset):
            raise FieldError(f"{where}: {target} is a {asset_prim.GetTypeName() or 'typeless'} "
                             "prim; only OpenVDBAsset fields are supported")
        asset = UsdVol.OpenVDBAsset(asset_prim)
        file, authored = resolve_file(asset.GetFilePathAttr(), time, frame)
        grid = str(asset.GetFieldNameAttr().Get(time) or "") or name
        data_type = str(asset.GetFieldDataTypeAttr().Get(time) or "")
        index_attr = asset.GetFieldIndexAttr()
        index = int(index_attr.Get(time)) if index_attr.HasAuthoredValue() else -1
        ref = FieldRef(name, str(target), file, authored, grid, data_type, index)
        where = self._where(ref, role)
        if not file:
            raise FieldError(f"{where}: filePath is not authored at this time")
        if not Path(file).is_file():
            authored_note = "" if authored == file else f" (filePath @{authored}@)"
            raise FieldError(f"{where}: the file does not exist{authored_note}")
        if data_type:
            expected = _VECTOR_DATA_TYPES if role in VECTOR_ROLES else _SCALAR_DATA_TYPES
            if data_type not in expected:
                raise FieldError(f"{where}: fieldDataType is {data_type!r} but {role} needs "
                                 f"{'a vector (float3)' if role in VECTOR_ROLES else 'a scalar (float)'} grid")
        return ref

    @staticmethod
    def _where(ref: FieldRef, role: str) -> str:
        return f"field:{ref.name} ({role}, OpenVDBAsset {ref.asset}, grid {ref.grid!r} in {ref.file})"

    def _load(self, sink: Any, ref: FieldRef, role: str, volume: str) -> Any:
        where = self._where(ref, role)
        try:
            grid = sink.load_grid(ref.file, ref.grid, ref.index)
        except FileNotFoundError as error:
            raise FieldError(f"{where}: the file cannot be opened ({error})") from None
        except KeyError as error:
            detail = error.args[0] if error.args else str(error)
            raise FieldError(f"{where}: no such grid in the file ({detail})") from None
        except ValueError as error:
            raise FieldError(f"{where}: {error}") from None
        except RuntimeError as error:  # OpenVDB I/O errors: a corrupt or truncated file
            raise FieldError(f"{where}: cannot be read ({error})") from None
        value_type = getattr(grid, "value_type", None)
        expected = "vec3" if role in VECTOR_ROLES else "float"
        if value_type is not None and str(value_type) != expected:
            raise FieldError(f"{where}: the grid holds {value_type} values; {role} needs "
                             f"a {expected} grid")
        if getattr(grid, "active_voxels", 1) == 0:
            raise FieldError(f"{where}: the grid is empty (no active voxels)")
        nans = int(getattr(grid, "nan_voxels", 0) or 0)
        if nans:
            # The core has already made them inactive (empty); say so, once per field.
            self.problem(f"{where}: {nans} NaN voxel(s) are treated as empty", volume, False)
        return grid

    def _extent(self, prim: Usd.Prim, time: Usd.TimeCode):
        extent = UsdGeom.Boundable(prim).GetExtentAttr().Get(time)
        if extent is None or len(extent) != 2:
            return None
        lo, hi = extent
        if any(hi[i] < lo[i] for i in range(3)):
            return None
        return (tuple(float(v) for v in lo), tuple(float(v) for v in hi))

    def _local_bounds(self, desc: VolumeDesc, prim: Usd.Prim, time: Usd.TimeCode):
        box = desc.bounds
        if box is None and desc.density is not None:
            box = getattr(desc.density, "world_bounds", None)  # the grid's space is local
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
        for target in UsdVol.Volume(prim).GetFieldPaths().values():
            asset = UsdVol.OpenVDBAsset(self.stage.GetPrimAtPath(target))
            if not asset:
                continue
            attr = asset.GetFilePathAttr()
            if attr.ValueMightBeTimeVarying():
                return True
            value = attr.Get()
            if value is not None and expand_sequence_path(value.path, 0.0) != value.path:
                return True
        return self._shader_varies(prim)

    def _shader_varies(self, prim: Usd.Prim) -> bool:
        from renderer.delegate.materials import bound_material

        material = bound_material(prim, self.binding_purposes)
        if not material:
            return False
        shader, _ = volume_shader_of(material)
        if shader is None:
            return False
        for shader_input in shader.GetInputs():
            sources = shader_input.GetValueProducingAttributes()
            attr = sources[0] if sources else shader_input.GetAttr()
            if attr.ValueMightBeTimeVarying():
                return True
        return False

    def needs_rebuild(self, time: Usd.TimeCode) -> bool:
        """Whether the scene must be rebuilt for `time`: a volume skipped so far could now
        be added, or (with a sink that cannot replace volumes) a held volume's files, grids
        or shader differ. Held volumes are otherwise refilled in place by `update`."""
        frame = _frame_of(time, self.stage)
        held = list(self.skipped)
        if not self._updates_in_place:
            held += [(r.prim, r.signature) for r in self.records]
        for prim, signature in held:
            if not self._might_change(prim):
                continue
            if self._signature(prim, time, frame) != signature:
                return True
        return False

    def _signature(self, prim: Usd.Prim, time: Usd.TimeCode, frame: float) -> tuple:
        reading = self._shader(prim, time)
        fields = UsdVol.Volume(prim).GetFieldPaths()
        refs = []
        wanted = self._wanted_fields_quiet(reading, {str(k) for k in fields})
        for role, name in wanted.items():
            asset = UsdVol.OpenVDBAsset(self.stage.GetPrimAtPath(fields[name]))
            if not asset:
                continue
            file, _ = resolve_file(asset.GetFilePathAttr(), time, frame)
            grid = str(asset.GetFieldNameAttr().Get(time) or "") or name
            refs.append((role, file, grid))
        return (tuple(sorted(refs)), dataclasses.astuple(reading.desc))

    def _wanted_fields_quiet(self, reading: ShaderReading, available: set[str]) -> dict[str, str]:
        problem, self.problem = self.problem, lambda *args: None
        try:
            return self._wanted_fields(reading, available, "") or {}
        finally:
            self.problem = problem

    def update(self, sink: Any, xf: UsdGeom.XformCache,
               frame_problem: Callable[[str, str | None, bool], None] | None = None) -> int:
        """Refill the volumes whose files, grids or shader changed (the next frame of a VDB
        sequence) and move those whose transform changed; returns how many changed.
        Problems met while refilling belong to this frame: they go to `frame_problem`."""
        moved = 0
        time = xf.GetTime()
        frame = _frame_of(time, self.stage)
        session_problem = self.problem
        if frame_problem is not None:
            self.problem = frame_problem
        try:
            moved += self._refill(sink, xf, time, frame)
        finally:
            self.problem = session_problem
        for record in self.records:
            if not record.xform_varies:
                continue
            xform = np.array(xf.GetLocalToWorldTransform(record.prim), dtype=np.float64)
            if not np.array_equal(xform, record.xform):
                record.xform = xform
                sink.set_volume_transform(record.volume_id, xform)
                moved += 1
        return moved

    def _refill(self, sink: Any, xf: UsdGeom.XformCache, time: Usd.TimeCode, frame: float) -> int:
        refilled = 0
        if hasattr(sink, "set_volume"):
            for record in self.records:
                if not self._might_change(record.prim):
                    continue
                signature = self._signature(record.prim, time, frame)
                if signature == record.signature:
                    continue
                xform = np.array(xf.GetLocalToWorldTransform(record.prim), dtype=np.float64)
                desc = self._describe(sink, record.prim, time, xform, record.prim_id)
                sink.set_volume(record.volume_id, desc)  # None: empty until a later frame
                record.signature = signature
                record.xform = xform
                if desc is not None:
                    record.local_bounds = self._local_bounds(desc, record.prim, time)
                refilled += 1
        return refilled

    def world_bounds(self) -> list[tuple[np.ndarray, np.ndarray]]:
        from renderer.delegate.scene import transform_bounds

        boxes = []
        for record in self.records:
            box = transform_bounds(record.local_bounds, record.xform)
            if box is not None:
                boxes.append(box)
        return boxes


def is_volume(prim: Usd.Prim) -> bool:
    return prim.IsA(UsdVol.Volume)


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


__all__ = [
    "SHADER_ID",
    "GridRecord",
    "VolumeAdapter",
    "VolumeDesc",
    "VolumeRecordingSink",
    "VolumeShaderDesc",
    "blackbody_table",
    "expand_sequence_path",
    "is_volume",
    "read_volume_shader",
    "register_shader_definitions",
    "resolve_file",
    "shader_defaults",
]
