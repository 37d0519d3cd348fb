"""An emissive triangle seen from near is sampled uniformly in solid angle
(lights/spherical_triangle.h), from afar uniformly by area; and the polynomial sin, cos
and asin it is built on (math/polynomial_trig.h, so that every CPU computes the same
bits) are within a few ulps of numpy's double-precision values.

The triangles are the scene's own: an emissive mesh, committed, whose light the scene
built (lights/triangle.cpp's TriangleLight::prepare, called by Scene::build_lights), so
a wrong corner, normal, side or emission in that set-up fails here."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

CORNERS = np.array([[-0.5, 0.0, -0.4], [0.6, 0.1, -0.3], [0.0, 0.05, 0.7]], np.float32)
EMISSION = (2.0, 0.5, 1.0)
# chi-square, 3 degrees of freedom, p = 1e-4: a correct sampler fails once in 10^4 runs
# (and the seed is fixed, so never).
CHI2_3DOF_1E4 = 21.11
# float32 geometry: a sample's position and pdf agree with the double-precision truth
# to this relative error.
RTOL = 1e-4


def _scene(xform: np.ndarray | None = None, left_handed: bool = False, double_sided: bool = False) -> core.Scene:
    """One emissive triangle, CORNERS in its object space, as the delegate would add it."""
    scene = core.Scene()
    material = scene.add_material(core.PreviewSurface(diffuse_color=(0, 0, 0), emissive_color=EMISSION))
    mesh = scene.add_mesh(CORNERS, np.array([[0, 1, 2]], np.uint32), np.array([material], np.uint32))
    scene.add_instance(mesh, np.eye(4) if xform is None else xform, double_sided=double_sided,
                       left_handed=left_handed)
    scene.commit()
    assert scene.light_count == 1
    return scene


def _world(points: np.ndarray, xform: np.ndarray) -> np.ndarray:
    """USD row vectors: p' = p M."""
    return (np.c_[points.astype(np.float64), np.ones(len(points))] @ xform)[:, :3]


def _front_normal(xform: np.ndarray, left_handed: bool) -> np.ndarray:
    """The world-space front normal by USD's rules: counter-clockwise seen from the front
    (clockwise when leftHanded), and normals transform by the inverse transpose."""
    a, b, c = CORNERS.astype(np.float64)
    n = np.cross(b - a, c - a) * (-1 if left_handed else 1)
    n = n @ np.linalg.inv(xform[:3, :3]).T
    return n / np.linalg.norm(n)


def _solid_angle(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Van Oosterom and Strackee's formula, in double precision."""
    a, b, c = (np.asarray(v, np.float64) - p for v in (a, b, c))
    la, lb, lc = (np.linalg.norm(v) for v in (a, b, c))
    num = abs(np.dot(a, np.cross(b, c)))
    den = la * lb * lc + np.dot(a, b) * lc + np.dot(a, c) * lb + np.dot(b, c) * la
    return float(2 * np.arctan2(num, den))


def _samples(scene: core.Scene, p, n=40000, seed=3):
    rng = np.random.default_rng(seed)
    points = np.tile(np.asarray(p, np.float32), (n, 1))
    wi, Li, pdf, dist = scene.light_sample(0, points, rng.random((n, 2), dtype=np.float32))
    return points, wi, Li, pdf, dist


def _check_light_pdf(scene: core.Scene, points: np.ndarray, wi: np.ndarray, pdf: np.ndarray) -> None:
    """The density MIS weighs a BSDF-sampled hit of the triangle with is the sampler's.
    A direction sampled on an edge may slip past Embree's watertight test: a few in
    10^4 hit nothing, and have no pdf to compare."""
    hit_pdf = scene.light_pdf(0, points, np.ascontiguousarray(wi))
    hit = hit_pdf > 0
    assert hit.mean() > 0.999
    np.testing.assert_allclose(hit_pdf[hit], pdf[hit], rtol=RTOL)


def _barycentrics(q: np.ndarray, corners: np.ndarray = CORNERS) -> np.ndarray:
    a, b, c = corners.astype(np.float64)
    m = np.stack([b - a, c - a], axis=1)  # 3x2
    b12, *_ = np.linalg.lstsq(m, (q - a).T, rcond=None)
    return np.column_stack([1 - b12.sum(axis=0), b12.T])


@pytest.mark.parametrize("p", [(0.0, -0.5, 0.0), (0.9, -0.25, 0.3), (-0.2, -0.08, 0.1)])
def test_a_near_triangle_is_sampled_uniformly_in_solid_angle(p):
    scene = _scene()
    points, wi, Li, pdf, dist = _samples(scene, p)
    ok = pdf > 0
    assert ok.mean() > 0.999
    omega = _solid_angle(np.asarray(p, np.float64), *CORNERS)
    np.testing.assert_allclose(pdf[ok], 1 / omega, rtol=RTOL)
    np.testing.assert_array_equal(Li[ok], np.broadcast_to(np.float32(EMISSION), Li[ok].shape))
    _check_light_pdf(scene, points[ok], wi[ok], pdf[ok])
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
    scene = _scene()
    p = (0.1, -6.0, 0.2)  # area < kNearTriangle * distance^2
    points, wi, _, pdf, dist = _samples(scene, p, n=2000)
    q = points.astype(np.float64) + wi * dist[:, None]
    bary = _barycentrics(q)
    assert np.all(bary > -1e-4)
    # The area pdf in solid angle: d^2 / (cos * area), differing sample by sample.
    n = np.cross(CORNERS[1] - CORNERS[0], CORNERS[2] - CORNERS[0]).astype(np.float64)
    area = np.linalg.norm(n) / 2
    cos = np.abs(wi @ (n / np.linalg.norm(n)))
    np.testing.assert_allclose(pdf, dist**2 / (cos * area), rtol=RTOL)
    _check_light_pdf(scene, points, wi, pdf)


def test_the_back_of_a_one_sided_triangle_gives_no_sample():
    _, _, _, pdf, _ = _samples(_scene(), (0.0, 0.5, 0.0), n=100)  # the winding's normal points to -y
    assert np.all(pdf == 0)


MIRROR_Y = np.diag([1.0, -1.0, 1.0, 1.0])
TURNED = np.array([[0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, 0], [0.3, -0.2, 0.5, 1]], np.float64)  # about y, moved


@pytest.mark.parametrize("double_sided", [False, True])
@pytest.mark.parametrize("left_handed", [False, True])
@pytest.mark.parametrize("xform", [np.eye(4), TURNED, MIRROR_Y, MIRROR_Y @ TURNED], ids=["identity", "turned",
                                                                                          "mirrored", "both"])
def test_the_scene_triangle_emits_from_its_front_face(xform, left_handed, double_sided):
    """The light sits where the instance puts the triangle and emits from the side USD
    calls the front (flipped by leftHanded and again by a mirroring transform), and from
    both sides when double-sided."""
    scene = _scene(xform, left_handed, double_sided)
    corners = _world(CORNERS, xform)
    n = _front_normal(xform, left_handed)
    centroid = corners.mean(axis=0)
    for side in (1, -1):
        p = centroid + side * 0.4 * n + 0.05 * (corners[0] - centroid)
        points, wi, Li, pdf, dist = _samples(scene, p, n=500)
        if side < 0 and not double_sided:
            assert np.all(pdf == 0), "the back of a one-sided emitter gives no sample"
            continue
        assert np.all(pdf > 0)
        np.testing.assert_allclose(pdf, 1 / _solid_angle(p, *corners), rtol=RTOL)
        np.testing.assert_array_equal(Li, np.broadcast_to(np.float32(EMISSION), Li.shape))
        _check_light_pdf(scene, points, wi, pdf)
        q = points.astype(np.float64) + wi * dist[:, None]
        assert np.all(_barycentrics(q, corners) > -1e-3)
        assert np.all(np.abs((q - corners[0]) @ n) < 1e-5)  # on the world-space triangle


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
