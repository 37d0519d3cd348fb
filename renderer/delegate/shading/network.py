"""The UsdShade network compiler: a UsdPreviewSurface and the network behind its inputs
become MaterialDesc constants and a ShadingProgramDesc (program.py).

Connections are followed with UsdShade's ConnectableAPI (GetConnectedSources): through
Material and NodeGraph interface inputs and NodeGraph outputs down to a shader output,
or to the attribute whose value applies. Nodes are the specification's (nodes.py), each
input read with its spec default; a node used by several inputs is compiled once and
its register shared, registers are allocated in topological order (an instruction only
reads registers written before it).

Bad networks never stop the material: a cycle, an unknown node id, a type mismatch (a
connection whose width differs from the input's), a connection to a missing prim, or a
texture that cannot be read gives a warning naming the node and the input (the problem
is reported on the Material prim), and the input falls back to its own value: the
deepest authored value along the connection chain, else the spec default. A texture
whose file cannot be read uses its `fallback` when one is authored (what UsdUVTexture's
fallback is for), else its consumers fall back as above.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from tessera.renderer._usd import Sdf, Usd, UsdShade
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.records import MaterialDesc
from tessera.renderer.delegate.shading import nodes
from tessera.renderer.delegate.shading.program import (
    BINDABLE_INPUTS,
    COLOR_INPUTS,
    REGISTER_COUNT,
    Binding,
    Constant,
    Instruction,
    PrimvarRead,
    ShadingProgramDesc,
    TextureFile,
    TextureLookup,
    Transform2d,
    Vec4,
)
from tessera.renderer.delegate.shading.textures import TextureError, TextureRequest

# UsdPreviewSurface input -> MaterialDesc field.
DESC_FIELDS: dict[str, str] = {
    "diffuseColor": "diffuse_color", "emissiveColor": "emissive_color",
    "useSpecularWorkflow": "use_specular_workflow", "specularColor": "specular_color",
    "metallic": "metallic", "roughness": "roughness", "clearcoat": "clearcoat",
    "clearcoatRoughness": "clearcoat_roughness", "opacity": "opacity",
    "opacityThreshold": "opacity_threshold", "ior": "ior", "normal": "normal",
}
# Read by no renderer path here: a warning when authored (docs/usd-support.md).
IGNORED_INPUTS = {
    "displacement": "displacement is not supported (no bump or displacement mapping); ignored",
    "occlusion": "occlusion is ignored (a path tracer computes occlusion itself)",
}
_WRAPS = {"black": "black", "clamp": "clamp", "repeat": "repeat", "mirror": "mirror",
          "useMetadata": "metadata"}
_TEXTURE_COMPONENT = {"r": 0, "g": 1, "b": 2, "a": 3, "rgb": 0}

# Prepares a texture file for the core: returns the path to hand add_texture, raises
# TextureError naming what is wrong (textures.TexturePreparer.prepare).
Prepare = Callable[[TextureRequest], str]


@dataclass
class CompiledMaterial:
    desc: MaterialDesc
    program: ShadingProgramDesc | None
    warnings: list[str] = field(default_factory=list)
    time_varying: list[Usd.Attribute] = field(default_factory=list)
    # An OpenPBR surface (mtlx_network.py): OpenPBR parameter name -> constant; `program`
    # then binds OpenPBR parameter names. None: a UsdPreviewSurface (`desc`).
    openpbr: dict[str, object] | None = None


class NetworkError(Exception):
    """A part of the network that cannot be compiled; the message names node and input."""


@dataclass
class _Chain:
    """Where a shading attribute's value comes from, after following connections.

    `output` is a shader output (its prim and name) when the chain ends at one; `attrs`
    are the inputs passed on the way (the attribute itself first), whose authored values
    are the fallbacks."""

    attrs: list[Usd.Attribute]
    output: tuple[UsdShade.Shader, str, str] | None = None  # (shader, output name, type)
    error: str | None = None

    def value_attr(self) -> Usd.Attribute | None:
        """The attribute whose value applies when no node drives the input: the deepest
        one with an authored value."""
        for attr in reversed(self.attrs):
            if attr.HasAuthoredValue():
                return attr
        return None


@dataclass(frozen=True)
class _Signal:
    """A node output in a register: components [component, component + width)."""

    register: int
    component: int
    width: int


class _ProgramBuilder:
    def __init__(self) -> None:
        self.instructions: list[Instruction] = []
        self.textures: list[TextureFile] = []
        self.bindings: list[Binding] = []
        self.primvars: dict[str, int] = {}
        self.st_origin: dict[int, str] = {}  # register -> primvar its st came from
        self._constants: dict[Vec4, int] = {}

    def register(self) -> int:
        n = len(self.instructions)
        if n >= REGISTER_COUNT:
            raise NetworkError(f"the network needs more than {REGISTER_COUNT} registers")
        return n

    def emit(self, instruction: Instruction) -> int:
        self.instructions.append(instruction)
        return instruction.dst

    def constant(self, value: Vec4) -> int:
        found = self._constants.get(value)
        if found is None:
            found = self.emit(Constant(self.register(), value))
            self._constants[value] = found
        return found

    def texture(self, file: TextureFile) -> int:
        if file not in self.textures:
            self.textures.append(file)
        return self.textures.index(file)

    def build(self, normal_st: str | None) -> ShadingProgramDesc | None:
        if not self.bindings:
            return None
        program = ShadingProgramDesc(tuple(self.textures), tuple(self.instructions),
                                     tuple(self.bindings), tuple(sorted(self.primvars.items())),
                                     normal_st)
        program.validate()
        return program


def _vec4(value, pad: float = 0.0) -> Vec4:
    values = [float(v) for v in value] if hasattr(value, "__len__") else [float(value)]
    values = (values + [pad] * 4)[:4]
    return (values[0], values[1], values[2], values[3])


def _width_of(value) -> int:
    if isinstance(value, (str, Sdf.AssetPath)):
        return 0
    return len(value) if hasattr(value, "__len__") else 1


def _name(attr: Usd.Attribute) -> str:
    return UsdShade.Utils.GetBaseNameAndType(attr.GetName())[0]


class NetworkCompiler:
    """Compiles the UsdPreviewSurface of a material at a time."""

    def __init__(self, color: ColorManager, prepare: Prepare):
        self.color = color
        self.prepare = prepare

    def compile(self, material: UsdShade.Material, surface: UsdShade.Shader,
                time: Usd.TimeCode) -> CompiledMaterial:
        return _Compilation(self, material, surface, time).run()


class _Compilation:
    """One material's compilation (its warnings, registers and memo)."""

    def __init__(self, compiler: NetworkCompiler, material: UsdShade.Material,
                 surface: UsdShade.Shader, time: Usd.TimeCode):
        self.color = compiler.color
        self.prepare = compiler.prepare
        self.material = material
        self.surface = surface
        self.time = time
        self.out = CompiledMaterial(MaterialDesc(), None)
        self.program = _ProgramBuilder()
        self._memo: dict[tuple[str, str], int | None] = {}
        self._active: set[str] = set()  # nodes being compiled: meeting one again is a cycle
        self._varying: dict[str, Usd.Attribute] = {}
        self._consumer = ""  # the input whose connection is being compiled (for warnings)

    # -- the surface --------------------------------------------------------------------

    def run(self) -> CompiledMaterial:
        surface_def = nodes.NODES[nodes.PREVIEW_SURFACE]
        normal_register: int | None = None
        for name, port in surface_def.inputs.items():
            shader_input = self.surface.GetInput(name)
            if not shader_input:
                continue
            chain = self._follow(shader_input.GetAttr())
            authored = chain.output is not None or chain.value_attr() is not None
            if name in IGNORED_INPUTS:
                if authored or chain.error:
                    self.out.warnings.append(f"input {name}: {IGNORED_INPUTS[name]}")
                continue
            if name == "opacityMode":
                value = self._value(chain, port, f"input {name}")
                if str(value) != "transparent":
                    self.out.warnings.append(
                        f"input opacityMode {value!r} is not supported: opacity is read as "
                        "'transparent' (it scales the diffuse and specular response)")
                continue
            where = f"input {name}"
            if name == "diffuseColor" and self._reads_display_color(chain):
                # The mesh's displayColor as vertex colours: the Lambert lanes' fast path.
                self.out.desc.use_vertex_color = True
                continue
            if chain.output is not None:
                signal = self._signal(chain, port, name, where)
                # Interface-only inputs (useSpecularWorkflow, opacityThreshold) never get a
                # signal: _signal warns and they fall back to their values below.
                if signal is not None and name in BINDABLE_INPUTS:
                    self.program.bindings.append(Binding(name, signal.register, signal.component))
                    if name == "normal":
                        normal_register = signal.register
                    continue
            if chain.error and chain.output is None:
                self.out.warnings.append(f"{where} {chain.error}; "
                                         f"{self._fallback_note(chain, port)}")
            self._set_constant(name, port, chain, where)
        normal_st = self.program.st_origin.get(normal_register) if normal_register is not None \
            else None
        self.out.program = self.program.build(normal_st)
        self.out.time_varying = list(self._varying.values())
        return self.out

    def _reads_display_color(self, chain: _Chain) -> bool:
        if chain.output is None or chain.error:
            return False
        shader, output, _ = chain.output
        if str(shader.GetShaderId() or "") != nodes.PRIMVAR_READER_PREFIX + "float3":
            return False
        varname = self._node_chain(shader, "varname").value_attr()
        return varname is not None and str(varname.Get(self.time) or "") == "displayColor"

    def _set_constant(self, name: str, port: nodes.Port, chain: _Chain, where: str) -> None:
        attr = chain.value_attr()
        if attr is None:
            return  # MaterialDesc holds the spec default
        value = self._attr_value(attr, port, where)
        if value is None:
            return
        field_name = DESC_FIELDS[name]
        if name == "useSpecularWorkflow":
            value = bool(int(value))
        elif name in COLOR_INPUTS:
            value = self.color.attribute_color(attr, value)
        elif port.width == 1:
            value = float(value)
        else:
            value = tuple(float(v) for v in value)
        setattr(self.out.desc, field_name, value)

    # -- connections --------------------------------------------------------------------

    def _follow(self, attr: Usd.Attribute) -> _Chain:
        """Follow `attr`'s connections through interface inputs and NodeGraph outputs to a
        shader output, or to the last input on the way."""
        chain = _Chain([attr])
        seen = {str(attr.GetPath())}
        current = attr
        while True:
            sources, invalid = UsdShade.ConnectableAPI.GetConnectedSources(current)
            if not sources:
                if invalid:
                    chain.error = (f"is connected to {invalid[0]}, which does not exist")
                return chain
            if len(sources) > 1:
                chain.error = (f"has {len(sources)} connections; the first "
                               f"({sources[0].source.GetPath()}) is used")
            source = sources[0]
            prim = source.source.GetPrim()
            is_output = source.sourceType == UsdShade.AttributeType.Output
            target = (source.source.GetOutput(source.sourceName) if is_output
                      else source.source.GetInput(source.sourceName))
            target_attr = target.GetAttr()
            key = str(target_attr.GetPath())
            if key in seen:
                chain.error = f"its connections form a cycle through {key}"
                return chain
            seen.add(key)
            if is_output and prim.IsA(UsdShade.Shader):
                chain.output = (UsdShade.Shader(prim), str(source.sourceName),
                                str(source.typeName))
                return chain
            if not is_output:
                chain.attrs.append(target_attr)  # an interface input: its value applies
            current = target_attr

    def _value(self, chain: _Chain, port: nodes.Port, where: str):
        """The constant value of a chain that ends at no node: authored, else default."""
        attr = chain.value_attr()
        if attr is None:
            return port.default
        value = self._attr_value(attr, port, where)
        return port.default if value is None else value

    def _attr_value(self, attr: Usd.Attribute, port: nodes.Port, where: str):
        value = attr.Get(self.time)
        if value is None:
            return None
        if attr.ValueMightBeTimeVarying():
            self._varying[str(attr.GetPath())] = attr
        if port.width and _width_of(value) != port.width:
            self.out.warnings.append(
                f"{where}: {attr.GetPath()} holds a {attr.GetTypeName()} value, the spec's "
                f"{port.name} is {port.type}; the spec default {port.default} is used")
            return None
        if port.type == "asset" and not isinstance(value, Sdf.AssetPath):
            self.out.warnings.append(f"{where}: {attr.GetPath()} is not an asset path; ignored")
            return None
        if port.type in ("token", "string"):
            return str(value)
        return value

    def _fallback_note(self, chain: _Chain, port: nodes.Port) -> str:
        attr = chain.value_attr()
        if attr is not None:
            return f"the value authored on {attr.GetPath()} is used"
        return f"the spec default {port.default} is used"

    # -- nodes --------------------------------------------------------------------------

    def _signal(self, chain: _Chain, port: nodes.Port, consumer: str, where: str) -> _Signal | None:
        """The register that holds the node output `chain` ends at, compiled on first
        use; None (with a warning) when it cannot be used, and the caller falls back."""
        shader, output, _authored_type = chain.output
        node_path = str(shader.GetPath())
        shader_id = str(shader.GetShaderId() or "")
        if chain.error:
            self.out.warnings.append(f"{where} {chain.error}")
        node = nodes.node_def(shader_id)
        fallback = self._fallback_note(chain, port)
        if node is None or node.id == nodes.PREVIEW_SURFACE:
            self.out.warnings.append(
                f"{where} is connected to {node_path}, whose id {shader_id or '(none)'!r} is "
                f"not a node of the UsdPreviewSurface spec; {fallback}")
            return None
        out_port = node.outputs.get(output)
        if out_port is None:
            self.out.warnings.append(
                f"{where} is connected to {node_path}.outputs:{output}, which {shader_id} does "
                f"not have (outputs: {', '.join(node.outputs)}); {fallback}")
            return None
        if port.interface_only:
            self.out.warnings.append(
                f"{where} is interface-only (the spec allows no node output here) but is "
                f"connected to {node_path}; {fallback}")
            return None
        if out_port.width != port.width:
            extra = " (UsdPrimvarReader_string gives no shading signal)" if \
                shader_id == nodes.PRIMVAR_READER_PREFIX + "string" else ""
            self.out.warnings.append(
                f"{where} ({port.type}) is connected to {node_path}.outputs:{output} "
                f"({out_port.type}){extra}: a type mismatch; {fallback}")
            return None
        role = "color" if consumer in COLOR_INPUTS else "data"
        if output == "a" and (node_path, "color") in self._memo:
            role = "color"  # colour conversion never touches alpha: share the texture
        key = (node_path, role if node.id == nodes.UV_TEXTURE else "")
        if key in self._memo:
            register = self._memo[key]
            if register is None:
                self.out.warnings.append(f"{where}: node {node_path} cannot be used (see "
                                         f"above); {fallback}")
                return None
        elif node_path in self._active:
            self.out.warnings.append(
                f"{where}: node {node_path} is part of a cycle (it depends on its own "
                f"output); {fallback}")
            return None
        else:
            self._active.add(node_path)
            self._consumer = where
            try:
                register = self._compile_node(shader, node, role)
            except NetworkError as error:
                sep = " " if str(error).startswith("input ") else ": "
                self.out.warnings.append(f"{where}: node {node_path}{sep}{error}; {fallback}")
                register = None
            finally:
                self._active.discard(node_path)
            self._memo[key] = register
        if register is None:
            return None
        component = _TEXTURE_COMPONENT.get(output, 0) if node.id == nodes.UV_TEXTURE else 0
        return _Signal(register, component, out_port.width)

    def _compile_node(self, shader: UsdShade.Shader, node: nodes.NodeDef, role: str) -> int | None:
        if node.id == nodes.UV_TEXTURE:
            return self._texture(shader, node, role)
        if node.id == nodes.TRANSFORM_2D:
            return self._transform2d(shader, node)
        return self._primvar_reader(shader, node)

    def _node_chain(self, shader: UsdShade.Shader, name: str) -> _Chain:
        shader_input = shader.GetInput(name)
        return self._follow(shader_input.GetAttr()) if shader_input else _Chain([])

    def _constant_input(self, shader: UsdShade.Shader, node: nodes.NodeDef, name: str):
        """An input of a node read as a constant (interface connections followed); a
        connection to a node output here is warned about and its value used."""
        port = node.inputs[name]
        chain = self._node_chain(shader, name)
        where = f"node {shader.GetPath()} input {name}"
        if chain.error:
            self.out.warnings.append(f"{where} {chain.error}")
        if chain.output is not None:
            self.out.warnings.append(
                f"{where} is connected to {chain.output[0].GetPath()}, but Tessera reads "
                f"{name} as a constant; {self._fallback_note(chain, port)}")
        return self._value(chain, port, where)

    def _st_input(self, shader: UsdShade.Shader, node: nodes.NodeDef, name: str) -> int:
        """A float2 input (UsdUVTexture st, UsdTransform2d in) as a register."""
        port = node.inputs[name]
        chain = self._node_chain(shader, name)
        where = f"node {shader.GetPath()} input {name}"
        if chain.output is not None:
            signal = self._signal(chain, port, name, where)
            if signal is not None:
                return signal.register  # float2 signals always start at component 0
        elif chain.error:
            self.out.warnings.append(f"{where} {chain.error}")
        if chain.output is None and chain.value_attr() is None and node.id == nodes.UV_TEXTURE:
            self.out.warnings.append(
                f"{where} is not connected: the spec's default st (0, 0) reads one texel "
                "everywhere (connect a UsdPrimvarReader_float2 of \"st\")")
        return self.program.constant(_vec4(self._value(_Chain(chain.attrs), port, where)))

    def _primvar_reader(self, shader: UsdShade.Shader, node: nodes.NodeDef) -> int | None:
        if node.id == nodes.PRIMVAR_READER_PREFIX + "string":
            raise NetworkError("UsdPrimvarReader_string gives no shading signal")
        varname = str(self._constant_input(shader, node, "varname") or "")
        fallback = self._constant_input(shader, node, "fallback")
        width = node.outputs["result"].width
        if not varname:
            self.out.warnings.append(f"node {shader.GetPath()} input varname is empty: the "
                                     "reader gives its fallback")
            return self.program.constant(_vec4(fallback))
        register = self.program.emit(PrimvarRead(self.program.register(), varname,
                                                 _vec4(fallback)))
        self.program.primvars[varname] = max(width, self.program.primvars.get(varname, 0))
        if width == 2:
            self.program.st_origin[register] = varname
        return register

    def _transform2d(self, shader: UsdShade.Shader, node: nodes.NodeDef) -> int:
        src = self._st_input(shader, node, "in")
        rotation = float(self._constant_input(shader, node, "rotation"))
        scale = tuple(float(v) for v in self._constant_input(shader, node, "scale"))
        translation = tuple(float(v) for v in self._constant_input(shader, node, "translation"))
        register = self.program.emit(Transform2d(self.program.register(), src, rotation,
                                                 scale, translation))
        if src in self.program.st_origin:
            self.program.st_origin[register] = self.program.st_origin[src]
        return register

    def _texture(self, shader: UsdShade.Shader, node: nodes.NodeDef, role: str) -> int | None:
        path = shader.GetPath()
        consumer = self._consumer
        file_chain = self._node_chain(shader, "file")
        file_attr = file_chain.value_attr()
        asset = self._constant_input(shader, node, "file")
        wraps = []
        for name in ("wrapS", "wrapT"):
            token = str(self._constant_input(shader, node, name))
            if token not in _WRAPS:
                self.out.warnings.append(f"node {path} input {name}: unknown wrap mode "
                                         f"{token!r}; useMetadata is used")
                token = "useMetadata"
            wraps.append(_WRAPS[token])
        scale = _vec4(self._constant_input(shader, node, "scale"))
        bias = _vec4(self._constant_input(shader, node, "bias"))
        fallback_chain = self._node_chain(shader, "fallback")
        fallback = _vec4(self._constant_input(shader, node, "fallback"))
        source_space = str(self._constant_input(shader, node, "sourceColorSpace"))
        if source_space not in ("auto", "raw", "sRGB"):
            self.out.warnings.append(f"node {path} input sourceColorSpace: unknown value "
                                     f"{source_space!r}; auto is used")
            source_space = "auto"
        st = self._st_input(shader, node, "st")
        try:
            if not isinstance(asset, Sdf.AssetPath) or not asset.path:
                raise TextureError("no file is authored")
            request = TextureRequest(
                asset=asset, layer=_authoring_layer(file_attr, self.time),
                source_color_space=source_space,
                color_space=str(file_attr.GetColorSpace()) if file_attr is not None
                and file_attr.HasColorSpace() else None,
                role=role, what=f"texture of {path}")
            prepared = self.prepare(request)
        except TextureError as error:
            if fallback_chain.value_attr() is not None:
                self.out.warnings.append(
                    f"{consumer}: node {path} input file: {error}; the texture's "
                    f"authored fallback {fallback} is used")
                return self.program.constant(fallback)
            raise NetworkError(f"input file: {error}") from None
        index = self.program.texture(TextureFile(prepared, wraps[0], wraps[1]))
        register = self.program.emit(TextureLookup(self.program.register(), st, index, scale,
                                                   bias, fallback))
        if st in self.program.st_origin:
            self.program.st_origin[register] = self.program.st_origin[st]
        return register


def _authoring_layer(attr: Usd.Attribute | None, time: Usd.TimeCode) -> Sdf.Layer | None:
    """The layer whose opinion gives `attr` its value (asset paths are relative to it)."""
    if attr is None:
        return None
    for spec in attr.GetPropertyStack(time):
        if spec.HasDefaultValue() or spec.layer.GetNumTimeSamplesForPath(spec.path):
            return spec.layer
    return None
