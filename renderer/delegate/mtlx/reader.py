"""A MaterialX document as a USD layer, laid out as OpenUSD's usdMtlx file format lays
it out (pxr/usd/usdMtlx/reader.cpp, UsdMtlxRead):

    /MaterialX
        Materials/<material>   Material (MaterialXInfoAPI, info:mtlx:version), its
                               interface inputs = the union of its shaders' nodedef
                               inputs, with the document's bindings as values;
                               outputs:mtlx:surface / mtlx:displacement / mtlx:volume
            <shader>           Shader referencing /MaterialX/Shaders/<shader>, every
                               input connected to the material's interface (or to a graph)
            <nodegraph>        referencing /MaterialX/NodeGraphs/<nodegraph>
            NodeGraphs         referencing /MaterialX/NodeGraphs (top-level nodes)
        Shaders/<shader>       info:id = the ND_ nodedef, its terminal outputs
        NodeGraphs/<graph>     NodeGraph of Shader prims (nodegraph.py)
        Collections, Looks/<look>   looks: material bindings to collections
    /ModelRoot                 variant set "LookVariant", one variant per look

Values, types, colour spaces and file prefixes: ports.py / values.py. The document's
`colorspace` is the layer's customLayerData colorSpace (as usdMtlx; layer metadata does
not compose across a reference, so `document_color_space` reads it back for a prim).
"""

from __future__ import annotations

from collections.abc import Callable

import MaterialX as mx

from tessera.renderer._usd import Sdf, Usd, UsdGeom, UsdShade
from tessera.renderer.delegate.mtlx.library import inheritance_stack, node_definition, why_no_definition
from tessera.renderer.delegate.mtlx.looks import read_looks
from tessera.renderer.delegate.mtlx.nodegraph import DEFAULT_OUTPUT, NodeGraph, NodeGraphBuilder
from tessera.renderer.delegate.mtlx.ports import (
    Warn,
    copy_value,
    make_input,
    make_shader_output,
    usd_name,
)
from tessera.renderer.delegate.mtlx.values import SHADER_TYPES

ROOT = Sdf.Path("/MaterialX")
MODEL_ROOT = Sdf.Path("/ModelRoot")
MTLX_CONTEXT = "mtlx"
INFO_API = "MaterialXInfoAPI"
INFO_VERSION = "info:mtlx:version"


class Context:
    """What the translation of one document keeps (usdMtlx's _Context)."""

    def __init__(self, stage: Usd.Stage, file: str, warn: Warn):
        self.stage, self.file, self.warn = stage, file, warn
        self.materials_path = ROOT.AppendChild("Materials")
        self.shaders_path = ROOT.AppendChild("Shaders")
        self.nodegraphs_path = ROOT.AppendChild("NodeGraphs")
        self.collections_path = ROOT.AppendChild("Collections")
        self.looks_path = ROOT.AppendChild("Looks")
        self.model_root = MODEL_ROOT
        self._graphs: dict[str | None, NodeGraph] = {}
        self.materials: dict[str, UsdShade.Material] = {}
        # material name -> shader node name ("" for the material itself) -> connectable
        self.shaders: dict[str, dict[str, UsdShade.ConnectableAPI]] = {}

    # -- node graphs ---------------------------------------------------------------------

    def node_graph(self, graph: mx.NodeGraph | None, document: mx.Document) -> NodeGraph:
        key = graph.getName() if graph is not None else None
        if key not in self._graphs:
            if graph is not None:
                path = self.nodegraphs_path.AppendChild(usd_name(graph.getName()))
                builder = NodeGraphBuilder(self.stage, path, graph, self.warn, self.file)
            else:
                builder = NodeGraphBuilder(self.stage, self.nodegraphs_path, document, self.warn, self.file)
            result = NodeGraph()
            prim = builder.build(result.outputs)
            result.owner = prim
            self._graphs[key] = result
        return self._graphs[key]

    def node_graph_with_def(self, graph: mx.NodeGraph) -> None:
        """A nodegraph implementing a custom nodedef, at NodeGraphs/<nodedef name>."""
        nodedef = graph.getNodeDef()
        if nodedef is None or graph.getName() in self._graphs:
            return
        path = self.nodegraphs_path.AppendChild(usd_name(nodedef.getName()))
        result = NodeGraph()
        result.owner = NodeGraphBuilder(self.stage, path, graph, self.warn, self.file, nodedef).build(result.outputs)
        self._graphs[graph.getName()] = result

    def _bind_node_graph(self, mtlx_input: mx.Input, material: UsdShade.Material,
                         shader: UsdShade.Shader, graph: NodeGraph) -> None:
        referencing = material.GetPath().AppendChild(graph.owner.GetPath().name)
        seen = graph.add_reference(referencing, self.warn)
        if not seen:
            return
        output_name = mtlx_input.getOutputString()
        output = seen.output(output_name) if output_name else None
        target = None
        if output is not None:
            target = output
        elif node_name := mtlx_input.getNodeName():
            node_shader = UsdShade.Shader.Get(self.stage, referencing.AppendChild(usd_name(node_name)))
            if node_shader:
                found = node_shader.GetOutput(output_name or DEFAULT_OUTPUT)
                target = found if found else None
        if target is None:
            self.warn(f"{self.file}: no output '{output_name or DEFAULT_OUTPUT}' for input "
                      f"'{mtlx_input.getNamePath()}' of <{shader.GetPath()}>; it keeps its value")
            return
        usd_input = make_input(shader.ConnectableAPI(), mtlx_input)
        if usd_input is not None:
            usd_input.ConnectToSource(target)

    # -- materials -----------------------------------------------------------------------

    def add_material(self, material_node: mx.Node) -> None:
        name = material_node.getName()
        material = UsdShade.Material.Define(self.stage, self.materials_path.AppendChild(usd_name(name)))
        prim = material.GetPrim()
        prim.AddAppliedSchema(INFO_API)
        prim.CreateAttribute(INFO_VERSION, Sdf.ValueTypeNames.String, custom=False).Set(
            material_node.getDocument().getVersionString())
        if doc := material_node.getAttribute("doc"):
            prim.SetDocumentation(doc)
        self.shaders.setdefault(name, {})[""] = UsdShade.ConnectableAPI(material)
        self.materials[name] = material
        for shader_type in SHADER_TYPES:
            for shader_node in mx.getShaderNodes(material_node, shader_type):
                if not self._add_shader_node(material, name, shader_node):
                    self.warn(f"{self.file}: material '{name}': shader node '{shader_node.getName()}' "
                              f"({shader_node.getCategory()}, {shader_type}): "
                              f"{why_no_definition(shader_node)}; the material has no {shader_type} "
                              f"(the prim falls back as an unbound one would)")

    def _add_shader_node(self, material: UsdShade.Material, material_name: str,
                         shader_node: mx.Node) -> UsdShade.Shader | None:
        nodedef = node_definition(shader_node, match_inputs=True)
        if nodedef is None:
            return None
        name = usd_name(shader_node.getName())
        impl_path = self.shaders_path.AppendChild(name)
        if not UsdShade.Shader.Get(self.stage, impl_path):
            impl = UsdShade.Shader.Define(self.stage, impl_path)
            impl.CreateIdAttr(nodedef.getName())
            for definition in inheritance_stack(nodedef):
                for output in definition.getOutputs():
                    make_shader_output(impl.ConnectableAPI(), output)
        # Referenced under the material so that variant opinions are stronger than the
        # nodedef's (usdMtlx).
        shader = UsdShade.Shader.Define(self.stage, material.GetPath().AppendChild(name))
        shader.GetPrim().GetReferences().AddInternalReference(impl_path)
        self.shaders[material_name][shader_node.getName()] = shader.ConnectableAPI()
        for definition in inheritance_stack(nodedef):
            for mtlx_input in definition.getInputs():
                shader_input = make_input(shader.ConnectableAPI(), mtlx_input)
                material_input = make_input(material.ConnectableAPI(), mtlx_input)
                if shader_input is not None and material_input is not None:
                    shader_input.ConnectToSource(material_input)
        document = shader_node.getDocument()
        for mtlx_input in shader_node.getInputs():
            bound = make_input(material.ConnectableAPI(), mtlx_input)
            if bound is not None:
                copy_value(bound, mtlx_input, self.warn)
            if mtlx_input.getOutputString():
                graph_name = mtlx_input.getNodeGraphString()
                graph = document.getNodeGraph(graph_name) if graph_name else None
                if graph_name and graph is None:
                    self.warn(f"{self.file}: input '{mtlx_input.getNamePath()}' names nodegraph "
                              f"'{graph_name}', which is not in the document; it keeps its value")
                    continue
                translated = self.node_graph(graph, document)
                if translated:
                    self._bind_node_graph(mtlx_input, material, shader, translated)
            if mtlx_input.getNodeName():
                translated = self.node_graph(None, document)
                if translated:
                    self._bind_node_graph(mtlx_input, material, shader, translated)
        for token in shader_node.getChildren():
            if token.getCategory() == "token":
                primvar = UsdGeom.PrimvarsAPI(material.GetPrim()).CreatePrimvar(
                    usd_name(token.getName()), Sdf.ValueTypeNames.String)
                primvar.Set(token.getAttribute("value"))
        self._connect_terminals(material, shader)
        return shader

    def _connect_terminals(self, material: UsdShade.Material, shader: UsdShade.Shader) -> None:
        for output in shader.GetOutputs():
            name = output.GetBaseName()
            if name == "surface":
                terminal = material.CreateSurfaceOutput(MTLX_CONTEXT)
            elif name == "displacement":
                terminal = material.CreateDisplacementOutput(MTLX_CONTEXT)
            elif name == "volume":
                terminal = material.CreateVolumeOutput(MTLX_CONTEXT)
            else:  # light (USD has no terminal for it) and other shader semantics
                terminal = material.CreateOutput(name, Sdf.ValueTypeNames.Token)
            UsdShade.ConnectableAPI.ConnectToSource(terminal, output)

    def add_inherits(self, material_node: mx.Node) -> None:
        inherit = material_node.getInheritString()
        material = self.materials.get(material_node.getName())
        if not inherit or material is None:
            return
        base = self.materials.get(inherit)
        if base is None:
            self.warn(f"{self.file}: material '{material_node.getName()}' inherits from unknown "
                      f"material '{inherit}'")
            return
        material.GetPrim().GetSpecializes().AddSpecialize(base.GetPath())


def translate(document: mx.Document, file: str, warn: Callable[[str], None],
              layer: Sdf.Layer | None = None) -> Sdf.Layer:
    """The layer usdMtlx would read `document` (read from `file`) into: authored into
    `layer` (an empty anonymous layer the caller holds), or a new anonymous one."""
    if layer is None:
        layer = Sdf.Layer.CreateAnonymous("mtlx.usda")
    stage = Usd.Stage.Open(layer)
    context = Context(stage, file, warn)
    if cms := document.getAttribute("cms"):
        stage.SetColorManagementSystem(cms)
    if config := document.getAttribute("cmsconfig"):
        stage.SetColorConfiguration(Sdf.AssetPath(config))
    if color_space := document.getActiveColorSpace():
        stage.GetRootLayer().customLayerData = {"colorSpace": color_space}
    for graph in document.getNodeGraphs():
        context.node_graph_with_def(graph)
    material_nodes = document.getMaterialNodes()
    for material_node in material_nodes:
        context.add_material(material_node)
    for material_node in material_nodes:
        context.add_inherits(material_node)
    if document.getLooks():
        read_looks(document, context)
    return layer


def document_color_space(prim: Usd.Prim) -> str | None:
    """The `colorspace` of the MaterialX document a translated prim came from (the
    colour space of its values without their own `colorSpace`), or None."""
    for spec in prim.GetPrimStack():
        data = spec.layer.customLayerData
        if "colorSpace" in data and spec.layer.GetPrimAtPath(ROOT):
            return str(data["colorSpace"])
    return None


__all__ = ["MODEL_ROOT", "MTLX_CONTEXT", "ROOT", "Context", "document_color_space", "translate"]
