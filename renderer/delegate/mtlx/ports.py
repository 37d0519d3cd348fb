"""Inputs and outputs of translated MaterialX elements, authored as usdMtlx authors them
(reader.cpp: _MakeInput, _CopyValue, _SetColorSpace, _TypeSupportsColorSpace,
_SetUIAttributes, _AddOutput, _AddShaderOutput)."""

from __future__ import annotations

import os
from collections.abc import Callable

import MaterialX as mx

from tessera.renderer._usd import Sdf, UsdShade
from tessera.renderer.delegate.mtlx.library import node_definition
from tessera.renderer.delegate.mtlx.values import SHADER_TYPES, packed_values, usd_type, usd_value

Warn = Callable[[str], None]


def usd_name(name: str) -> str:
    """A MaterialX name as a USD name (a namespace colon becomes "__", as usdMtlx)."""
    return name.replace(":", "__", 1)


def make_input(connectable: UsdShade.ConnectableAPI, element: mx.TypedElement) -> UsdShade.Input | None:
    mtlx_type = element.getType()
    if not mtlx_type:
        return None
    sdf_type = usd_type(mtlx_type)
    usd_input = connectable.CreateInput(usd_name(element.getName()), sdf_type or Sdf.ValueTypeNames.Token)
    if sdf_type is None:
        usd_input.SetRenderType(mtlx_type)
    return usd_input


def _color_space_differs(element: mx.ValueElement) -> bool:
    active = element.getActiveColorSpace()
    return bool(active) and active != element.getDocument().getActiveColorSpace()


def _type_has_color_space(element: mx.ValueElement) -> bool:
    """Colour inputs, and filenames of image nodes with a colour output."""
    mtlx_type = element.getType()
    if mtlx_type in ("color3", "color4"):
        return True
    if mtlx_type == "filename":
        parent = element.getParent()
        nodedef = node_definition(parent) if isinstance(parent, mx.Node) else None
        if nodedef is not None:
            return any(o.getType() in ("color3", "color4") for o in nodedef.getOutputs())
    return False


def repeated_prefix(element: mx.ValueElement, value, warn: Warn):
    """A filename whose value already starts with its active `fileprefix`, written for
    usdMtlx before 2022 (which ignored the prefix; usd-wg's MaterialXTest brass is one):
    when the prefixed file does not exist and the value alone names one that does, the
    value alone is read, with a warning. Any other value is returned as it is."""
    prefix, raw = element.getActiveFilePrefix(), element.getValueString()
    source = element.getDocument().getSourceUri()
    if value is None or not prefix or not raw.startswith(prefix) or not source:
        return value
    folder = os.path.dirname(source)
    if os.path.exists(os.path.join(folder, value.path)) or not os.path.isfile(os.path.join(folder, raw)):
        return value
    warn(f"{source}: input '{element.getNamePath()}': {value.path} (fileprefix '{prefix}' + value) does not exist "
         f"but {raw} does: the value repeats the prefix (as written for usdMtlx before 2022); "
         f"{raw} is read")
    return Sdf.AssetPath(raw)


def copy_value(usd_input: UsdShade.Input, element: mx.ValueElement, warn: Warn) -> None:
    value = usd_value(element)
    if element.getType() == "filename":
        value = repeated_prefix(element, value, warn)
    if value is not None:
        usd_input.Set(value)
    curve, value_range = element.getAttribute("valuecurve"), element.getAttribute("valuerange")
    if curve and value_range:
        values = packed_values(curve, element.getType())
        bounds = packed_values(value_range, "integer")
        where = element.getNamePath()
        if not values:
            warn(f"cannot parse valuecurve '{curve}' on '{where}'; ignored")
        elif len(bounds) != 2 or bounds[1] < bounds[0]:
            warn(f"malformed valuerange '{value_range}' on '{where}'; ignored")
        elif len(values) != bounds[1] - bounds[0] + 1:
            warn(f"valuerange {value_range} does not match the valuecurve's {len(values)} values "
                 f"on '{where}'; ignored")
        else:
            for frame, sample in enumerate(values, start=bounds[0]):
                usd_input.Set(sample, frame)
    if _color_space_differs(element) and _type_has_color_space(element):
        usd_input.GetAttr().SetColorSpace(element.getActiveColorSpace())


def set_ui(usd_input: UsdShade.Input, element: mx.Element) -> None:
    attr = usd_input.GetAttr()
    if text := element.getAttribute("helptext"):
        attr.SetDocumentation(text)
    if enums := element.getAttribute("enum"):
        attr.SetMetadata("allowedTokens", [e.strip() for e in enums.split(",") if e.strip()])
    if folder := element.getAttribute("uifolder"):
        attr.SetDisplayGroup(folder.replace("/", ":"))
    if name := element.getAttribute("uiname"):
        attr.SetDisplayName(name)
    if doc := element.getAttribute("doc"):
        attr.SetDocumentation(doc)


def _shader_context(element: mx.TypedElement) -> str:
    """The `context` of a type whose typedef (in the element's own document, as usdMtlx
    looks it up) has semantic="shader"; "" otherwise."""
    typedef = element.getDocument().getTypeDef(element.getType())
    if typedef is not None and typedef.getAttribute("semantic") == "shader":
        return typedef.getAttribute("context")
    return ""


def make_output(connectable: UsdShade.ConnectableAPI, element: mx.TypedElement,
                shader_only: bool = False) -> UsdShade.Output:
    """A graph node's or nodegraph's output (_AddOutput): shader-semantic types are tokens."""
    mtlx_type = element.getType()
    context = _shader_context(element)
    render_type = ""
    if context or shader_only or mtlx_type in SHADER_TYPES:
        sdf_type = Sdf.ValueTypeNames.Token
    else:
        sdf_type = usd_type(mtlx_type)
        if sdf_type is None:
            sdf_type, render_type = Sdf.ValueTypeNames.Token, mtlx_type
    output = connectable.CreateOutput(usd_name(element.getName()), sdf_type)
    if render_type:
        output.SetRenderType(render_type)
    return output


def make_shader_output(connectable: UsdShade.ConnectableAPI, element: mx.TypedElement) -> UsdShade.Output | None:
    """A material shader's terminal output (_AddShaderOutput): surface, displacement,
    volume or light; other typed outputs are not terminals."""
    mtlx_type = element.getType()
    context = _shader_context(element)
    token = Sdf.ValueTypeNames.Token
    for terminal, shader_type in (("surface", "surfaceshader"), ("displacement", "displacementshader"),
                                  ("volume", "volumeshader"), ("light", "lightshader")):
        if context == terminal or mtlx_type == shader_type:
            return connectable.CreateOutput(terminal, token)
    if context:
        return connectable.CreateOutput(mtlx_type, token)
    return None


__all__ = ["copy_value", "make_input", "make_output", "make_shader_output", "set_ui", "usd_name"]
