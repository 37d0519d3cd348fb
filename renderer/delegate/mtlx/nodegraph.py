"""A MaterialX nodegraph (or the nodes at a document's top level, the "implicit"
nodegraph) as a UsdShade NodeGraph of Shader prims, as usdMtlx builds it (reader.cpp
_NodeGraphBuilder, _NodeGraph): one Shader per node, `info:id` its nodedef's name, an
input per authored MaterialX input, an output per nodedef output, connections by
`nodename` / `output` / `interfacename`, and the nodegraph's outputs as its outputs.
Materials reference the graph (a child prim of the material with an internal reference),
which keeps UsdShade's encapsulation rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import MaterialX as mx

from tessera.renderer._usd import Sdf, Usd, UsdShade
from tessera.renderer.delegate.mtlx.library import inheritance_stack, node_definition, why_no_definition
from tessera.renderer.delegate.mtlx.ports import Warn, copy_value, make_input, make_output, set_ui, usd_name

DEFAULT_OUTPUT = "out"


class NodeGraphBuilder:
    def __init__(self, stage: Usd.Stage, path: Sdf.Path, container: mx.Element, warn: Warn,
                 file: str, nodedef: mx.NodeDef | None = None):
        self.stage, self.path, self.container = stage, path, container
        self.warn, self.file, self.nodedef = warn, file, nodedef
        self._interface: dict[str, UsdShade.Input] = {}
        self._inputs: list[tuple[mx.Input, UsdShade.Input]] = []
        self._outputs: dict[str, list[UsdShade.Output]] = {}

    def build(self, outputs: dict[str, str]) -> Usd.Prim | None:
        """Author the graph; `outputs` receives, for an implicit graph, the document's
        output name -> node name."""
        inside = isinstance(self.container, mx.NodeGraph)
        if inside:
            graph = UsdShade.NodeGraph.Define(self.stage, self.path)
            prim = graph.GetPrim()
            if doc := self.container.getAttribute("doc"):
                prim.SetDocumentation(doc)
            if self.nodedef is not None:
                for nodedef in inheritance_stack(self.nodedef):
                    for mtlx_input in nodedef.getInputs():
                        self._add_input(mtlx_input, graph.ConnectableAPI(), interface=True)
            for mtlx_input in self.container.getInputs():
                self._add_input(mtlx_input, graph.ConnectableAPI(), interface=True)
        else:
            prim = self.stage.DefinePrim(self.path)
        for node in self.container.getNodes():
            # At the document's scope, the material and its shader are not graph nodes.
            if node.getType() in ("material", "surfaceshader"):
                continue
            self._add_node(node, prim)
        for mtlx_input, usd_input in self._inputs:
            self._connect(mtlx_input, usd_input)
        if inside:
            connectable = UsdShade.ConnectableAPI(prim)
            for mtlx_output in self.container.getOutputs():
                self._connect(mtlx_output, self._add_output(mtlx_output, self.container, connectable))
        else:
            for mtlx_output in self.container.getOutputs():
                if node_name := mtlx_output.getNodeName():
                    outputs[mtlx_output.getName()] = node_name
        return prim

    def _add_node(self, node: mx.Node, parent: Usd.Prim) -> None:
        nodedef = node_definition(node)
        if nodedef is None and self.nodedef is not None:
            return  # inside a custom node's own graph, as usdMtlx
        shader = UsdShade.Shader.Define(self.stage, parent.GetPath().AppendChild(usd_name(node.getName())))
        if nodedef is not None:
            shader.CreateIdAttr(nodedef.getName())
        if doc := node.getAttribute("doc"):
            shader.GetPrim().SetDocumentation(doc)
        connectable = shader.ConnectableAPI()
        for mtlx_input in node.getInputs():
            self._add_input(mtlx_input, connectable)
        if nodedef is None:
            self.warn(f"{self.file}: unknown MaterialX node '{node.getName()}' "
                      f"({node.getCategory()}, type {node.getType()}) at <{shader.GetPath()}>: "
                      f"{why_no_definition(node)}; its outputs are not added, so what it feeds "
                      f"keeps its value")
            return
        for definition in inheritance_stack(nodedef):
            for mtlx_output in definition.getOutputs():
                self._add_output(mtlx_output, node, connectable)

    def _add_input(self, mtlx_input: mx.Input, connectable: UsdShade.ConnectableAPI,
                   interface: bool = False) -> UsdShade.Input | None:
        usd_input = make_input(connectable, mtlx_input)
        if usd_input is None:
            return None
        copy_value(usd_input, mtlx_input, self.warn)
        set_ui(usd_input, mtlx_input)
        if interface:
            self._interface[mtlx_input.getName()] = usd_input
        elif name := mtlx_input.getInterfaceName():
            source = self._interface.get(name)
            if source is not None:
                self._connect_to(mtlx_input, source, usd_input)
            else:
                self.warn(f"{self.file}: no interface input '{name}' for input "
                          f"'{mtlx_input.getNamePath()}'")
        self._inputs.append((mtlx_input, usd_input))
        return usd_input

    def _add_output(self, element: mx.TypedElement, owner: mx.Element,
                    connectable: UsdShade.ConnectableAPI) -> UsdShade.Output:
        output = make_output(connectable, element)
        self._outputs.setdefault(owner.getName(), []).append(output)
        return output

    def _connect(self, downstream: mx.PortElement, usd_downstream: UsdShade.Input | UsdShade.Output) -> None:
        node_name = downstream.getNodeName()
        if not node_name:
            return
        candidates = self._outputs.get(node_name)
        if not candidates:
            self.warn(f"{self.file}: '{downstream.getNamePath()}' is connected to node "
                      f"'{node_name}', which has no outputs here; left unconnected")
            return
        upstream = candidates[0]
        if len(candidates) > 1:
            wanted = downstream.getOutputString()
            upstream = next((o for o in candidates if o.GetBaseName() == wanted), None)
            if upstream is None:
                self.warn(f"{self.file}: '{downstream.getNamePath()}' names no output of "
                          f"multi-output node '{node_name}'; left unconnected")
                return
        self._connect_to(downstream, upstream, usd_downstream)

    def _connect_to(self, downstream: mx.Element, upstream: UsdShade.Input | UsdShade.Output,
                    usd_downstream: UsdShade.Input | UsdShade.Output) -> None:
        if isinstance(downstream, mx.Input) and downstream.getAttribute("channels"):
            self.warn(f"{self.file}: swizzle channels '{downstream.getAttribute('channels')}' on "
                      f"'{downstream.getNamePath()}' dropped (as usdMtlx)")
        if not usd_downstream.ConnectToSource(upstream.GetAttr().GetPath()):
            self.warn(f"{self.file}: cannot connect <{upstream.GetAttr().GetPath()}> to "
                      f"<{usd_downstream.GetAttr().GetPath()}>")


@dataclass
class NodeGraph:
    """A translated graph: its owner prim, an implicit graph's output name -> node name,
    and the referencing prim a material sees it through."""

    owner: Usd.Prim | None = None
    outputs: dict[str, str] = field(default_factory=dict)
    referencer: Sdf.Path | None = None

    def __bool__(self) -> bool:
        return self.owner is not None

    def add_reference(self, path: Sdf.Path, warn: Warn) -> NodeGraph:
        """The graph seen through a prim at `path` referencing it (made if missing)."""
        if self.owner is None:
            return self
        stage = self.owner.GetStage()
        prim = stage.GetPrimAtPath(path)
        if prim and not prim.IsA(UsdShade.NodeGraph) and prim.GetTypeName():
            warn(f"cannot create the node graph at <{path}>: a {prim.GetTypeName()} is there")
            return NodeGraph()
        if not prim or not prim.HasAuthoredReferences():
            prim = stage.DefinePrim(path)
            prim.GetReferences().AddInternalReference(self.owner.GetPath())
        return NodeGraph(self.owner, self.outputs, path)

    def output(self, name: str) -> UsdShade.Output | None:
        stage = self.owner.GetStage()
        where = self.referencer or self.owner.GetPath()
        graph = UsdShade.NodeGraph.Get(stage, where)
        if graph:
            found = graph.GetOutput(name)
            return found if found else None
        node_name = self.outputs.get(name)
        if node_name:  # an implicit graph: the output is the node's default output
            shader = UsdShade.Shader.Get(stage, where.AppendChild(usd_name(node_name)))
            if shader:
                found = shader.GetOutput(DEFAULT_OUTPUT)
                return found if found else None
        return None


__all__ = ["DEFAULT_OUTPUT", "NodeGraph", "NodeGraphBuilder"]
