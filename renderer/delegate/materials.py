"""UsdShade materials: binding resolution and UsdPreviewSurface as constants.

Binding: the RenderSettings' `materialBindingPurposes` are tried in order (`full`,
`preview`, and `""` or `"allPurpose"` for the allPurpose binding); each purpose takes only
bindings of that purpose (an allPurpose binding counts only where allPurpose is listed),
so the list means exactly what UsdRender says. GeomSubsets of family `materialBind` give
per-face materials.

Surface: the material's `surface` output for the `tessera` render context, else the
universal one. A UsdPreviewSurface shader's inputs are read as constants through
interface connections (UsdShade value-producing attributes). Inputs driven by a
`UsdPrimvarReader` of `displayColor` make the material use the mesh's vertex colors;
inputs driven by a `UsdUVTexture` use the texture's average color (times its scale
plus bias), since textures are not sampled yet, and say so in a warning. Any other shader
is replaced by the displayColor fallback material, with a warning naming the prim.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import OpenImageIO as oiio

from tessera.renderer import sandbox
from tessera.renderer._usd import Sdf, Usd, UsdGeom, UsdShade
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.records import MaterialDesc

RENDER_CONTEXT = "tessera"
# UsdPreviewSurface input -> (MaterialDesc field, is a color)
PREVIEW_INPUTS: dict[str, tuple[str, bool]] = {
    "diffuseColor": ("diffuse_color", True),
    "emissiveColor": ("emissive_color", True),
    "useSpecularWorkflow": ("use_specular_workflow", False),
    "specularColor": ("specular_color", True),
    "metallic": ("metallic", False),
    "roughness": ("roughness", False),
    "clearcoat": ("clearcoat", False),
    "clearcoatRoughness": ("clearcoat_roughness", False),
    "opacity": ("opacity", False),
    "opacityThreshold": ("opacity_threshold", False),
    "ior": ("ior", False),
    "normal": ("normal", False),
}
IGNORED_INPUTS = {"displacement", "occlusion"}
_TEXTURE_CHANNELS = {"r": 0, "g": 1, "b": 2, "a": 3}


@dataclass
class ResolvedMaterial:
    """A material ready for the core, with what it needs from the mesh."""

    key: str  # cache key: USD path or a fallback's description
    desc: MaterialDesc
    path: str | None  # the USD Material prim, None for fallbacks
    warnings: list[str] = field(default_factory=list)
    time_varying: list[Usd.Attribute] = field(default_factory=list)


def binding_purpose(purpose: str) -> str:
    """A `materialBindingPurposes` entry as a UsdShade material purpose. UsdShade's
    `allPurpose` token is the empty token (UsdShadeTokens->allPurpose); Houdini writes the
    token's name, `"allPurpose"`, which names no binding of its own and means the same."""
    return "" if purpose == "allPurpose" else purpose


def bound_material(prim: Usd.Prim, purposes: list[str]) -> UsdShade.Material | None:
    """The material bound to `prim` for the first purpose in `purposes` that has one.

    Each purpose is resolved by UsdShade's ComputeBoundMaterial (ancestors, collections,
    binding strength). For a named purpose it falls back to the allPurpose binding; that
    fallback counts only where `""` comes in the list, so `["full"]` ignores allPurpose
    bindings and `["preview", "full", ""]` prefers a full binding to an allPurpose one."""
    api = UsdShade.MaterialBindingAPI(prim)
    for purpose in map(binding_purpose, purposes):
        material, relationship = api.ComputeBoundMaterial(purpose or UsdShade.Tokens.allPurpose)
        if material and _relationship_purpose(relationship) == purpose:
            return material
    return None


def _relationship_purpose(relationship: Usd.Relationship) -> str:
    if not relationship:
        return ""
    if ":collection:" in relationship.GetName():
        return str(UsdShade.MaterialBindingAPI.CollectionBinding(relationship).GetMaterialPurpose())
    return str(UsdShade.MaterialBindingAPI.DirectBinding(relationship).GetMaterialPurpose())


def material_subsets(prim: Usd.Prim) -> list[UsdGeom.Subset]:
    """GeomSubsets of the `materialBind` family, when the mesh has them."""
    if not prim.IsA(UsdGeom.Imageable):
        return []
    return list(UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets())


class MaterialReader:
    """Turns USD materials into MaterialDescs; one per material path (cached)."""

    def __init__(self, color: ColorManager, file: str):
        self.color = color
        self.file = file
        self._cache: dict[str, ResolvedMaterial] = {}
        self._texture_average: dict[tuple[str, str], tuple[float, ...] | None] = {}

    # -- fallbacks ----------------------------------------------------------------------

    def display_color_material(self, constant_color: tuple[float, float, float] | None,
                               opacity: float | None) -> ResolvedMaterial:
        """The displayColor/displayOpacity fallback: a constant color (already in the
        rendering space) or the mesh's vertex colors when `constant_color` is None."""
        desc = MaterialDesc(opacity=1.0 if opacity is None else float(opacity))
        if constant_color is None:
            desc.use_vertex_color = True
            key = f"fallback:vertex:{desc.opacity}"
        else:
            desc.diffuse_color = tuple(float(c) for c in constant_color)
            key = f"fallback:{desc.diffuse_color}:{desc.opacity}"
        return ResolvedMaterial(key, desc, None)

    # -- UsdPreviewSurface --------------------------------------------------------------

    def read(self, material: UsdShade.Material, time: Usd.TimeCode) -> ResolvedMaterial | None:
        """The material at a time; None when its surface is not a UsdPreviewSurface
        (the caller uses the fallback and reports the warning in `last_warning`)."""
        path = str(material.GetPath())
        cached = self._cache.get(path)
        if cached is not None:
            return cached
        shader = self._surface_shader(material)
        if shader is None:
            return None
        desc = MaterialDesc()
        warnings: list[str] = []
        varying: list[Usd.Attribute] = []
        for shader_input in shader.GetInputs():
            name = shader_input.GetBaseName()
            if name in IGNORED_INPUTS:
                if shader_input.HasConnectedSource() or shader_input.GetAttr().HasAuthoredValue():
                    warnings.append(f"input {name} is ignored (not supported)")
                continue
            if name not in PREVIEW_INPUTS:
                continue
            field_name, is_color = PREVIEW_INPUTS[name]
            value = self._input_value(shader_input, time, is_color, desc, warnings, varying)
            if value is None:
                continue
            if field_name in ("use_specular_workflow",):
                value = bool(int(value))
            elif isinstance(value, tuple):
                value = tuple(float(v) for v in value)
            else:
                value = float(value)
            setattr(desc, field_name, value)
        if desc.use_vertex_color:
            pass  # diffuse from the mesh's displayColor (already converted)
        resolved = ResolvedMaterial(path, desc, path, warnings, varying)
        self._cache[path] = resolved
        return resolved

    def _surface_shader(self, material: UsdShade.Material) -> UsdShade.Shader | None:
        self.last_warning = None
        # The tessera-context output when authored, else the universal one.
        output = material.ComputeSurfaceSource(RENDER_CONTEXT)
        shader = output[0] if output else None
        if not shader:
            self.last_warning = "material has no surface shader; the displayColor fallback is used"
            return None
        shader_id = shader.GetShaderId()
        if shader_id != "UsdPreviewSurface":
            self.last_warning = (
                f"shader {shader.GetPath()} is {shader_id or 'of no known id'!s}, not "
                "UsdPreviewSurface; the displayColor fallback is used")
            return None
        return shader

    def _input_value(self, shader_input: UsdShade.Input, time: Usd.TimeCode, is_color: bool,
                     desc: MaterialDesc, warnings: list[str], varying: list[Usd.Attribute]):
        """Constant value of a shader input, following interface connections."""
        name = shader_input.GetBaseName()
        sources = shader_input.GetValueProducingAttributes()
        attr = sources[0] if sources else shader_input.GetAttr()
        if UsdShade.Utils.GetBaseNameAndType(attr.GetName())[1] == UsdShade.AttributeType.Output:
            upstream = UsdShade.Shader(attr.GetPrim())
            return self._upstream_value(upstream, attr, name, time, is_color, desc, warnings)
        value = attr.Get(time)
        if value is None:
            return None
        if attr.ValueMightBeTimeVarying():
            varying.append(attr)
        if is_color:
            return self.color.attribute_color(attr, value)
        if isinstance(value, (tuple, list)) or hasattr(value, "__len__"):
            return tuple(float(v) for v in value)
        return value

    def _upstream_value(self, upstream: UsdShade.Shader, output_attr: Usd.Attribute,
                        input_name: str, time: Usd.TimeCode, is_color: bool,
                        desc: MaterialDesc, warnings: list[str]):
        shader_id = str(upstream.GetShaderId() or "")
        if shader_id.startswith("UsdPrimvarReader"):
            primvar = upstream.GetInput("varname")
            varname = primvar.Get(time) if primvar else None
            if input_name == "diffuseColor" and str(varname or "") == "displayColor":
                desc.use_vertex_color = True
                return None
            fallback = upstream.GetInput("fallback")
            warnings.append(
                f"input {input_name} reads primvar {varname!r}: only displayColor into "
                "diffuseColor is supported; the reader's fallback value is used")
            value = fallback.Get(time) if fallback else None
            if value is None:
                return None
            if is_color:
                return self.color.to_rendering(value)
            return value if not hasattr(value, "__len__") else tuple(value)
        if shader_id == "UsdUVTexture":
            return self._texture_value(upstream, output_attr, input_name, time, is_color, warnings)
        warnings.append(f"input {input_name} is connected to an unsupported shader "
                        f"{upstream.GetPath()} ({shader_id or 'no id'}); its default is used")
        return None

    def _texture_value(self, texture: UsdShade.Shader, output_attr: Usd.Attribute,
                       input_name: str, time: Usd.TimeCode, is_color: bool,
                       warnings: list[str]):
        """A UsdUVTexture read as its average color (scale * average + bias)."""
        output = UsdShade.Utils.GetBaseNameAndType(output_attr.GetName())[0]
        file_input = texture.GetInput("file")
        asset = file_input.Get(time) if file_input else None
        path = (asset.resolvedPath or _anchored(file_input.GetAttr(), asset.path, time)) \
            if isinstance(asset, Sdf.AssetPath) else ""

        def vec4(name: str, default: tuple[float, ...]) -> tuple[float, ...]:
            i = texture.GetInput(name)
            v = i.Get(time) if i else None
            return default if v is None else tuple(float(x) for x in v)

        scale = vec4("scale", (1.0, 1.0, 1.0, 1.0))
        bias = vec4("bias", (0.0, 0.0, 0.0, 0.0))
        average = self._average(path, texture, time) if path else None
        if average is None:
            warnings.append(f"input {input_name}: texture {path or '(no file)'} cannot be read; "
                            "the texture's fallback value is used")
            average = vec4("fallback", (0.0, 0.0, 0.0, 1.0))
        else:
            warnings.append(f"input {input_name}: texture {Path(path).name} is used as its "
                            "average color (texture sampling is not supported yet)")
        value = [average[i] * scale[i] + bias[i] for i in range(4)]
        if output in _TEXTURE_CHANNELS:
            return value[_TEXTURE_CHANNELS[output]]
        return (value[0], value[1], value[2])

    def _average(self, path: str, texture: UsdShade.Shader, time: Usd.TimeCode):
        """The texture's mean RGBA in the rendering space, or None if unreadable."""
        source_input = texture.GetInput("sourceColorSpace")
        source = str(source_input.Get(time) or "auto") if source_input else "auto"
        key = (path, source)
        if key in self._texture_average:
            return self._texture_average[key]
        buf = oiio.ImageBuf(sandbox.check_readable(path, what=f"texture of {texture.GetPath()}"))
        if buf.has_error or buf.spec().width == 0:
            self._texture_average[key] = None
            return None
        spec = buf.spec()
        stats = oiio.ImageBufAlgo.computePixelStats(buf)
        avg = list(stats.avg) + [1.0] * 4
        channels = spec.nchannels
        if channels == 1:
            rgba = [avg[0], avg[0], avg[0], 1.0]
        elif channels == 2:
            rgba = [avg[0], avg[0], avg[0], avg[1]]
        else:
            rgba = avg[:3] + [avg[3] if channels >= 4 else 1.0]
        # UsdUVTexture sourceColorSpace: "raw" passes through, "sRGB" decodes, "auto"
        # decodes 8-bit images (the spec's "sRGB if the image is 8-bit" reading).
        srgb = source == "sRGB" or (source == "auto" and spec.format.basetype in (
            oiio.UINT8, oiio.INT8))
        if srgb:
            # The mean of decoded texels, not the decode of the mean: decode a copy.
            linear = oiio.ImageBufAlgo.colorconvert(buf, "sRGB", "linear")
            if not linear.has_error:
                lstats = oiio.ImageBufAlgo.computePixelStats(linear)
                lavg = list(lstats.avg) + [1.0] * 4
                rgba[:3] = lavg[:3] if channels >= 3 else [lavg[0]] * 3
        if source != "raw":
            rgba[:3] = list(self.color.to_rendering(rgba[:3]))
        result = tuple(float(v) for v in rgba)
        self._texture_average[key] = result
        return result


def _anchored(attr: Usd.Attribute, path: str, time: Usd.TimeCode) -> str:
    """An unresolved asset path anchored to the layer that authored it (not to the
    process's working folder), for the message and the sandbox check."""
    if not path:
        return ""
    stack = attr.GetPropertyStack(time)
    return Sdf.ComputeAssetPathRelativeToLayer(stack[0].layer, path) if stack else path
