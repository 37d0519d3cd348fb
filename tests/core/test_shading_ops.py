"""The generic shading-program ops (shading/ops_*.cpp) one at a time through the test
entry point shading_program_eval: per-component math against numpy (values, and the
chain rule on the footprint derivatives against central differences), the geometric
inputs on a known triangle, and MaterialX's noises against a numpy port of MaterialX's
own reference code (mx_noise_reference.py) at sample points."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import mx_noise_reference as ref

RNG = np.random.default_rng(17)
CENTRE = np.array([[0.3, 0.2]], np.float32)
DERIVS = (0.01, -0.02, 0.015, 0.005)  # db1/dx, db2/dx, db1/dy, db2/dy


def _corners(value, slope_1, slope_2):
    """Per-corner primvar values whose interpolation at (b1, b2) is value + b1 s1 + b2 s2
    relative to the centre: the register holds `value` there, with known derivatives."""
    b1, b2 = CENTRE[0]
    q0 = np.asarray(value, np.float32) - b1 * slope_1 - b2 * slope_2
    return np.stack([q0, q0 + slope_1, q0 + slope_2]).astype(np.float32)


def _eval(build, inputs):
    """Runs `build(prog)` after inputs i -> register i (primvar "in{i}"); returns the value
    and derivatives (3, 4) of register 10, and the inputs' own (v, dv/dx, dv/dy)."""
    prog = core.ShadingProgram()
    primvars = {}
    for k, (value, s1, s2) in enumerate(inputs):
        primvars[f"in{k}"] = _corners(value, s1, s2)
        prog.primvar(k, f"in{k}", (0, 0, 0, 0))
    build(prog)
    out = core.shading_program_eval(prog, [10] + list(range(len(inputs))), CENTRE, DERIVS, primvars)
    return out[0, 0], out[0, 1:]


def _random_input(low=-2.0, high=2.0):
    return (RNG.uniform(low, high, 4).astype(np.float32), RNG.uniform(-1, 1, 4).astype(np.float32),
            RNG.uniform(-1, 1, 4).astype(np.float32))


def _mod(x, y):
    return x - y * np.floor(x / y)


def _smoothstep(x, lo, hi):
    t = np.clip((x - lo) / (hi - lo), 0, 1)
    return np.where(x >= hi, 1.0, np.where(x <= lo, 0.0, t * t * (3 - 2 * t)))


PER_COMPONENT = {
    # name: (numpy function, input ranges, whether derivatives are continuous there)
    "absval": (np.abs, [(-2, 2)]),
    "sqrt": (np.sqrt, [(0.5, 3)]),
    "exp": (np.exp, [(-1, 1)]),
    "ln": (np.log, [(0.5, 3)]),
    "sin": (np.sin, [(-3, 3)]),
    "cos": (np.cos, [(-3, 3)]),
    "tan": (np.tan, [(-1, 1)]),
    "asin": (np.arcsin, [(-0.8, 0.8)]),
    "acos": (np.arccos, [(-0.8, 0.8)]),
    "atan": (np.arctan, [(-3, 3)]),
    "fract": (lambda x: x - np.floor(x), [(0.1, 0.9)]),
    "floor": (np.floor, [(-3, 3)]),
    "ceil": (np.ceil, [(-3, 3)]),
    "sign": (np.sign, [(-3, 3)]),
    "add": (np.add, [(-2, 2), (-2, 2)]),
    "subtract": (np.subtract, [(-2, 2), (-2, 2)]),
    "multiply": (np.multiply, [(-2, 2), (-2, 2)]),
    "divide": (np.divide, [(-2, 2), (0.5, 2)]),
    "modulo": (_mod, [(0.1, 0.9), (1.5, 2)]),
    "power": (np.power, [(0.5, 2), (0.5, 2)]),
    "min": (np.minimum, [(-2, 2), (-2, 2)]),
    "max": (np.maximum, [(-2, 2), (-2, 2)]),
    "atan2": (np.arctan2, [(-2, 2), (0.5, 2)]),
    "clamp": (lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi), [(-2, 2), (-1.5, -0.5), (0.5, 1.5)]),
    "mix": (lambda fg, bg, t: bg * (1 - t) + fg * t, [(-2, 2), (-2, 2), (0, 1)]),
    "smoothstep": (_smoothstep, [(-0.5, 1.5), (-0.2, 0.0), (1.0, 1.2)]),
    "remap": (lambda x, il, ih, ol, oh: ol + (x - il) * (oh - ol) / (ih - il),
              [(-2, 2), (-1, -0.5), (0.5, 1), (-3, -2), (2, 3)]),
    "ifgreater": (lambda a, b, x, y: np.where(a > b, x, y), [(-1, 1), (-1, 1), (-2, 2), (-2, 2)]),
    "ifgreatereq": (lambda a, b, x, y: np.where(a >= b, x, y), [(-1, 1), (-1, 1), (-2, 2), (-2, 2)]),
}


@pytest.mark.parametrize("name", sorted(PER_COMPONENT))
def test_per_component_op_matches_numpy_with_derivatives(name):
    f, ranges = PER_COMPONENT[name]
    inputs = [_random_input(lo, hi) for lo, hi in ranges]
    got, regs = _eval(lambda p: p.op(name, 10, list(range(len(inputs)))), inputs)
    values = [r[0].astype(np.float64) for r in regs]
    np.testing.assert_allclose(got[0], f(*values), rtol=2e-6, atol=2e-6)
    h = 1e-4
    for axis in (1, 2):  # d/dx, d/dy: central differences along the inputs' derivatives
        plus = f(*[v + h * r[axis] for v, r in zip(values, regs, strict=True)])
        minus = f(*[v - h * r[axis] for v, r in zip(values, regs, strict=True)])
        np.testing.assert_allclose(got[axis], (plus - minus) / (2 * h), rtol=1e-3, atol=1e-3)


def test_reductions_and_cross():
    a, b = _random_input(), _random_input()
    for name, n, f in [("dot", 3, lambda x, y: np.dot(x[:3], y[:3])),
                       ("magnitude", 2, lambda x, y: np.linalg.norm(x[:2]))]:
        got, regs = _eval(lambda p, name=name, n=n: p.op(name, 10, [0, 1] if name == "dot" else [0], [n]),
                          [a, b])
        np.testing.assert_allclose(got[0], f(regs[0][0], regs[1][0]), rtol=1e-5)
    got, regs = _eval(lambda p: p.op("normalize", 10, [0], [3]), [a])
    v = regs[0][0].astype(np.float64)
    np.testing.assert_allclose(got[0][:3], v[:3] / np.linalg.norm(v[:3]), rtol=1e-5)
    h = 1e-4
    d = regs[0][1][:3]
    fd = ((v[:3] + h * d) / np.linalg.norm(v[:3] + h * d) - (v[:3] - h * d) / np.linalg.norm(v[:3] - h * d)) / (2 * h)
    np.testing.assert_allclose(got[1][:3], fd, rtol=1e-3, atol=1e-4)
    got, regs = _eval(lambda p: p.op("cross", 10, [0, 1]), [a, b])
    np.testing.assert_allclose(got[0][:3], np.cross(regs[0][0][:3], regs[1][0][:3]), rtol=1e-5, atol=1e-6)


def test_gather_swizzles_and_combines():
    a, b = _random_input(), _random_input()
    got, regs = _eval(lambda p: p.op("gather", 10, [0], [2, 0, 1, 3]), [a])
    assert np.array_equal(got, regs[0][:, [2, 0, 1, 3]])
    got, regs = _eval(lambda p: p.op("gather", 10, [0, 1, 1, 0], [3, 0, 2, 1]), [a, b])
    expect = np.stack([regs[0][:, 3], regs[1][:, 0], regs[1][:, 2], regs[0][:, 1]], axis=1)
    assert np.array_equal(got, expect)


def test_bad_ops_are_refused_at_once():
    prog = core.ShadingProgram()
    with pytest.raises(ValueError, match="unknown op 'wobble'"):
        prog.op("wobble", 0, [])
    with pytest.raises(ValueError, match="op 'add' takes 2..2 sources, not 1"):
        prog.op("add", 0, [1])
    prog.constant(0, (1, 1, 1, 1))
    prog.op("add", 1, [0, 5])
    prog.bind("roughness", 1)
    with pytest.raises(ValueError, match=r"instruction 1 \(op add\) reads register 5 before it is written"):
        core.Scene().add_material(core.PreviewSurface(), prog)


def test_geometric_inputs_on_the_unit_triangle():
    # Triangle (0,0,0), (1,0,0), (0,1,0), uvs = xy: P = (b1, b2, 0), N = +z, T = +x, B = +y.
    xform = np.eye(4)
    xform[0, 0], xform[1, 1], xform[2, 2] = 2.0, 1.0, 1.0
    xform[3, :3] = (5, 6, 7)
    prog = core.ShadingProgram()
    for k, (name, space) in enumerate([("position", 0), ("position", 1), ("normal", 1), ("tangent", 1),
                                       ("bitangent", 1)]):
        prog.op(name, k, [], [space])
    out = core.shading_program_eval(prog, [0, 1, 2, 3, 4], CENTRE, DERIVS, None, xform)[0]
    b1, b2 = CENTRE[0]
    np.testing.assert_allclose(out[0, 0, :3], (b1, b2, 0), atol=1e-7)
    np.testing.assert_allclose(out[0, 1, :3], (DERIVS[0], DERIVS[1], 0), atol=1e-7)  # dP/dx
    np.testing.assert_allclose(out[1, 0, :3], (5 + 2 * b1, 6 + b2, 7), atol=1e-6)
    np.testing.assert_allclose(out[1, 2, :3], (2 * DERIVS[2], DERIVS[3], 0), atol=1e-7)
    np.testing.assert_allclose(out[2, 0, :3], (0, 0, 1), atol=1e-7)
    np.testing.assert_allclose(out[3, 0, :3], (1, 0, 0), atol=1e-7)
    np.testing.assert_allclose(out[4, 0, :3], (0, 1, 0), atol=1e-7)


def test_view_direction_is_the_arriving_ray():
    xform = np.eye(4)
    xform[0, 0] = 2.0  # object x is stretched: the object-space direction leans to y
    prog = core.ShadingProgram()
    prog.op("viewdirection", 0, [], [1])
    prog.op("viewdirection", 1, [], [0])
    view = np.array([0.6, 0.0, -0.8], np.float32)
    out = core.shading_program_eval(prog, [0, 1], CENTRE, xform=xform, view=tuple(view))[0]
    np.testing.assert_allclose(out[0, 0, :3], view, atol=1e-7)
    local = np.array([0.3, 0.0, -0.8])
    np.testing.assert_allclose(out[1, 0, :3], local / np.linalg.norm(local), atol=1e-6)


def _noise_points(dims: int, n: int = 160) -> np.ndarray:
    return RNG.uniform(-20, 20, (n, dims)).astype(np.float32)


def _run_noise(name, points, width, extra=(), params=None):
    """The op at each point (constant registers), (N, width)."""
    out = []
    for p in points:
        prog = core.ShadingProgram()
        prog.constant(0, tuple(float(v) for v in p) + (0.0,) * (4 - len(p)))
        srcs = [0]
        for k, v in enumerate(extra):
            prog.constant(1 + k, (float(v),) * 4)
            srcs.append(1 + k)
        prog.op(name, 10, srcs, params or [width])
        out.append(core.shading_program_eval(prog, [10], CENTRE)[0, 0, 0, :width])
    return np.array(out)


@pytest.mark.parametrize("width", [1, 3, 4])
@pytest.mark.parametrize("dims", [2, 3])
def test_perlin_noise_matches_materialx_reference(dims, width):
    points = _noise_points(dims)
    got = _run_noise(f"perlin{dims}d", points, width)
    np.testing.assert_allclose(got, ref.noise(points, dims == 3, width), atol=2e-6)
    assert got.std() > 0.1  # a pattern, not a constant


@pytest.mark.parametrize("width", [1, 2, 3, 4])
def test_fractal_noise_matches_materialx_reference(width):
    points = _noise_points(3, 60)
    got = _run_noise("fractal3d", points, width, extra=(3, 2.0, 0.5))
    np.testing.assert_allclose(got, ref.fractal(points, True, width, 3, 2.0, 0.5), atol=1e-5)
    points = _noise_points(2, 60)
    got = _run_noise("fractal2d", points, width, extra=(4, 2.1, 0.6))
    np.testing.assert_allclose(got, ref.fractal(points, False, width, 4, 2.1, 0.6), atol=1e-5)


@pytest.mark.parametrize("dims", [2, 3])
def test_cell_noise_matches_materialx_reference(dims):
    points = _noise_points(dims)
    np.testing.assert_array_equal(_run_noise(f"cellnoise{dims}d", points, 1)[:, 0], ref.cell_float(points))
    np.testing.assert_array_equal(_run_noise(f"cellnoise{dims}d", points, 3), ref.cell_vec3(points))


@pytest.mark.parametrize("style", [0, 1])
@pytest.mark.parametrize("dims", [2, 3])
def test_worley_noise_matches_materialx_reference(dims, style):
    points = _noise_points(dims, 80)
    for width in (1, 2, 3) if style == 0 else (1, 3):
        got = _run_noise(f"worley{dims}d", points, width, extra=(0.8, style), params=[width, 0])
        np.testing.assert_allclose(got, ref.worley(points, width, 0.8, style), atol=2e-6)


def test_hsv_conversions_match_colorsys():
    # MaterialX's mx_hsv.glsl is Foley & van Dam's, as Python's colorsys (hue in [0, 1)).
    import colorsys

    for rgb in RNG.uniform(0, 1, (40, 3)):
        prog = core.ShadingProgram()
        prog.constant(0, (*rgb, 0.5))
        prog.op("rgbtohsv", 1, [0])
        prog.op("hsvtorgb", 2, [1])
        out = core.shading_program_eval(prog, [1, 2], CENTRE)[0, :, 0]
        np.testing.assert_allclose(out[0, :3], colorsys.rgb_to_hsv(*rgb), atol=2e-6)
        np.testing.assert_allclose(out[1, :3], rgb, atol=2e-6)
        assert out[0, 3] == out[1, 3] == 0.5
