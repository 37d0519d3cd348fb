"""A RectLight seen from near is sampled uniformly in its solid angle (lights/rect.h, in
float: the sampler the path stream's lanes share), by area where that solid angle is
below 1e-2 sr. Checked against double-precision geometry: the pdf against the solid
angle (Van Oosterom and Strackee's formula over two triangles), the samples' share of
each quarter of the rectangle against the quarter's share of the solid angle (or of the
area) by chi-square, the samples on the rectangle, and light_pdf (what MIS weighs a
BSDF-sampled hit with) against the sampler's own density."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes

# chi-square, 3 degrees of freedom, p = 1e-4: a correct sampler fails once in 10^4 runs
# (and the seed is fixed, so never).
CHI2_3DOF_1E4 = 21.11
# float32 geometry: the pdf agrees with the double-precision solid angle to this.
RTOL = 1e-4
MIN_SPHERICAL_RECT = 1e-2  # lights/rect.h's kMinSphericalRect

WIDTH, HEIGHT = 0.8, 0.5
# Turned and moved off the axes, so no coordinate is special.
XFORM = scenes.rotate_x(-70) @ np.array(
    [[0.8, 0.6, 0, 0], [-0.6, 0.8, 0, 0], [0, 0, 1, 0], [0.2, 1.3, -0.1, 1]], np.float64)


def _light(xform=XFORM, width=WIDTH, height=HEIGHT) -> core.Light:
    return core.Light(kind=core.LightKind.rect, xform=xform, radiance=(2, 1, 0.5), width=width, height=height)


def _frame(xform=XFORM, width=WIDTH, height=HEIGHT):
    """Centre, half axes and emitting normal (the light's -Z) in the world, in double:
    XFORM is rigid, so the normal is its -Z row."""
    m = np.asarray(xform, np.float64)
    return m[3, :3], m[0, :3] * width / 2, m[1, :3] * height / 2, -m[2, :3]


def _triangle_solid_angle(p, a, b, c) -> float:
    """Van Oosterom and Strackee's formula, in double precision."""
    a, b, c = (np.asarray(x, np.float64) - p for x in (a, b, c))
    la, lb, lc = (np.linalg.norm(x) for x in (a, b, c))
    num = abs(np.dot(a, np.cross(b, c)))
    den = la * lb * lc + np.dot(a, b) * lc + np.dot(a, c) * lb + np.dot(b, c) * la
    return float(2 * np.arctan2(num, den))


def _rect_solid_angle(p, centre, u, v) -> float:
    c00, c10, c11, c01 = centre - u - v, centre + u - v, centre + u + v, centre - u + v
    return _triangle_solid_angle(p, c00, c10, c11) + _triangle_solid_angle(p, c00, c11, c01)


def _quarters(centre, u, v):
    """The four quarters' (centre, half axes), in the order _cell numbers them."""
    return [(centre + sx * u / 2 + sy * v / 2, u / 2, v / 2) for sy in (-1, 1) for sx in (-1, 1)]


def _cell(q, centre, u, v) -> np.ndarray:
    d = q - centre
    return (d @ u > 0).astype(int) + 2 * (d @ v > 0).astype(int)


def _samples(p, n=40000, seed=5, light=None):
    rng = np.random.default_rng(seed)
    points = np.tile(np.asarray(p, np.float32), (n, 1))
    wi, Li, pdf, dist = core.light_sample(light or _light(), points, rng.random((n, 2), dtype=np.float32))
    return points, wi, Li, pdf, dist


def _check_on_rect_and_light_pdf(points, wi, pdf, dist, centre, u, v, n, light=None):
    q = points.astype(np.float64) + wi.astype(np.float64) * dist[:, None]
    # float32 rounding of the direction and distance: a few ulps of the distance.
    tol = 1e-5 + 5e-7 * float(dist.max())
    assert np.all(np.abs((q - centre) @ n) < tol)  # on the plane
    assert np.all(np.abs((q - centre) @ u) <= u @ u + tol * np.linalg.norm(u))  # within the edges
    assert np.all(np.abs((q - centre) @ v) <= v @ v + tol * np.linalg.norm(v))
    # MIS weighs a BSDF-sampled hit with light_pdf: it must be the sampler's density.
    # (A direction through an edge may miss the rectangle in intersect_light: none here
    # have no pdf but a handful at most.)
    hit_pdf = core.light_pdf(light or _light(), points, np.ascontiguousarray(wi))
    hit = hit_pdf > 0
    assert hit.mean() > 0.999
    np.testing.assert_allclose(hit_pdf[hit], pdf[hit], rtol=RTOL)
    return q


@pytest.mark.parametrize("offset", [(0.0, 0.6, 0.0), (0.9, 0.1, 0.4), (0.05, 0.03, -0.02), (-0.7, 0.02, 0.3)],
                         ids=["below", "aside", "close", "grazing"])
def test_a_near_rect_is_sampled_uniformly_in_solid_angle(offset):
    """offset: along the light's X, along its emitting normal, along its Y."""
    centre, u, v, n = _frame()
    p = centre + offset[0] * u / np.linalg.norm(u) + offset[1] * n + offset[2] * v / np.linalg.norm(v)
    omega = _rect_solid_angle(p, centre, u, v)
    assert omega > MIN_SPHERICAL_RECT
    points, wi, Li, pdf, dist = _samples(p)
    ok = pdf > 0
    assert ok.all()
    np.testing.assert_allclose(pdf, 1 / omega, rtol=RTOL)
    np.testing.assert_array_equal(Li, np.broadcast_to(np.float32([2, 1, 0.5]), Li.shape))
    q = _check_on_rect_and_light_pdf(points, wi, pdf, dist, centre, u, v, n)
    shares = np.array([_rect_solid_angle(p, *quarter) for quarter in _quarters(centre, u, v)])
    assert shares.sum() == pytest.approx(omega, rel=1e-9)
    expected = shares / omega * len(q)
    observed = np.bincount(_cell(q, centre, u, v), minlength=4)
    chi2 = float(((observed - expected) ** 2 / expected).sum())
    assert chi2 < CHI2_3DOF_1E4, (observed, expected)


@pytest.mark.parametrize("distance", [8.0, 30.0, 3000.0])
def test_a_rect_of_small_solid_angle_is_sampled_by_area(distance):
    centre, u, v, n = _frame()
    p = centre + distance * n + 0.3 * u
    assert _rect_solid_angle(p, centre, u, v) < MIN_SPHERICAL_RECT
    points, wi, _, pdf, dist = _samples(p, n=8000)
    assert np.all(pdf > 0)
    q = _check_on_rect_and_light_pdf(points, wi, pdf, dist, centre, u, v, n)
    # The area pdf in solid angle: d^2 / (cos * area), sample by sample.
    area = 4 * np.linalg.norm(np.cross(u, v))
    cos = -(wi.astype(np.float64) @ n)
    np.testing.assert_allclose(pdf, dist.astype(np.float64) ** 2 / (cos * area), rtol=RTOL)
    observed = np.bincount(_cell(q, centre, u, v), minlength=4)
    expected = np.full(4, len(q) / 4)
    assert float(((observed - expected) ** 2 / expected).sum()) < CHI2_3DOF_1E4, observed


def test_the_back_of_a_rect_gives_no_sample():
    centre, u, v, n = _frame()
    _, _, _, pdf, _ = _samples(centre - 0.5 * n + 0.1 * u, n=200)
    assert np.all(pdf == 0)
