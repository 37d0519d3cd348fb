"""The nodes of the UsdPreviewSurface specification (openusd.org, "UsdPreviewSurface
Specification", version 2.5; usd-core's usdShaders/shaderDefs.usda carries the same
definitions and tests/shading checks this table against it): every input with its type
and default, every output with its width.

Widths count float components: float/int 1, float2 2, float3/color3f/normal3f/point3f/
vector3f 3, float4 4; strings, tokens and assets are 0 (not a signal).
"""

from __future__ import annotations

from dataclasses import dataclass

PREVIEW_SURFACE = "UsdPreviewSurface"
UV_TEXTURE = "UsdUVTexture"
TRANSFORM_2D = "UsdTransform2d"
PRIMVAR_READER_PREFIX = "UsdPrimvarReader_"


@dataclass(frozen=True)
class Port:
    name: str
    type: str  # Sdf value type name as the spec writes it
    default: object = None
    # "interfaceOnly" inputs may connect only to Material/NodeGraph inputs (UsdShade
    # connectability); a connection to a node output is a type of bad network.
    interface_only: bool = False

    @property
    def width(self) -> int:
        return type_width(self.type)


@dataclass(frozen=True)
class NodeDef:
    id: str
    inputs: dict[str, Port]
    outputs: dict[str, Port]


_WIDTHS = {
    "float": 1, "int": 1, "half": 1, "double": 1, "bool": 1,
    "float2": 2, "half2": 2, "double2": 2, "texCoord2f": 2, "texCoord2h": 2, "int2": 2,
    "float3": 3, "double3": 3, "half3": 3, "color3f": 3, "color3h": 3, "color3d": 3,
    "normal3f": 3, "normal3h": 3, "normal3d": 3, "point3f": 3, "point3h": 3, "point3d": 3,
    "vector3f": 3, "vector3h": 3, "vector3d": 3, "texCoord3f": 3, "int3": 3,
    "float4": 4, "double4": 4, "half4": 4, "color4f": 4, "color4h": 4, "color4d": 4, "int4": 4,
}


def type_width(type_name: str) -> int:
    """Float components of a value type; 0 for non-signals (string, token, asset, matrix)."""
    return _WIDTHS.get(str(type_name), 0)


def _ports(*ports: Port) -> dict[str, Port]:
    return {p.name: p for p in ports}


_SURFACE = NodeDef(PREVIEW_SURFACE, _ports(
    Port("diffuseColor", "color3f", (0.18, 0.18, 0.18)),
    Port("emissiveColor", "color3f", (0.0, 0.0, 0.0)),
    Port("useSpecularWorkflow", "int", 0, interface_only=True),
    Port("specularColor", "color3f", (0.0, 0.0, 0.0)),
    Port("metallic", "float", 0.0),
    Port("roughness", "float", 0.5),
    Port("clearcoat", "float", 0.0),
    Port("clearcoatRoughness", "float", 0.01),
    Port("opacity", "float", 1.0),
    Port("opacityMode", "token", "transparent", interface_only=True),
    Port("opacityThreshold", "float", 0.0, interface_only=True),
    Port("ior", "float", 1.5),
    Port("normal", "normal3f", (0.0, 0.0, 1.0)),
    Port("displacement", "float", 0.0),
    Port("occlusion", "float", 1.0),
), _ports(Port("surface", "token"), Port("displacement", "token")))

_TEXTURE = NodeDef(UV_TEXTURE, _ports(
    Port("file", "asset", "", interface_only=True),
    # Unconnected, st is the spec's (0, 0): every lookup reads that one texel. Assets
    # connect a UsdPrimvarReader_float2 of "st".
    Port("st", "float2", (0.0, 0.0)),
    Port("wrapS", "token", "useMetadata", interface_only=True),
    Port("wrapT", "token", "useMetadata", interface_only=True),
    Port("fallback", "float4", (0.0, 0.0, 0.0, 1.0)),
    Port("scale", "float4", (1.0, 1.0, 1.0, 1.0), interface_only=True),
    Port("bias", "float4", (0.0, 0.0, 0.0, 0.0), interface_only=True),
    Port("sourceColorSpace", "token", "auto", interface_only=True),
), _ports(Port("r", "float"), Port("g", "float"), Port("b", "float"), Port("a", "float"),
          Port("rgb", "float3")))

_TRANSFORM = NodeDef(TRANSFORM_2D, _ports(
    Port("in", "float2", (0.0, 0.0)),
    Port("rotation", "float", 0.0, interface_only=True),
    Port("scale", "float2", (1.0, 1.0), interface_only=True),
    Port("translation", "float2", (0.0, 0.0), interface_only=True),
), _ports(Port("result", "float2")))

# UsdPrimvarReader_<type>: varname (string since spec 2.3; older assets author a token,
# read the same) and a fallback of the reader's type.
PRIMVAR_READER_TYPES: dict[str, tuple[str, object]] = {
    "float": ("float", 0.0),
    "float2": ("float2", (0.0, 0.0)),
    "float3": ("float3", (0.0, 0.0, 0.0)),
    "float4": ("float4", (0.0, 0.0, 0.0, 0.0)),
    "int": ("int", 0),
    "string": ("string", ""),
    "normal": ("normal3f", (0.0, 0.0, 0.0)),
    "point": ("point3f", (0.0, 0.0, 0.0)),
    "vector": ("vector3f", (0.0, 0.0, 0.0)),
}


def _primvar_reader(suffix: str) -> NodeDef:
    type_name, default = PRIMVAR_READER_TYPES[suffix]
    return NodeDef(PRIMVAR_READER_PREFIX + suffix, _ports(
        Port("varname", "string", "", interface_only=True),
        Port("fallback", type_name, default),
    ), _ports(Port("result", type_name)))


NODES: dict[str, NodeDef] = {n.id: n for n in (
    _SURFACE, _TEXTURE, _TRANSFORM, *(_primvar_reader(s) for s in PRIMVAR_READER_TYPES))}


def node_def(shader_id: str) -> NodeDef | None:
    return NODES.get(str(shader_id))
