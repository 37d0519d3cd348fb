"""Registers of a MaterialX program: signals (a node output's register components),
constants, and the builder that emits instructions over virtual registers (common
subexpressions shared, exact identities folded) and allocates them onto the core's 64 by
liveness."""

from __future__ import annotations

from dataclasses import dataclass, replace

from tessera.renderer.delegate.shading.program import (
    REGISTER_COUNT,
    Binding,
    Constant,
    Instruction,
    Op,
    ShadingProgramDesc,
    TextureFile,
    TextureLookup,
    Vec4,
    instruction_reads,
)


class RegisterError(Exception):
    """More registers live at once than the core has."""


@dataclass(frozen=True)
class Signal:
    """A node output in a (virtual) register: components [component, component + width)."""

    register: int
    component: int
    width: int


def vec4(value, pad: float | None = None) -> Vec4:
    """A value as a register constant. `pad` None: the components past the value's width
    repeat its last one (nothing reads them, and (1, 1) then reads as the uniform 1 the
    identity folding below recognises); else they are `pad` (fallbacks)."""
    if isinstance(value, (bool, int, float)):
        v = float(value)
        return (v, v, v, v) if pad is None else (v, pad, pad, pad)
    values = [float(v) for v in value]
    fill = values[-1] if pad is None and values else (0.0 if pad is None else pad)
    values = (values + [fill] * 4)[:4]
    return (values[0], values[1], values[2], values[3])


def format_value(value: object) -> str:
    """A value for messages: floats to 6 significant digits."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(format_value(v) for v in value) + ")"
    return str(value)


class RegisterBuilder:
    """Instructions over virtual registers, then allocated onto the core's 64."""

    def __init__(self) -> None:
        self.instructions: list[Instruction] = []
        self.textures: list[TextureFile] = []
        self.primvars: dict[str, int] = {}
        self._constants: dict[Vec4, int] = {}
        self._ops: dict[tuple, int] = {}  # common subexpressions: (name, srcs, params)
        self.uniform: set[int] = set()  # registers whose four components are equal
        self.values: dict[int, Vec4] = {}  # constant registers' values
        self._next = 0

    def fresh(self) -> int:
        self._next += 1
        return self._next - 1

    def emit(self, instruction: Instruction) -> int:
        self.instructions.append(instruction)
        return instruction.dst

    def constant(self, value: Vec4) -> int:
        if value not in self._constants:
            self._constants[value] = self.emit(Constant(self.fresh(), value))
            self.values[self._constants[value]] = value
            if len(set(value)) == 1:
                self.uniform.add(self._constants[value])
        return self._constants[value]

    def op(self, name: str, srcs: tuple[int, ...], params: tuple[float, ...]) -> int:
        if name == "gather" and len(set(srcs)) == 1 and srcs[0] in self.uniform:
            return srcs[0]  # a uniform register reads the same in every lane
        # Identities of the library graphs' defaults (tiledimage's x 1 / 1, - 0): exact in
        # value and derivatives, so they cost nothing.
        one, zero = (1.0,) * 4, (0.0,) * 4
        if len(srcs) == 2:
            a, b = (self.values.get(r) for r in srcs)
            if (name in ("multiply", "divide") and b == one) or \
                    (name in ("add", "subtract") and b == zero):
                return srcs[0]
            if (name == "multiply" and a == one) or (name == "add" and a == zero):
                return srcs[1]
        key = (name, srcs, params)
        if key not in self._ops:
            self._ops[key] = self.emit(Op(self.fresh(), name, srcs, params))
            if name == "gather" and len(set(params)) == 1 and len(set(srcs)) == 1:
                self.uniform.add(self._ops[key])
        return self._ops[key]

    def texture(self, file: TextureFile) -> int:
        if file not in self.textures:
            self.textures.append(file)
        return self.textures.index(file)

    def build(self, bindings: list[Binding], normal_st: str | None,
              check_inputs: bool = True) -> ShadingProgramDesc | None:
        if not bindings:
            return None
        # Keep only what the bindings need, then allocate by liveness (linear scan): a
        # register is free after its last reader; bindings hold theirs to the end.
        needed = {b.src for b in bindings}
        kept: list[Instruction] = []
        for ins in reversed(self.instructions):
            if ins.dst in needed:
                needed.discard(ins.dst)
                needed.update(instruction_reads(ins))
                kept.append(ins)
        kept.reverse()
        last_use: dict[int, int] = {}
        for k, ins in enumerate(kept):
            for r in instruction_reads(ins):
                last_use[r] = k
        for b in bindings:
            last_use[b.src] = len(kept)
        physical: dict[int, int] = {}
        free = list(range(REGISTER_COUNT - 1, -1, -1))
        out: list[Instruction] = []
        for k, ins in enumerate(kept):
            reads = instruction_reads(ins)
            mapped = tuple(physical[r] for r in reads)
            for r in set(reads):
                if last_use.get(r) == k:
                    free.append(physical.pop(r))
            if not free:
                raise RegisterError(f"the graph needs more than {REGISTER_COUNT} registers at once")
            physical[ins.dst] = free.pop()
            out.append(_remap(ins, physical[ins.dst], mapped))
            if ins.dst not in last_use:  # never read (a dead write the slice kept)
                free.append(physical.pop(ins.dst))
        final = [replace(b, src=physical[b.src]) for b in bindings]
        program = ShadingProgramDesc(tuple(self.textures), tuple(out), tuple(final),
                                     tuple(sorted(self.primvars.items())), normal_st)
        if check_inputs:  # OpenPBR names are checked by the core (openpbr-core's bind)
            program.validate()
        return program


def _remap(ins: Instruction, dst: int, reads: tuple[int, ...]) -> Instruction:
    if isinstance(ins, Op):
        return replace(ins, dst=dst, srcs=reads)
    if isinstance(ins, TextureLookup):
        return replace(ins, dst=dst, st_src=reads[0])
    return replace(ins, dst=dst)
