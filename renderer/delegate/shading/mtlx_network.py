"""The MaterialX network compiler: a Material's `outputs:mtlx:surface` shader (info:id an
`ND_...` node definition of MaterialX's standard library) and the graph behind its
inputs become MaterialDesc constants and a ShadingProgramDesc, the same core program
UsdPreviewSurface networks compile to (network.py).

- Node definitions (input types, defaults, default geometric properties) come from the
  `materialx` package's standard library (renderer/delegate/mtlx/stdlib.py).
- Connections are followed with UsdShade through NodeGraph outputs and Material /
  NodeGraph interface inputs, as network.py does.
- A node the library defines as a node graph is compiled by expanding that graph; a node
  it implements in code is one of mtlx_nodes.IMPLEMENTATIONS.
- The graph comes from USD and from the library's graphs alike (mtlx_graph.py); registers
  are virtual while compiling and allocated at the end by liveness (mtlx_registers.py), so
  a graph may have any number of nodes while at most 64 values are live at once.
- Bad networks never stop the material: an unsupported node, a connection of another
  width than its input (a type mismatch), a cycle or a texture that cannot be read gives
  a warning naming the node and the input, and the input takes its own value (authored,
  else the node definition's default).
"""

from __future__ import annotations

import importlib

from tessera.renderer._usd import Sdf, Usd, UsdShade
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.mtlx import stdlib
from tessera.renderer.delegate.records import MaterialDesc
from tessera.renderer.delegate.shading import mtlx_nodes, mtlx_surface_node
from tessera.renderer.delegate.shading.mtlx_graph import (
    GraphError,
    GraphNode,
    Interface,
    LibraryNode,
    Link,
    Source,
    UsdNode,
    Value,
)
from tessera.renderer.delegate.shading.mtlx_registers import (
    RegisterBuilder,
    RegisterError,
    Signal,
    format_value,
    vec4,
)
from tessera.renderer.delegate.shading.network import DESC_FIELDS, CompiledMaterial, Prepare
from tessera.renderer.delegate.shading.program import (
    BINDABLE_INPUTS,
    COLOR_INPUTS,
    NORMAL_INPUTS,
    Binding,
    PrimvarRead,
    TextureFile,
    TextureLookup,
)
from tessera.renderer.delegate.shading.textures import TextureError, TextureRequest

__all__ = ["GraphError", "GraphNode", "MtlxCompilation", "MtlxCompiler"]

PREVIEW_SURFACE = "ND_UsdPreviewSurface_surfaceshader"
OPENPBR_SURFACES = {"ND_open_pbr_surface_surfaceshader", "ND_standard_surface_surfaceshader",
                    "ND_gltf_pbr_surfaceshader"}
# MaterialX address modes -> the core's wraps; "constant" clamps the lookup and the
# compiler selects the node's `default` outside [0, 1].
_ADDRESS = {"periodic": "repeat", "clamp": "clamp", "mirror": "mirror", "constant": "clamp"}
# UV set `index` of texcoord / the UV0 geomprop: the USD primvar usdMtlx and Hydra read.
UV_PRIMVAR = "st"


# -- the compilation --------------------------------------------------------------------

class MtlxCompiler:
    def __init__(self, color: ColorManager, prepare: Prepare):
        self.color = color
        self.prepare = prepare

    def compile(self, material: UsdShade.Material, surface: UsdShade.Shader,
                time: Usd.TimeCode) -> CompiledMaterial:
        return MtlxCompilation(self, material, surface, time).run()


class MtlxCompilation:
    """One material: its warnings, registers and memo. mtlx_nodes calls `arg`, `signal`,
    `value`, `op`, `const` and the geometric / texture helpers."""

    def __init__(self, compiler: MtlxCompiler, material: UsdShade.Material,
                 surface: UsdShade.Shader, time: Usd.TimeCode):
        self.color = compiler.color
        self.prepare = compiler.prepare
        self.material = material
        self.surface = surface
        self.time = time
        self.out = CompiledMaterial(MaterialDesc(), None)
        self.builder = RegisterBuilder()
        self._memo: dict[tuple[str, str], Signal] = {}
        self._failed: dict[tuple[str, str], str] = {}
        self._active: set[tuple[str, str]] = set()
        self._varying: dict[str, Usd.Attribute] = {}
        self.st_origin: dict[int, str] = {}

    # -- the surface --------------------------------------------------------------------

    def run(self) -> CompiledMaterial:
        shader_id = str(self.surface.GetShaderId() or "")
        nodedef = stdlib.nodedef(shader_id)
        node = UsdNode(self.surface, nodedef, self.time)
        if shader_id == PREVIEW_SURFACE:
            self._preview_surface(node)
        elif shader_id == mtlx_surface_node.SURFACE_NODE:
            self._surface_node(node)
        else:
            self._openpbr_surface(node)
        displacement = self.material.GetDisplacementOutput("mtlx")
        if displacement and displacement.HasConnectedSource():
            self.out.warnings.append(f"{displacement.GetAttr().GetPath()}: displacement is not "
                                     "supported (no bump or displacement mapping); ignored")
        self.out.time_varying = list(self._varying.values())
        return self.out

    def _preview_surface(self, node: UsdNode) -> None:
        bindings: list[Binding] = []
        normal_register = None
        for name, port in node.nodedef.inputs.items():
            source = self._source(node, name)
            if name in ("displacement", "occlusion"):
                if source is not None:
                    self.out.warnings.append(f"input {name} of {node.path} is ignored "
                                             "(docs/materials.md)")
                continue
            if isinstance(source, (Link, Interface)) and name in BINDABLE_INPUTS:
                signal = self.signal(node, name, quiet_default=True)
                if signal is not None:
                    bindings.append(Binding(name, *self._bindable(signal)))
                    if name == "normal":
                        normal_register = bindings[-1].src
                    continue
                if isinstance(source, Link):
                    continue  # warned: the input keeps UsdPreviewSurface's default
            self._set_constant(node, name, port)
        normal_st = UV_PRIMVAR if normal_register is not None and self.builder.primvars.get(
            UV_PRIMVAR) else None
        try:
            self.out.program = self.builder.build(bindings, normal_st)
        except RegisterError as error:
            self.out.warnings.append(f"{node.path}: {error}; its inputs keep their values")

    def _bindable(self, signal: Signal) -> tuple[int, int]:
        if signal.component + signal.width <= 4:
            return signal.register, signal.component
        return self.aligned(signal), 0

    def _set_constant(self, node: UsdNode, name: str, port: stdlib.PortDef) -> None:
        if name not in DESC_FIELDS:
            return
        value, attr = self._constant_of(node, name)
        if value is None:
            return  # MaterialDesc holds UsdPreviewSurface's defaults (the nodedef's too)
        field_name = DESC_FIELDS[name]
        if name == "useSpecularWorkflow":
            value = bool(int(value))
        elif name in COLOR_INPUTS:
            value = tuple(float(v) for v in value)
            if attr is not None:
                value = self.color.attribute_color(attr, value)
        elif port.width == 1:
            value = float(value)
        else:
            value = tuple(float(v) for v in value)
        setattr(self.out.desc, field_name, value)

    def _openpbr_surface(self, node: UsdNode) -> None:
        """open_pbr_surface, standard_surface, gltf_pbr: through openpbr_surfaces' parameter
        mapping (OpenPBR parameter names; the sink makes the core's OpenPbrSurface)."""
        try:
            surfaces = importlib.import_module("tessera.renderer.delegate.shading.openpbr_surfaces")
        except ImportError:
            surfaces = None
        if surfaces is None or not hasattr(surfaces, "openpbr_parameters"):
            self.out.warnings.append(
                f"shader {node.path} is {node.nodedef.name}: OpenPBR surfaces are not in this "
                "build (no openpbr_surfaces.openpbr_parameters); the material renders as a "
                "default UsdPreviewSurface")
            return
        # Driven inputs go in as `Bound` markers; the mapping passes them through (renamed
        # where the mapping is 1:1), so each comes back as the same object.
        bound_marker = getattr(surfaces, "Bound", None)
        inputs: dict[str, object] = {}
        signals: dict[int, Signal] = {}
        for name, port in node.nodedef.inputs.items():
            if port.width == 0:
                continue
            source = self._source(node, name)
            if isinstance(source, (Link, Interface)) and bound_marker is not None:
                signal = self.signal(node, name, quiet_default=True)
                if signal is not None:
                    marker = bound_marker(name)
                    signals[id(marker)] = signal
                    inputs[name] = marker
                    continue
            value, attr = self._constant_of(node, name)
            if value is not None and port.type == "color3" and attr is not None:
                value = self.color.attribute_color(attr, tuple(value))
            inputs[name] = port.default if value is None else value
        params, warnings = surfaces.openpbr_parameters(node.nodedef.name, inputs)
        self.out.warnings += [f"{node.path}: {w}" for w in warnings]
        bindings = []
        constants: dict[str, object] = {}
        for param, value in params.items():
            if id(value) in signals:
                bindings.append(Binding(param, *self._bindable(signals[id(value)])))
            else:
                constants[param] = value
        self._compile_openpbr(node, constants, bindings)

    def _surface_node(self, node: UsdNode) -> None:
        """ND_surface (a BSDF and an EDF node): OpenPBR parameters (mtlx_surface_node)."""
        entries, constants, warnings = mtlx_surface_node.surface_entries(self, node)
        self.out.warnings += warnings
        bindings = []
        for entry in entries:
            port = entry.node.nodedef.inputs[entry.input]
            if isinstance(self._source(entry.node, entry.input), (Link, Interface)):
                signal = self.signal(entry.node, entry.input, quiet_default=True)
                if signal is not None:
                    bindings.append(Binding(entry.param, *self._bindable(signal)))
                    continue
            value, attr = self._constant_of(entry.node, entry.input)
            if value is None:
                value = port.default
            if value is None:
                continue  # a geometric default (normal): the surface's own
            if port.type == "color3":
                value = tuple(float(v) for v in value)
                if attr is not None:
                    value = self.color.attribute_color(attr, value)
            elif port.type == "boolean":
                value = bool(value)
            constants[entry.param] = value
        self._compile_openpbr(node, constants, bindings)

    def _compile_openpbr(self, node: UsdNode, constants: dict[str, object], bindings: list[Binding]) -> None:
        """The material's OpenPBR constants, and the program of its driven inputs (with
        the mesh's tangents when a normal input is driven and the mesh has st)."""
        self.out.openpbr = constants
        normal_st = UV_PRIMVAR if any(b.input in NORMAL_INPUTS for b in bindings) \
            and self.builder.primvars.get(UV_PRIMVAR) else None
        try:
            self.out.program = self.builder.build(bindings, normal_st, check_inputs=False)
        except RegisterError as error:
            self.out.warnings.append(f"{node.path}: {error}; its inputs keep their values")

    # -- inputs -------------------------------------------------------------------------

    def _source(self, node: GraphNode, name: str) -> Source:
        try:
            return node.source(name)
        except GraphError as error:
            self.out.warnings.append(f"node {node.path} input {name} {error}; "
                                     f"{self._default_note(node, name)}")
            return None

    def _constant_of(self, node: GraphNode, name: str) -> tuple[object, Usd.Attribute | None]:
        """An input's constant (through interfaces); a connected one warns and gives None."""
        source = self._source(node, name)
        while isinstance(source, Interface):
            node, name = source.node, source.input
            source = self._source(node, name)
        if isinstance(source, Value):
            if source.attr is not None and source.attr.ValueMightBeTimeVarying():
                self._varying[str(source.attr.GetPath())] = source.attr
            return source.value, source.attr
        if isinstance(source, Link):
            self.out.warnings.append(f"node {node.path} input {name} is connected, but Tessera "
                                     f"reads it as a constant; {self._default_note(node, name)}")
        return None, None

    def value(self, node: GraphNode, name: str) -> object:
        """A uniform input (strings, enums, indices) as a Python value."""
        value, _ = self._constant_of(node, name)
        if value is None:
            port = node.nodedef.inputs.get(name)
            return port.default if port is not None else None
        return value.path if isinstance(value, Sdf.AssetPath) else value

    def _default_note(self, node: GraphNode, name: str) -> str:
        port = node.nodedef.inputs.get(name)
        if port is not None and port.defaultgeomprop:
            return f"its default ({port.defaultgeomprop}) is used"
        return f"its default {format_value(port.default if port else None)} is used"

    def signal(self, node: GraphNode, name: str, quiet_default: bool = False) -> Signal | None:
        """Input `name` of `node` as a signal of the input's width: its connection, its
        value, or the node definition's default (a geometric property or a constant).
        `quiet_default`: None instead of the default when nothing drives the input (the
        surface keeps its constant)."""
        port = node.nodedef.inputs[name]
        source = self._source(node, name)
        if isinstance(source, Interface):
            return self.signal(source.node, source.input, quiet_default)
        if isinstance(source, Link):
            fallback = self._default_note(node, name)
            try:
                signal = self.output(source.node, source.output)
            except GraphError as error:
                self.out.warnings.append(f"node {node.path} input {name}: {error}; {fallback}")
                signal = None
            if signal is not None and port.width and signal.width != port.width:
                out_type = source.node.nodedef.outputs.get(source.output)
                self.out.warnings.append(
                    f"node {node.path} input {name} ({port.type}) is connected to "
                    f"{source.node.path} output {source.output} "
                    f"({out_type.type if out_type else '?'}): a type mismatch; {fallback}")
                signal = None
            if signal is not None:
                return signal
            source = None
            if quiet_default:
                return None
        if isinstance(source, Value):
            value = source.value
            if source.attr is not None and source.attr.ValueMightBeTimeVarying():
                self._varying[str(source.attr.GetPath())] = source.attr
            if isinstance(value, (str, Sdf.AssetPath)) or port.width == 0:
                raise GraphError(f"input {name} is a {port.type}, not a signal")
            if port.type == "color3" and source.attr is not None:
                value = self.color.attribute_color(source.attr, tuple(value))
            return Signal(self.builder.constant(vec4(value)), 0, port.width)
        if quiet_default:
            return None
        if port.defaultgeomprop:
            gp = stdlib.geomprop(port.defaultgeomprop)
            if gp is not None:
                kind, space, index = gp
                if kind == "texcoord":
                    return Signal(self.texcoord(index, port.width), 0, port.width)
                return Signal(self.geometric(kind, space), 0, port.width)
        default = port.default if port.default is not None else 0.0
        return Signal(self.builder.constant(vec4(default)), 0, port.width)

    def aligned(self, signal: Signal) -> int:
        """The signal at component 0 of a register; a float broadcast to all four."""
        if signal.width == 1:
            if signal.register in self.builder.uniform:
                return signal.register
            return self.op("gather", [signal.register], [signal.component] * 4)
        if signal.component == 0:
            return signal.register
        return self.op("gather", [signal.register],
                       [min(signal.component + k, 3) for k in range(4)])

    def arg(self, node: GraphNode, name: str) -> int:
        """An input as a register for per-component ops: at component 0, floats broadcast."""
        return self.aligned(self.signal(node, name))

    # -- node outputs -------------------------------------------------------------------

    def output(self, node: GraphNode, output: str) -> Signal:
        key = (node.key, output)
        if key in self._memo:
            return self._memo[key]
        if key in self._failed:
            raise GraphError(self._failed[key])
        if key in self._active:
            raise GraphError(f"node {node.path} is part of a cycle (it depends on its own output)")
        out_port = node.nodedef.outputs.get(output)
        if out_port is None:
            raise GraphError(f"node {node.path} ({node.nodedef.name}) has no output {output!r} "
                             f"(outputs: {', '.join(node.nodedef.outputs)})")
        self._active.add(key)
        try:
            signal = self._compile(node, output, out_port)
        except GraphError as error:
            self._failed[key] = str(error)
            raise
        finally:
            self._active.discard(key)
        self._memo[key] = signal
        return signal

    def _compile(self, node: GraphNode, output: str, port: stdlib.PortDef) -> Signal:
        nd = node.nodedef
        if nd.graph:
            graph = stdlib.nodegraph(nd.graph)
            out = graph.getOutput(output) if graph is not None else None
            if out is None:
                raise GraphError(f"library graph {nd.graph} has no output {output!r}")
            if out.getInterfaceName():
                return self.signal(node, out.getInterfaceName())
            inner = LibraryNode(graph.getNode(out.getNodeName()), graph, node)
            return self.output(inner, out.getOutputString() or "out")
        emit = mtlx_nodes.IMPLEMENTATIONS.get(nd.node)
        if emit is None or port.width == 0:
            raise GraphError(f"node {node.path} ({nd.name}) is not supported by Tessera")
        try:
            return Signal(emit(self, node, port.width), 0, port.width)
        except KeyError as error:  # a variant whose inputs the implementation does not know
            raise GraphError(f"node {node.path} ({nd.name}) has no input {error}; it is not "
                             "supported by Tessera") from None

    # -- emitters (mtlx_nodes) ----------------------------------------------------------

    def op(self, name: str, srcs: list[int], params: list[float] | tuple = ()) -> int:
        register = self.builder.op(name, tuple(srcs), tuple(float(p) for p in params))
        origins = {self.st_origin[s] for s in srcs if s in self.st_origin}
        if len(origins) == 1:
            self.st_origin[register] = origins.pop()
        return register

    def const(self, value: float) -> int:
        return self.builder.constant(vec4(value))

    def const_vector(self, value) -> int:
        return self.builder.constant(vec4(tuple(value), 0.0))

    def matrix(self, node: GraphNode, name: str) -> tuple[float, ...]:
        """A matrix input's constant value (row-major): authored, or a `constant` node's."""
        source = self._source(node, name)
        while isinstance(source, Interface):
            node, name = source.node, source.input
            source = self._source(node, name)
        if isinstance(source, Link):
            if source.node.nodedef.node != "constant":
                raise GraphError(f"input {name} of {node.path} is a matrix driven by "
                                 f"{source.node.path}; only constant matrices are supported")
            return self.matrix(source.node, "value")
        if isinstance(source, Value):
            value = source.value
            return tuple(float(v) for row in value for v in row) if hasattr(value, "GetRow") \
                else tuple(float(v) for v in value)
        default = node.nodedef.inputs[name].default
        if default is None:
            raise GraphError(f"input {name} of {node.path} has no matrix")
        return tuple(default)

    def geometric(self, kind: str, space: str) -> int:
        if kind not in ("position", "normal", "tangent", "bitangent", "viewdirection"):
            raise GraphError(f"geometric property {kind!r} is not supported")
        return self.op(kind, [], [1.0 if space == "world" else 0.0])

    def primvar(self, name: str, default: object, width: int) -> int:
        if not name:
            return self.builder.constant(vec4(default if default is not None else 0.0, 0.0))
        fallback = vec4(default if default is not None else 0.0, 0.0)
        register = self.builder.emit(PrimvarRead(self.builder.fresh(), name, fallback))
        self.builder.primvars[name] = max(width, self.builder.primvars.get(name, 0))
        if width == 2:
            self.st_origin[register] = name
        return register

    def texcoord(self, index: int, width: int) -> int:
        return self.primvar(UV_PRIMVAR if index == 0 else f"{UV_PRIMVAR}{index}", (0.0, 0.0), width)

    def image(self, node: GraphNode, width: int) -> int:
        """MaterialX image: the file through the texture cache at `texcoord`; `default`
        where it cannot be read."""
        value, attr = self._constant_of(node, "file")
        default = self.signal(node, "default")
        default_value = self._constant_value(node, "default")
        fallback = vec4(default_value if default_value is not None else 0.0, 1.0) \
            if width > 1 else vec4(default_value or 0.0)
        wraps, constant_axes = [], []
        for axis, name in enumerate(("uaddressmode", "vaddressmode")):
            mode = str(self.value(node, name) or "periodic")
            if mode not in _ADDRESS:
                self.out.warnings.append(f"node {node.path} input {name}: unknown address "
                                         f"mode {mode!r}; periodic is used")
                mode = "periodic"
            wraps.append(_ADDRESS[mode])
            if mode == "constant":
                constant_axes.append(axis)
        st = self.arg(node, "texcoord")
        color_space = str(attr.GetColorSpace()) if attr is not None and attr.HasColorSpace() \
            else None
        is_color = node.nodedef.outputs["out"].type in ("color3", "color4")
        try:
            if not isinstance(value, Sdf.AssetPath) or not value.path:
                raise TextureError("no file is authored")
            layer = _authoring_layer(attr, self.time)
            if color_space is None and is_color:
                color_space = _document_color_space(node)
            # A colour image nothing names a space for is read as UsdUVTexture's `auto`
            # (the file's metadata, else sRGB for 8-bit RGB/RGBA, else linear), as Arnold
            # reads MaterialX images (arnold-usd test 1485); data images stay raw.
            source_space = "auto" if is_color and color_space is None else "raw"
            if color_space and not is_color and "srgb" in color_space.lower():
                source_space, color_space = "sRGB", None
            request = TextureRequest(asset=value, layer=layer, source_color_space=source_space,
                                     color_space=color_space if is_color else None,
                                     role="color" if is_color else "data",
                                     what=f"texture of {node.path}")
            prepared = self.prepare(request)
        except TextureError as error:
            self.out.warnings.append(f"node {node.path} input file: {error}; its default "
                                     f"{format_value(default_value)} is used")
            return self.aligned(default)
        index = self.builder.texture(TextureFile(prepared, wraps[0], wraps[1]))
        register = self.builder.emit(TextureLookup(self.builder.fresh(), st, index,
                                                   (1.0,) * 4, (0.0,) * 4, fallback))
        if st in self.st_origin:
            self.st_origin[register] = self.st_origin[st]
        if constant_axes:  # MaterialX "constant": the default outside [0, 1]
            outside = self.aligned(default)
            for axis in constant_axes:
                coord = self.op("gather", [st], [axis] * 4)
                register = self.op("ifgreatereq", [coord, self.const(0.0), register, outside])
                register = self.op("ifgreatereq", [self.const(1.0), coord, register, outside])
        return register

    def _constant_value(self, node: GraphNode, name: str) -> object:
        value, _ = self._constant_of(node, name)
        if value is None:
            return node.nodedef.inputs[name].default
        return value


def _document_color_space(node: GraphNode) -> str | None:
    """The `colorspace` of the .mtlx document a USD node was translated from (None for a
    node authored in USD). A library graph's node asks the node the graph implements."""
    while getattr(node, "shader", None) is None and getattr(node, "parent", None) is not None:
        node = node.parent
    shader = getattr(node, "shader", None)
    if shader is None:
        return None
    from tessera.renderer.delegate.mtlx.reader import document_color_space

    return document_color_space(shader.GetPrim())


def _authoring_layer(attr: Usd.Attribute | None, time: Usd.TimeCode) -> Sdf.Layer | None:
    if attr is None:
        return None
    for spec in attr.GetPropertyStack(time):
        if spec.HasDefaultValue() or spec.layer.GetNumTimeSamplesForPath(spec.path):
            return spec.layer
    return None
