"""MaterialX's standard library, as the `materialx` package (PyPI) ships it: node
definitions (inputs with their types, defaults and default geometric properties, outputs)
and the library's own node graphs (the nodes it defines by other nodes: tiledimage,
ramp4, triplanarprojection, the colour-space transforms...). Loaded once per process;
nothing here is typed by hand.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import MaterialX as mx

# MaterialX type -> float components; 0 for non-signals (string, filename, shaders...).
TYPE_WIDTHS: dict[str, int] = {
    "float": 1, "integer": 1, "boolean": 1, "vector2": 2, "color3": 3, "vector3": 3,
    "color4": 4, "vector4": 4,
}


def type_width(type_name: str) -> int:
    return TYPE_WIDTHS.get(type_name, 0)


@dataclass(frozen=True)
class PortDef:
    name: str
    type: str
    default: object = None  # a float, a tuple of floats, a string, or None
    defaultgeomprop: str = ""  # e.g. "UV0", "Pobject", "Nworld"
    uniform: bool = False
    enum: tuple[str, ...] = ()

    @property
    def width(self) -> int:
        return type_width(self.type)


@dataclass(frozen=True)
class NodeDef:
    name: str  # ND_...
    node: str  # the node category ("image", "add"...)
    inputs: dict[str, PortDef]
    outputs: dict[str, PortDef]
    # The library graph that implements it (NG_...), when the library defines it by nodes.
    graph: str | None = None


def value_of(element: mx.ValueElement) -> object:
    """A MaterialX value as Python: float, tuple of floats, bool, int or str."""
    text = element.getValueString()
    if not text:
        return None
    if element.getType().startswith("matrix"):
        return tuple(float(v) for v in text.split(","))  # row-major, as written
    value = element.getValue()
    if isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "asTuple"):
        return tuple(float(v) for v in value.asTuple())
    try:
        return tuple(float(v) for v in value)
    except TypeError:
        return element.getValueString()


@functools.cache
def library() -> mx.Document:
    """The standard library document (stdlib, pbrlib, bxdf, cmlib...), loaded once."""
    doc = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), doc)
    return doc


@functools.cache
def _graphs() -> dict[str, str]:
    return {g.getNodeDefString(): g.getName() for g in library().getNodeGraphs()
            if g.getNodeDefString()}


@functools.cache
def nodedef(name: str) -> NodeDef | None:
    """The node definition `name` (ND_...), or None when the library has none."""
    nd = library().getNodeDef(name)
    if nd is None:
        return None
    inputs = {}
    for i in nd.getActiveInputs():
        enum = tuple(e.strip() for e in i.getAttribute("enum").split(",") if e.strip())
        inputs[i.getName()] = PortDef(i.getName(), i.getType(), value_of(i),
                                      i.getDefaultGeomPropString(),
                                      i.getAttribute("uniform") == "true", enum)
    outputs = {o.getName(): PortDef(o.getName(), o.getType(), value_of(o))
               for o in nd.getActiveOutputs()}
    return NodeDef(name, nd.getNodeString(), inputs, outputs, _graphs().get(name))


def nodegraph(name: str) -> mx.NodeGraph | None:
    """A library node graph (NG_...) by name."""
    return library().getNodeGraph(name)


def geomprop(name: str) -> tuple[str, str, int] | None:
    """A default geometric property (UV0, Pobject, Nworld, Tworld...) as (the geometric
    node it names: position, normal, tangent, bitangent, texcoord..., its space, its
    index)."""
    gp = library().getGeomPropDef(name)
    if gp is None:
        return None
    index = gp.getAttribute("index")
    return gp.getGeomProp(), gp.getAttribute("space") or "object", int(index) if index else 0
