"""The TesseraVolume shader: its Sdr definition, and its inputs read as constants.

A Volume's material names its volume shader with `outputs:volume` (for the `tessera`
render context, else the universal one). The `TesseraVolume` shader
(schemas/tessera/shaders/shaderDefs.usda, docs/volumes.md) names the fields it reads
with string inputs (`densityField = "density"` reads `field:density`); its other inputs
are constants, in the rendering color space once read. A Volume without a material is
the default medium: density from `field:density`, white scattering, isotropic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from tessera.renderer._usd import SCHEMA_PLUGIN_DIR, Sdr, Usd, UsdShade
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.records import VolumeShaderDesc

RENDER_CONTEXT = "tessera"
SHADER_ID = "TesseraVolume"
SHADER_DEFINITIONS = SCHEMA_PLUGIN_DIR / "shaders" / "shaderDefs.usda"
# Henyey-Greenstein g is kept inside (-1, 1): |g| = 1 is a delta phase function that the
# phase sampling divides by zero on.
MAX_ANISOTROPY = 0.999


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
    desc.emission = (emission_color[0] * emission_scale, emission_color[1] * emission_scale,
                     emission_color[2] * emission_scale)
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


def shader_varies(shader: UsdShade.Shader) -> bool:
    """Whether any input of the shader (through interface connections) might vary."""
    for shader_input in shader.GetInputs():
        sources = shader_input.GetValueProducingAttributes()
        attr = sources[0] if sources else shader_input.GetAttr()
        if attr.ValueMightBeTimeVarying():
            return True
    return False
