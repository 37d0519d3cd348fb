"""The graph a MaterialX network compiles from, one interface over two sources: shader prims
of a UsdShade network (UsdNode, connections followed with UsdShade through NodeGraph outputs
and Material / NodeGraph interface inputs) and the nodes of a standard-library node graph
expanded for one node (LibraryNode, whose interface inputs are that node's inputs)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import MaterialX as mx

from tessera.renderer._usd import Usd, UsdShade
from tessera.renderer.delegate.mtlx import stdlib


class GraphError(Exception):
    """A node that cannot be compiled; the message names it."""


# -- the graph, from USD and from the library's node graphs ----------------------------

@dataclass(frozen=True)
class Value:
    """An input's own value; `attr` is the USD attribute that holds it (asset paths,
    colour spaces), None inside a library graph."""

    value: object
    attr: Usd.Attribute | None = None


@dataclass(frozen=True)
class Link:
    node: GraphNode
    output: str


@dataclass(frozen=True)
class Interface:
    """A library-graph input bound to an input of the node the graph implements."""

    node: GraphNode
    input: str


Source = Value | Link | Interface | None


class GraphNode(ABC):
    """A node of a network: a USD shader (UsdNode) or a node of a library graph."""

    key: str  # unique in the compilation
    path: str  # for messages
    nodedef: stdlib.NodeDef

    @abstractmethod
    def source(self, name: str) -> Source:
        """Where input `name` gets its value: a constant, a link, an interface input, or
        None (unauthored)."""


class UsdNode(GraphNode):
    def __init__(self, shader: UsdShade.Shader, nodedef: stdlib.NodeDef, time: Usd.TimeCode):
        self.shader = shader
        self.path = str(shader.GetPath())
        self.key = self.path
        self.nodedef = nodedef
        self.time = time

    def source(self, name: str) -> Source:
        shader_input = self.shader.GetInput(name)
        if not shader_input:
            return None
        return follow(shader_input.GetAttr(), self.time)


def follow(attr: Usd.Attribute, time: Usd.TimeCode) -> Source:
    """Where a USD input's value comes from: a shader output, else the deepest authored
    value along its interface connections (None: nothing authored)."""
    value: Value | None = Value(attr.Get(time), attr) if attr.HasAuthoredValue() else None
    seen = {str(attr.GetPath())}
    current = attr
    while True:
        sources, invalid = UsdShade.ConnectableAPI.GetConnectedSources(current)
        if not sources:
            if invalid:
                raise GraphError(f"is connected to {invalid[0]}, which does not exist")
            return value
        source = sources[0]
        prim = source.source.GetPrim()
        is_output = source.sourceType == UsdShade.AttributeType.Output
        target = (source.source.GetOutput(source.sourceName) if is_output
                  else source.source.GetInput(source.sourceName)).GetAttr()
        if str(target.GetPath()) in seen:
            raise GraphError(f"its connections form a cycle through {target.GetPath()}")
        seen.add(str(target.GetPath()))
        if is_output and prim.IsA(UsdShade.Shader):
            shader = UsdShade.Shader(prim)
            shader_id = str(shader.GetShaderId() or "")
            nodedef = stdlib.nodedef(shader_id)
            if nodedef is None:
                raise GraphError(f"is connected to {prim.GetPath()}, whose id "
                                 f"{shader_id or '(none)'!r} is no MaterialX node definition")
            return Link(UsdNode(shader, nodedef, time), str(source.sourceName))
        if not is_output and target.HasAuthoredValue():
            value = Value(target.Get(time), target)
        current = target


class LibraryNode(GraphNode):
    """A node inside a library node graph, expanded for one `parent` node."""

    def __init__(self, element: mx.Node, graph: mx.NodeGraph, parent: GraphNode):
        self.element = element
        self.graph = graph
        self.parent = parent
        self.key = f"{parent.key}/{graph.getName()}/{element.getName()}"
        self.path = f"{parent.path} ({graph.getName()}/{element.getName()})"
        nd = element.getNodeDef()
        found = stdlib.nodedef(nd.getName()) if nd is not None else None
        if found is None:
            raise GraphError(f"library graph {graph.getName()} node {element.getName()} has no "
                             "node definition")
        self.nodedef = found

    def source(self, name: str) -> Source:
        inp = self.element.getInput(name)
        if inp is None:
            return None
        if inp.getNodeName():
            return Link(LibraryNode(self.graph.getNode(inp.getNodeName()), self.graph, self.parent),
                        inp.getOutputString() or "out")
        if inp.getInterfaceName():
            return Interface(self.parent, inp.getInterfaceName())
        value = stdlib.value_of(inp)
        return None if value is None else Value(value)
