"""MaterialX types and values as USD ones, as OpenUSD's usdMtlx maps them
(pxr/usd/usdMtlx/utils.cpp, UsdMtlxGetUsdType / UsdMtlxGetUsdValue).

A MaterialX type with no USD counterpart (BSDF, EDF, a custom struct...) becomes a
`token` attribute whose `renderType` names the MaterialX type, as usdMtlx does.
"""

from __future__ import annotations

from typing import Any

import MaterialX as mx

from tessera.renderer._usd import Gf, Sdf

_N = Sdf.ValueTypeNames

# MaterialX type -> Sdf value type (usdMtlx's table, same entries).
USD_TYPES: dict[str, Sdf.ValueTypeName] = {
    "boolean": _N.Bool,
    "color2array": _N.Float2Array,
    "color2": _N.Float2,
    "color3array": _N.Color3fArray,
    "color3": _N.Color3f,
    "color4array": _N.Color4fArray,
    "color4": _N.Color4f,
    "filename": _N.Asset,
    "floatarray": _N.FloatArray,
    "float": _N.Float,
    "geomnamearray": _N.StringArray,
    "geomname": _N.String,
    "integerarray": _N.IntArray,
    "integer": _N.Int,
    "matrix33": _N.Matrix3d,
    "matrix44": _N.Matrix4d,
    "stringarray": _N.StringArray,
    "string": _N.String,
    "surfaceshader": _N.Token,
    "vector2array": _N.Float2Array,
    "vector2": _N.Float2,
    "vector3array": _N.Float3Array,
    "vector3": _N.Float3,
    "vector4array": _N.Float4Array,
    "vector4": _N.Float4,
}

_RESOLVED_TYPES = ("filename", "geomname")
SHADER_TYPES = ("surfaceshader", "displacementshader", "volumeshader", "lightshader")

_VECTORS = {
    mx.Color3: Gf.Vec3f, mx.Color4: Gf.Vec4f, mx.Vector2: Gf.Vec2f,
    mx.Vector3: Gf.Vec3f, mx.Vector4: Gf.Vec4f,
}


def usd_type(mtlx_type: str) -> Sdf.ValueTypeName | None:
    """The Sdf type of a MaterialX type, or None (then: token + renderType)."""
    return USD_TYPES.get(mtlx_type)


def _usd_value(value_string: str, mtlx_type: str) -> Any:
    if not value_string:
        return None
    try:
        value = mx.Value.createValueFromStrings(value_string, mtlx_type)
    except Exception:  # MaterialX raises its own type errors for malformed strings
        return None
    if value is None:
        return None
    data = value.getData()
    if isinstance(data, str):
        return Sdf.AssetPath(data) if mtlx_type == "filename" else data
    if isinstance(data, (bool, int, float)):
        return data
    for mx_type, gf_type in _VECTORS.items():
        if isinstance(data, mx_type):
            return gf_type(*data.asTuple())
    if isinstance(data, mx.Matrix33):
        return Gf.Matrix3d(*[data[r, c] for r in range(3) for c in range(3)])
    if isinstance(data, mx.Matrix44):
        return Gf.Matrix4d(*[data[r, c] for r in range(4) for c in range(4)])
    if isinstance(data, (list, tuple)):
        return list(data)
    return None


def usd_value(element: mx.ValueElement, attribute: str = "value") -> Any:
    """The USD value of a value element's `value` (None when it has none or it does not
    parse). Filenames and geomnames are resolved first, so the element's active
    `fileprefix` / `geomprefix` is applied (MaterialX StringResolver), as in usdMtlx."""
    text = element.getAttribute(attribute)
    mtlx_type = element.getType()
    if text and mtlx_type in _RESOLVED_TYPES:  # MaterialX StringResolver::isResolvedType
        text = element.createStringResolver().resolve(text, mtlx_type)
    return _usd_value(text, mtlx_type)


def packed_values(text: str, mtlx_type: str) -> list[Any]:
    """A `valuecurve` string: comma-separated values of a non-array type ([] when any
    fails; usdMtlx's UsdMtlxGetPackedUsdValues)."""
    if mtlx_type.endswith("array"):
        return []
    values = [_usd_value(part.strip(), mtlx_type) for part in text.split(",")]
    return [] if any(v is None for v in values) else values


def split_string_array(text: str) -> list[str]:
    return [part.strip() for part in text.split(",")] if text else []


__all__ = ["SHADER_TYPES", "USD_TYPES", "packed_values", "split_string_array", "usd_type", "usd_value"]
