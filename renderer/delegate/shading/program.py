"""The shading program description: what the network compiler produces and
`CoreSink` turns into `_core.ShadingProgram` calls (docs in renderer/core/README.md and
the interface of issue 14).

Pure Python and immutable, so the compiler is tested without the core, programs compare
by value (materials that compile to the same program share it) and the recording sink
keeps them as they are.

A program is a list of instructions writing registers (0..63, four floats each),
allocated in topological order: every instruction reads only registers written by an
instruction before it. `bindings` then route register components to UsdPreviewSurface
inputs; inputs without a binding keep the material's constants (MaterialDesc).
"""

from __future__ import annotations

from dataclasses import dataclass

Vec2 = tuple[float, float]
Vec4 = tuple[float, float, float, float]

REGISTER_COUNT = 64
# UsdPreviewSurface inputs a program may drive, with their component count.
BINDABLE_INPUTS: dict[str, int] = {
    "diffuseColor": 3, "emissiveColor": 3, "specularColor": 3, "normal": 3,
    "roughness": 1, "metallic": 1, "opacity": 1, "clearcoat": 1, "clearcoatRoughness": 1,
    "ior": 1, "opacityThreshold": 1,
}
# The colour inputs: textures driving them are converted into the rendering space.
COLOR_INPUTS = ("diffuseColor", "emissiveColor", "specularColor")
WRAP_MODES = ("black", "clamp", "repeat", "mirror", "metadata")
# Bindings that are tangent-space normal maps (the core's names for OpenPBR's included).
NORMAL_INPUTS = frozenset({"normal", "geometry_normal", "coat_normal", "geometry_coat_normal"})


@dataclass(frozen=True)
class TextureFile:
    """`ShadingProgram.add_texture(path, wrap_s, wrap_t)`: a prepared file (tiled,
    MIP-mapped, linear in the rendering space or raw data; may contain `<UDIM>`)."""

    path: str
    wrap_s: str = "metadata"
    wrap_t: str = "metadata"


@dataclass(frozen=True)
class Constant:
    """`prog.constant(dst, value)`."""

    dst: int
    value: Vec4


@dataclass(frozen=True)
class PrimvarRead:
    """`prog.primvar(dst, name, fallback)`: the mesh's primvar `name` at the hit; the
    components it lacks (and meshes without it) take the fallback's."""

    dst: int
    name: str
    fallback: Vec4


@dataclass(frozen=True)
class Transform2d:
    """`prog.transform2d(dst, src, rotation, scale, translation)` (UsdTransform2d):
    dst.xy = translation + R(rotation) (scale * src.xy), zw pass through."""

    dst: int
    src: int
    rotation: float = 0.0
    scale: Vec2 = (1.0, 1.0)
    translation: Vec2 = (0.0, 0.0)


@dataclass(frozen=True)
class TextureLookup:
    """`prog.texture(dst, st_src, texture, scale, bias, fallback)` (UsdUVTexture):
    rgba = lookup(st) * scale + bias; `fallback` where the file cannot be read."""

    dst: int
    st_src: int
    texture: int  # index into ShadingProgramDesc.textures
    scale: Vec4 = (1.0, 1.0, 1.0, 1.0)
    bias: Vec4 = (0.0, 0.0, 0.0, 0.0)
    fallback: Vec4 = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Op:
    """`prog.op(name, dst, srcs, params)`: a generic instruction of the core
    (renderer/core/shading/ops.h; per-component math with derivatives, geometric inputs,
    MaterialX's noises), as MaterialX graphs compile (shading/mtlx_nodes.py)."""

    dst: int
    name: str
    srcs: tuple[int, ...] = ()
    params: tuple[float, ...] = ()


Instruction = Constant | PrimvarRead | Transform2d | TextureLookup | Op


def instruction_reads(ins: Instruction) -> tuple[int, ...]:
    """The registers an instruction reads."""
    if isinstance(ins, Transform2d):
        return (ins.src,)
    if isinstance(ins, TextureLookup):
        return (ins.st_src,)
    if isinstance(ins, Op):
        return ins.srcs
    return ()


@dataclass(frozen=True)
class Binding:
    """`prog.bind(input, src, component)`: UsdPreviewSurface input `input` takes
    components [component, component + n) of register `src` (n from BINDABLE_INPUTS)."""

    input: str
    src: int
    component: int = 0


@dataclass(frozen=True)
class ShadingProgramDesc:
    textures: tuple[TextureFile, ...] = ()
    instructions: tuple[Instruction, ...] = ()
    bindings: tuple[Binding, ...] = ()
    # Primvars the program reads and how many components the mesh should export
    # (the widest reader of each name).
    primvars: tuple[tuple[str, int], ...] = ()
    # The st primvar of the texture that drives `normal` (tangents and `uvs` come from
    # it); None when `normal` is not bound or its st does not come from a primvar.
    normal_st: str | None = None

    @property
    def binds_normal(self) -> bool:
        """Whether a tangent-space normal is bound (UsdPreviewSurface's `normal`, OpenPBR's
        `geometry_normal` / `geometry_coat_normal`): the mesh then needs tangents."""
        return any(b.input in NORMAL_INPUTS for b in self.bindings)

    def bound_inputs(self) -> set[str]:
        return {b.input for b in self.bindings}

    def validate(self) -> None:
        """The core's own checks (add_material raises ValueError on them), in Python:
        registers read before written, bad texture indices, unknown inputs."""
        written: set[int] = set()
        for i, ins in enumerate(self.instructions):
            reads = instruction_reads(ins)
            if isinstance(ins, TextureLookup):
                if not 0 <= ins.texture < len(self.textures):
                    raise ValueError(f"instruction {i}: texture index {ins.texture} out of range")
            for r in reads:
                if r not in written:
                    raise ValueError(f"instruction {i} reads register {r} before it is written")
            if not 0 <= ins.dst < REGISTER_COUNT:
                raise ValueError(f"instruction {i}: register {ins.dst} out of range")
            written.add(ins.dst)
        for b in self.bindings:
            if b.input not in BINDABLE_INPUTS:
                raise ValueError(f"unknown input {b.input!r}")
            if b.src not in written:
                raise ValueError(f"binding {b.input} reads register {b.src} before it is written")
            if not 0 <= b.component <= 4 - BINDABLE_INPUTS[b.input]:
                raise ValueError(f"binding {b.input}: component {b.component} out of range")
