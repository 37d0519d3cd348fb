"""An emissive triangle seen from near is sampled uniformly in solid angle
(lights/spherical_triangle.h), from afar uniformly by area; and the polynomial sin, cos
and asin it is built on (math/polynomial_trig.h, so that every CPU computes the same
bits) are within a few ulps of numpy's double-precision values."""

from __future__ import annotations

import numpy as np
import pytest

from renderer import _core as core

CORNERS = np.array([[-0.5, 0.0, -0.4], [0.6, 0.1, -0.3], [0.0, 0.05, 0.7]], np.float32)
# chi-square, 3 degrees of freedom, p = 1e-4: a correct sampler fails once in 10^4 runs
# (and the seed is fixed, so never).
CHI2_3DOF_1E4 = 21.11


def _solid_angle(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Van Oosterom and Strackee's formula, in double precision."""
    a, b, c = (np.asarray(v, np.float64) - p for v in (a, b, c))
    la, lb, lc = (np.linalg.norm(v) for v in (a, b, c))
    num = abs(np.dot(a, np.cross(b, c)))
    den = la * lb * lc + np.dot(a, b) * lc + np.dot(a, c) * lb + np.dot(b, c) * la
    return float(2 * np.arctan2(num, den))


def _samples(p, n=40000, seed=3):
    rng = np.random.default_rng(seed)
    points = np.tile(np.asarray(p, np.float32), (n, 1))
    wi, pdf, dist = core.emissive_triangle_sample(CORNERS, False, points, rng.random((n, 2), dtype=np.float32))
    return points, wi, pdf, dist


def _barycentrics(q: np.ndarray) -> np.ndarray:
    a, b, c = CORNERS.astype(np.float64)
    m = np.stack([b - a, c - a], axis=1)  # 3x2
    b12, *_ = np.linalg.lstsq(m, (q - a).T, rcond=None)
    return np.column_stack([1 - b12.sum(axis=0), b12.T])


@pytest.mark.parametrize("p", [(0.0, -0.5, 0.0), (0.9, -0.25, 0.3), (-0.2, -0.08, 0.1)])
def test_a_near_triangle_is_sampled_uniformly_in_solid_angle(p):
    points, wi, pdf, dist = _samples(p)
    ok = pdf > 0
    assert ok.mean() > 0.999
    omega = _solid_angle(np.asarray(p, np.float64), *CORNERS)
    np.testing.assert_allclose(pdf[ok], 1 / omega, rtol=1e-4)
    # The four triangles between the edges' midpoints: each direction's share of samples
    # must be its share of the solid angle.
    q = points[ok].astype(np.float64) + wi[ok] * dist[ok, None]
    bary = _barycentrics(q)
    assert np.all(bary > -1e-3)  # every direction meets the triangle
    cell = np.where(bary[:, 0] > 0.5, 0, np.where(bary[:, 1] > 0.5, 1, np.where(bary[:, 2] > 0.5, 2, 3)))
    a, b, c = CORNERS.astype(np.float64)
    ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
    shares = np.array([_solid_angle(np.asarray(p), *t) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    assert shares.sum() == pytest.approx(omega, rel=1e-9)
    expected = shares / omega * ok.sum()
    observed = np.bincount(cell, minlength=4)
    chi2 = float(((observed - expected) ** 2 / expected).sum())
    assert chi2 < CHI2_3DOF_1E4, (observed, expected)


def test_a_far_triangle_is_sampled_by_area():
    p = (0.1, -6.0, 0.2)  # area < kNearTriangle * distance^2
    points, wi, pdf, dist = _samples(p, n=2000)
    q = points.astype(np.float64) + wi * dist[:, None]
    bary = _barycentrics(q)
    assert np.all(bary > -1e-4)
    # The area pdf in solid angle: d^2 / (cos * area), differing sample by sample.
    n = np.cross(CORNERS[1] - CORNERS[0], CORNERS[2] - CORNERS[0]).astype(np.float64)
    area = np.linalg.norm(n) / 2
    cos = np.abs(wi @ (n / np.linalg.norm(n)))
    np.testing.assert_allclose(pdf, dist**2 / (cos * area), rtol=1e-4)


def test_the_back_of_a_one_sided_triangle_gives_no_sample():
    _, _, pdf, _ = _samples((0.0, 0.5, 0.0), n=100)  # the winding's normal points to -y
    assert np.all(pdf == 0)


def test_polynomial_trig_is_within_a_few_ulps():
    x = np.linspace(0, 14, 300001, dtype=np.float32)  # the sampler's angles lie in [0, pi + 6.22]
    s, c, _ = core.polynomial_trig(x)
    xd = x.astype(np.float64)
    assert np.abs(s - np.sin(xd)).max() < 2.5e-7
    assert np.abs(c - np.cos(xd)).max() < 2.5e-7
    u = np.linspace(0, 1, 200001, dtype=np.float32)
    _, _, a = core.polynomial_trig(u)
    ref = np.arcsin(u.astype(np.float64))
    assert np.all(np.abs(a - ref) <= 3e-7 * np.maximum(ref, 1e-30))
    assert a[-1] == np.float32(np.pi / 2)
