"""MaterialX standard-library nodes as core shading-program instructions.

Only the nodes the library implements in code need an entry here: a node whose
definition the library gives as a node graph (tiledimage, ramp4, place2d, separate3,
triplanarprojection, checkerboard, the colour-space transforms, the `FA` variants...) is
compiled by expanding that graph (mtlx_network.py), so it means exactly what MaterialX
says. Each entry reads its inputs through the compilation (`c.arg`, `c.value`), emits
instructions and returns the output's register; semantics follow the library's genglsl
implementations (libraries/stdlib/genglsl).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tessera.renderer.delegate.shading.mtlx_graph import GraphNode
    from tessera.renderer.delegate.shading.mtlx_network import MtlxCompilation

# c, node, output width -> register holding the output at component 0.
Emit = Callable[["MtlxCompilation", "GraphNode", int], int]

_UNARY = ("absval", "floor", "ceil", "round", "fract", "sign", "sqrt", "exp", "ln", "sin", "cos",
          "tan", "asin", "acos")
_BINARY = ("add", "subtract", "multiply", "divide", "modulo", "power", "min", "max")


def _unary(op: str) -> Emit:
    return lambda c, node, width: c.op(op, [c.arg(node, "in")])


def _binary(op: str) -> Emit:
    return lambda c, node, width: c.op(op, [c.arg(node, "in1"), c.arg(node, "in2")])


def _inputs(op: str, *names: str) -> Emit:
    return lambda c, node, width: c.op(op, [c.arg(node, n) for n in names])


def _passthrough(name: str) -> Emit:
    return lambda c, node, width: c.arg(node, name)


def _if(op: str) -> Emit:
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        has_in = "in1" in node.nodedef.inputs  # the boolean-output variants have none
        in1 = c.arg(node, "in1") if has_in else c.const(1.0)
        in2 = c.arg(node, "in2") if has_in else c.const(0.0)
        return c.op(op, [c.arg(node, "value1"), c.arg(node, "value2"), in1, in2])
    return emit


def _reduce(op: str, *names: str) -> Emit:
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        n = node.nodedef.inputs[names[0]].width
        return c.op(op, [c.arg(node, name) for name in names], [n])
    return emit


def _invert(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    return c.op("subtract", [c.arg(node, "amount"), c.arg(node, "in")])


def _atan2(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    return c.op("atan2", [c.arg(node, "iny"), c.arg(node, "inx")])


def _luminance(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    # mx_luminance: dot(in.rgb, lumacoeffs) in rgb; alpha passes through.
    inp = c.arg(node, "in")
    lum = c.op("dot", [inp, c.arg(node, "lumacoeffs")], [3])
    return c.op("gather", [lum, lum, lum, inp], [0, 0, 0, 3]) if width == 4 else lum


def _extract(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    index = int(c.value(node, "index") or 0)
    return c.op("gather", [c.arg(node, "in")], [index] * 4)


def _combine(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    lanes: list[tuple[int, int]] = []
    for name, port in node.nodedef.inputs.items():
        if not name.startswith("in"):
            continue
        signal = c.signal(node, name)
        lanes += [(signal.register, signal.component + k) for k in range(port.width)]
    lanes = (lanes + [lanes[-1]] * 4)[:4]
    return c.op("gather", [r for r, _ in lanes], [k for _, k in lanes])


def _convert(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    return c.arg(node, "in")  # the leaf converts: boolean/integer -> float


def _geometric(op: str) -> Emit:
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        space = str(c.value(node, "space") or "object")
        return c.geometric(op, space)
    return emit


def _texcoord(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    return c.texcoord(int(c.value(node, "index") or 0), width)


def _geompropvalue(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    name = str(c.value(node, "geomprop") or "")
    default = c.value(node, "default")
    return c.primvar(name, default, width)


def _geomcolor(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    return c.primvar("displayColor", (1.0, 1.0, 1.0, 1.0), width)


def _noise(op: str, coord: str, pivot: bool) -> Emit:
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        raw = c.op(op, [c.arg(node, coord)], [width])
        scaled = c.op("multiply", [raw, c.arg(node, "amplitude")])
        return c.op("add", [scaled, c.arg(node, "pivot")]) if pivot else scaled
    return emit


def _fractal(op: str, coord: str) -> Emit:
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        raw = c.op(op, [c.arg(node, coord), c.arg(node, "octaves"), c.arg(node, "lacunarity"),
                        c.arg(node, "diminish")], [width])
        return c.op("multiply", [raw, c.arg(node, "amplitude")])
    return emit


def _cellnoise(op: str, coord: str) -> Emit:
    return lambda c, node, width: c.op(op, [c.arg(node, coord)], [width])


def _worley(op: str, coord: str) -> Emit:
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        style = c.arg(node, "style") if "style" in node.nodedef.inputs else c.const(0.0)
        return c.op(op, [c.arg(node, coord), c.arg(node, "jitter"), style], [width, 0])
    return emit


def _ramp(low: str, high: str, axis: int) -> Emit:
    # mx_ramplr / mx_ramptb: mix(low, high, clamp(texcoord[axis], 0, 1)).
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        t = c.op("gather", [c.arg(node, "texcoord")], [axis] * 4)
        t = c.op("clamp", [t, c.const(0.0), c.const(1.0)])
        return c.op("mix", [c.arg(node, high), c.arg(node, low), t])
    return emit


def _split(low: str, high: str, axis: int) -> Emit:
    # mx_splitlr / mx_splittb: low below `center`, high from it on (the library's aastep
    # antialiases the edge over a pixel; here it is a step).
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        t = c.op("gather", [c.arg(node, "texcoord")], [axis] * 4)
        return c.op("ifgreatereq", [t, c.arg(node, "center"), c.arg(node, high), c.arg(node, low)])
    return emit


def _normalmap(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    # mx_normalmap: (in * 2 - 1) with xy scaled, normalised; kept in tangent space (the
    # surfaces' normal inputs are tangent-space: the core applies the shading frame).
    value = c.op("subtract", [c.op("multiply", [c.arg(node, "in"), c.const(2.0)]), c.const(1.0)])
    scale = c.signal(node, "scale")
    if scale.width == 1:
        s = c.aligned(scale)
        xy = c.op("gather", [s, s, c.const(1.0), c.const(1.0)], [0, 0, 0, 0])
    else:
        s = c.aligned(scale)
        xy = c.op("gather", [s, s, c.const(1.0), c.const(1.0)], [0, 1, 0, 0])
    return c.op("normalize", [c.op("multiply", [value, xy])], [3])


def _rotate2d(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    # mx_rotate_vector2: (ca x + sa y, -sa x + ca y), the amount in degrees.
    radians = c.op("multiply", [c.arg(node, "amount"), c.const(0.017453292519943295)])
    sa, ca = c.op("sin", [radians]), c.op("cos", [radians])
    v = c.arg(node, "in")
    x, y = c.op("gather", [v], [0] * 4), c.op("gather", [v], [1] * 4)
    rx = c.op("add", [c.op("multiply", [ca, x]), c.op("multiply", [sa, y])])
    ry = c.op("subtract", [c.op("multiply", [ca, y]), c.op("multiply", [sa, x])])
    return c.op("gather", [rx, ry], [0, 0, 0, 0])


def _transformmatrix(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    # mx_transformmatrix: GLSL's mat * v over MaterialX's row-major values is v as a row
    # vector times the matrix as written (padded with w = 1 up to the matrix's size).
    rows = c.matrix(node, "mat")
    size = 3 if len(rows) == 9 else 4
    v = c.arg(node, "in")
    total = None
    for k in range(size):
        row = rows[k * size:(k + 1) * size]
        term = c.const_vector(row) if k >= width else \
            c.op("multiply", [c.op("gather", [v], [k] * 4), c.const_vector(row)])
        total = term if total is None else c.op("add", [total, term])
    return total


def _rotate3d(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    # mx_rotate_vector3: in c + cross(in, axis) s + axis dot(axis, in) (1 - c), degrees.
    v = c.arg(node, "in")
    axis = c.op("normalize", [c.arg(node, "axis")], [3])
    radians = c.op("multiply", [c.arg(node, "amount"), c.const(0.017453292519943295)])
    sa, ca = c.op("sin", [radians]), c.op("cos", [radians])
    along = c.op("multiply", [axis, c.op("dot", [axis, v], [3])])
    return c.op("add", [c.op("add", [c.op("multiply", [v, ca]),
                                     c.op("multiply", [c.op("cross", [v, axis]), sa])]),
                        c.op("multiply", [along, c.op("subtract", [c.const(1.0), ca])])])


def _blend(kind: str) -> Emit:
    # The compositing nodes (stdlib_genglsl_impl.mtlx): mix * blend(fg, bg) + (1 - mix) * bg;
    # burn and dodge are 0 where their division would be by (nearly) zero.
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        fg, bg = c.arg(node, "fg"), c.arg(node, "bg")
        one = c.const(1.0)
        if kind == "plus":
            blended = c.op("add", [bg, fg])
        elif kind == "minus":
            blended = c.op("subtract", [bg, fg])
        elif kind == "difference":
            blended = c.op("absval", [c.op("subtract", [bg, fg])])
        elif kind == "screen":
            blended = c.op("subtract", [one, c.op("multiply", [c.op("subtract", [one, fg]),
                                                               c.op("subtract", [one, bg])])])
        elif kind == "burn":
            blended = c.op("subtract", [one, c.op("divide", [c.op("subtract", [one, bg]), fg])])
        else:  # dodge
            blended = c.op("divide", [bg, c.op("subtract", [one, fg])])
        result = c.op("mix", [blended, bg, c.arg(node, "mix")])
        if kind in ("burn", "dodge"):
            denominator = fg if kind == "burn" else c.op("subtract", [one, fg])
            result = c.op("ifgreatereq", [c.op("absval", [denominator]), c.const(1.1920929e-07),
                                          result, c.const(0.0)])
        return result
    return emit


def _mask(inside: bool) -> Emit:
    def emit(c: MtlxCompilation, node: GraphNode, width: int) -> int:
        mask = c.arg(node, "mask")
        if not inside:
            mask = c.op("subtract", [c.const(1.0), mask])
        return c.op("multiply", [c.arg(node, "in"), mask])
    return emit


def _image(c: MtlxCompilation, node: GraphNode, width: int) -> int:
    return c.image(node, width)


IMPLEMENTATIONS: dict[str, Emit] = {
    **{op: _unary(op) for op in _UNARY},
    **{op: _binary(op) for op in _BINARY},
    "constant": _passthrough("value"),
    "dot": _passthrough("in"),
    "convert": _convert,
    "invert": _invert,
    "atan2": _atan2,
    "clamp": _inputs("clamp", "in", "low", "high"),
    "mix": _inputs("mix", "fg", "bg", "mix"),
    "smoothstep": _inputs("smoothstep", "in", "low", "high"),
    "remap": _inputs("remap", "in", "inlow", "inhigh", "outlow", "outhigh"),
    "ifgreater": _if("ifgreater"),
    "ifgreatereq": _if("ifgreatereq"),
    "ifequal": _if("ifequal"),
    "dotproduct": _reduce("dot", "in1", "in2"),
    "magnitude": _reduce("magnitude", "in"),
    "normalize": _reduce("normalize", "in"),
    "crossproduct": _reduce("cross", "in1", "in2"),
    "luminance": _luminance,
    "extract": _extract,
    "combine2": _combine,
    "combine3": _combine,
    "combine4": _combine,
    "position": _geometric("position"),
    "normal": _geometric("normal"),
    "tangent": _geometric("tangent"),
    "bitangent": _geometric("bitangent"),
    "viewdirection": _geometric("viewdirection"),
    "texcoord": _texcoord,
    "geompropvalue": _geompropvalue,
    "geomcolor": _geomcolor,
    "image": _image,
    "noise2d": _noise("perlin2d", "texcoord", True),
    "noise3d": _noise("perlin3d", "position", True),
    "fractal2d": _fractal("fractal2d", "texcoord"),
    "fractal3d": _fractal("fractal3d", "position"),
    "cellnoise2d": _cellnoise("cellnoise2d", "texcoord"),
    "cellnoise3d": _cellnoise("cellnoise3d", "position"),
    "worleynoise2d": _worley("worley2d", "texcoord"),
    "worleynoise3d": _worley("worley3d", "position"),
    "ramplr": _ramp("valuel", "valuer", 0),
    "ramptb": _ramp("valueb", "valuet", 1),
    "splitlr": _split("valuel", "valuer", 0),
    "splittb": _split("valueb", "valuet", 1),
    "normalmap": _normalmap,
    "rotate2d": _rotate2d,
    "rotate3d": _rotate3d,
    **{kind: _blend(kind) for kind in ("plus", "minus", "difference", "screen", "burn", "dodge")},
    "inside": _mask(True),
    "outside": _mask(False),
    "transformmatrix": _transformmatrix,
    "hsvtorgb": _unary("hsvtorgb"),
    "rgbtohsv": _unary("rgbtohsv"),
}
