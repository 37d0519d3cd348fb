"""OpenPBR's coat_normal: the coat lobe shades in its own frame (tangent-space input, as
`normal`), the base in its own; furnaces, sampling and reciprocity with a tilted coat,
and renders through a Scene with coat_normal driven by a program."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes
from .test_bsdf import _direction, _sample, chi_square_p_value
from .test_openpbr import TABLE_ERROR, _albedo


def _tilt(deg: float) -> tuple[float, float, float]:
    t = np.radians(deg)
    return (float(np.sin(t)), 0.0, float(np.cos(t)))


def _rotation_y(deg: float) -> np.ndarray:
    t = np.radians(deg)
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _in_plane(theta_deg: np.ndarray) -> np.ndarray:
    """Directions in the xz plane at signed angles from +z (positive towards +x)."""
    t = np.radians(theta_deg)
    return np.stack([np.sin(t), np.zeros_like(t), np.cos(t)], axis=1).astype(np.float32)


def test_a_tilted_coat_alone_is_the_upright_coat_turned():
    """A coat over nothing (black base): with its normal tilted by R, f(wo, wi) and the
    sampling density are the upright coat's at R^-1 wo, R^-1 wi, wherever both directions
    are above both the coat's and the base's planes."""
    coat = dict(base_weight=0.0, specular_weight=0.0, coat_weight=1.0, coat_roughness=0.35)
    tilted = core.OpenPbrSurface(**coat, coat_normal=_tilt(20.0))
    upright = core.OpenPbrSurface(**coat)
    r = _rotation_y(20.0)
    rng = np.random.default_rng(6)
    wo = rng.normal(size=(10000, 3))
    wi = rng.normal(size=(10000, 3))
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    wo_c, wi_c = wo @ r, wi @ r  # R^-1 applied to row vectors
    keep = (wo[:, 2] > 0.05) & (wi[:, 2] > 0.05) & (wo_c[:, 2] > 0.05) & (wi_c[:, 2] > 0.05)
    wo, wi, wo_c, wi_c = (a[keep].astype(np.float32) for a in (wo, wi, wo_c, wi_c))
    assert keep.sum() > 1000
    # f |cos_i| with the coat's own cosine (what keeps the coat's energy its own albedo).
    np.testing.assert_allclose(
        core.bsdf_eval(tilted, wo, wi), core.bsdf_eval(upright, wo_c, wi_c), rtol=2e-4, atol=1e-6
    )
    np.testing.assert_allclose(core.bsdf_pdf(tilted, wo, wi), core.bsdf_pdf(upright, wo_c, wi_c), rtol=2e-4, atol=1e-6)


def test_a_flat_coat_normal_is_no_coat_normal():
    wo = np.stack([_direction(a) for a in (5.0, 30.0, 60.0, 80.0)])
    rng = np.random.default_rng(1)
    wi = rng.normal(size=(4, 3)).astype(np.float32)
    wi[:, 2] = np.abs(wi[:, 2])
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    mat = dict(base_color=(0.3, 0.5, 0.2), coat_weight=1.0, coat_roughness=0.2)
    a = core.bsdf_eval(core.OpenPbrSurface(**mat), wo, wi)
    # (0, 0, 2) normalises to +z: the coat's frame is the base's, the same bits.
    b = core.bsdf_eval(core.OpenPbrSurface(**mat, coat_normal=(0.0, 0.0, 2.0)), wo, wi)
    np.testing.assert_array_equal(a, b)


def test_a_tilted_coat_normal_moves_the_coat_highlight_not_the_base_one():
    """A white coat over a red metal: green is the coat's reflection alone, red minus
    green the metal's. Tilting the coat's normal by 12 degrees turns the coat's peak by
    24 degrees about the mirror direction and leaves the metal's peak where it was."""
    mat = dict(
        base_metalness=1.0,
        base_color=(1.0, 0.0, 0.0),
        specular_color=(1.0, 0.0, 0.0),
        specular_roughness=0.15,
        coat_weight=1.0,
        coat_roughness=0.1,
    )
    angles = np.arange(-80.0, 80.01, 0.25)
    wi = _in_plane(angles)
    wo = np.tile(_in_plane(np.array([30.0])), (len(angles), 1))
    peaks = {}
    for tilt in (0.0, 12.0):
        f = core.bsdf_eval(core.OpenPbrSurface(**mat, coat_normal=_tilt(tilt)), wo, wi)
        peaks[tilt] = (angles[np.argmax(f[:, 1])], angles[np.argmax(f[:, 0] - f[:, 1])])
    # Mirror of wo (at +30 degrees) about the base normal: -30; about a normal tilted by
    # 12 degrees towards +x: -30 + 24.
    assert peaks[0.0][0] == pytest.approx(-30.0, abs=1.0), peaks
    assert peaks[12.0][0] == pytest.approx(-6.0, abs=1.0), peaks
    assert peaks[0.0][1] == pytest.approx(-30.0, abs=1.0), peaks
    assert peaks[12.0][1] == pytest.approx(peaks[0.0][1], abs=0.5), peaks


def test_a_smooth_tilted_coat_mirrors_about_its_own_normal():
    mat = core.OpenPbrSurface(
        base_weight=0.0, specular_weight=0.0, coat_weight=1.0, coat_roughness=0.0, coat_normal=_tilt(10.0)
    )
    wo = _in_plane(np.array([40.0]))[0]
    wi, weight, pdf, delta, ok = _sample(mat, wo, 1000, seed=3)
    assert ok.all() and delta.all()
    n = np.array(_tilt(10.0), np.float32)
    mirror = 2 * np.dot(wo, n) * n - wo
    np.testing.assert_allclose(wi, np.broadcast_to(mirror, wi.shape), atol=1e-5)
    # The coat's Fresnel at its own incidence, 30 degrees (Schlick, coat_ior 1.6).
    f0 = ((1.6 - 1) / 2.6) ** 2
    np.testing.assert_allclose(weight[0], f0 + (1 - f0) * (1 - np.cos(np.radians(30.0))) ** 5, rtol=1e-4)


TILTED = {
    "tilted_coat_over_white": dict(base_color=(1, 1, 1), coat_weight=1.0, coat_roughness=0.25, coat_normal=_tilt(25.0)),
    "tilted_smooth_coat_over_white": dict(
        base_color=(1, 1, 1), coat_weight=1.0, coat_roughness=0.0, coat_normal=(0.3, -0.2, 0.93)
    ),
    "tilted_coat_over_metal": dict(
        base_metalness=1.0, base_color=(1, 1, 1), coat_weight=1.0, coat_roughness=0.3, coat_normal=_tilt(-20.0)
    ),
}


@pytest.mark.parametrize("name", list(TILTED))
@pytest.mark.parametrize("theta", [0.0, 45.0, 75.0, 85.0])
def test_white_furnace_with_a_tilted_coat_never_gains_energy(name, theta):
    mean, err = _albedo(core.OpenPbrSurface(**TILTED[name]), theta)
    assert np.all(mean <= 1 + 5 * err + TABLE_ERROR), (mean, err)
    # Seen at grazing angles against a coat tilted away, the coat reflects at its own
    # grazing incidence and what it sends below the base's plane is lost (0.46 measured at
    # 75-85 degrees over the metal): a floor against black, not a target.
    assert np.all(mean >= 0.35), mean


CHI2_CASES = [(m, a) for m in ("tilted_coat_over_white", "tilted_coat_over_metal") for a in (10.0, 50.0, 80.0)]
ALPHA = 0.01 / len(CHI2_CASES)


@pytest.mark.parametrize("name,theta", CHI2_CASES)
def test_tilted_coat_sampling_matches_pdf_chi_square(name, theta):
    mat = core.OpenPbrSurface(**{**TILTED[name], "base_color": (0.4, 0.6, 0.3)})
    p_value, chi2 = chi_square_p_value(mat, _direction(theta), 200_000, int(theta * 31) + len(name))
    assert p_value > ALPHA, f"{name} at {theta} deg: chi2={chi2:.1f}, p={p_value:.2e}"


def test_a_tilted_coat_is_reciprocal_in_its_own_frame():
    """The coat's f (its f |cos| over its own cosine) is symmetric in wo and wi. (Under it,
    the base's f |cos| is over the base's cosine, its coupling to the coat symmetric: the
    BSDF is reciprocal lobe by lobe, each in its own frame.)"""
    n = np.array(_tilt(25.0))
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3000, 3))
    b = rng.normal(size=(3000, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    keep = (a[:, 2] > 0.05) & (b[:, 2] > 0.05) & (a @ n > 0.05) & (b @ n > 0.05)
    a, b = a[keep].astype(np.float32), b[keep].astype(np.float32)
    coat = core.OpenPbrSurface(
        base_weight=0.0, specular_weight=0.0, coat_weight=1.0, coat_roughness=0.3, coat_normal=tuple(n)
    )
    ca, cb = (a @ n)[:, None], (b @ n)[:, None]
    np.testing.assert_allclose(core.bsdf_eval(coat, a, b) / cb, core.bsdf_eval(coat, b, a) / ca, rtol=2e-5, atol=1e-7)


def _program_sphere(bindings: dict[str, tuple[float, ...]]):
    """The coated sphere of _sphere_scene with its material's inputs driven by constants."""
    prog = core.ShadingProgram()
    for register, (name, value) in enumerate(bindings.items()):
        prog.constant(register, (*value, 0.0, 0.0, 0.0)[:4])
        prog.bind(name, register, 0)
    scene = core.Scene()
    m = scene.add_material(core.OpenPbrSurface(base_color=(0.2, 0.3, 0.6), coat_weight=1.0, coat_roughness=0.1), prog)
    points, tris, normals = scenes.uv_sphere(1.0, rings=48)
    scenes.add_mesh(scene, points, tris, m, normals)
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(0.2, 0.2, 0.2), camera_visible=True))
    scene.add_light(core.Light(kind=core.LightKind.distant, radiance=(3, 3, 3), angle=5.0, xform=scenes.rotate_x(-50)))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 0, 4), focal_length=50))
    scene.commit()
    return scene


def test_a_program_driven_coat_normal_reaches_the_coat():
    """Bound to a flat (0, 0, 1) the render is that of the material with coat_normal left
    alone, bit for bit; bound to a tilted normal the coat's highlight moves."""
    s = scenes.settings(24, 24, samples=8, seed=2)
    unbound = scenes.render(_program_sphere({"coat_roughness": (0.1,)}), s, ["color"]).aovs["color"]
    flat = scenes.render(_program_sphere({"coat_normal": (0.0, 0.0, 1.0)}), s, ["color"]).aovs["color"]
    np.testing.assert_array_equal(unbound, flat)
    tilted = scenes.render(_program_sphere({"coat_normal": (0.5, 0.0, 0.866)}), s, ["color"]).aovs["color"]
    assert np.all(np.isfinite(tilted))
    assert np.abs(tilted - unbound).max() > 0.05
