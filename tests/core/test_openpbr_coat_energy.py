"""The OpenPBR coat's energy (materials/openpbr.cpp, OpenPbrConstants::coat_return): the
light the coat reflects back down onto the diffuse base is returned, so a white Lambert
under a clear coat keeps all its energy, a coloured one reflects what the spec's albedo
scaling gives, and no base under a coat gains energy; the coated lobes' sampling and
reciprocity; a coated white sphere in a white dome returns the dome."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes
from .test_bsdf import _direction, check_reflection_is_reciprocal, chi_square_p_value
from .test_openpbr import TABLE_ERROR, _albedo, _sphere_scene

ANGLES = [0.0, 45.0, 75.0, 85.0]


def _schlick(f0: float, c: float) -> float:
    return f0 + (1 - f0) * (1 - c) ** 5


@pytest.mark.parametrize("coat_roughness", [0.0, 0.1, 0.3, 0.6])
@pytest.mark.parametrize("coat_ior", [1.5, 2.2])
@pytest.mark.parametrize("theta", ANGLES)
def test_white_furnace_lambert_under_a_clear_coat_keeps_all_energy(coat_roughness, coat_ior, theta):
    """The issue's case (F0 0.04, roughness 0.1) kept 0.918 at 0 degrees and 0.936 at 75
    before the coat returned what it reflects back down."""
    mat = core.OpenPbrSurface(
        base_color=(1, 1, 1), specular_weight=0.0, coat_weight=1.0, coat_roughness=coat_roughness, coat_ior=coat_ior
    )
    mean, err = _albedo(mat, theta)
    assert np.all(np.abs(mean - 1) <= 5 * err + TABLE_ERROR), (mean, err)


@pytest.mark.parametrize("coat_weight", [0.5, 1.0])
@pytest.mark.parametrize("rho", [0.2, 0.7])
@pytest.mark.parametrize("theta", ANGLES)
def test_coloured_lambert_under_a_smooth_coat_reflects_fresnel_plus_the_rest_times_rho(coat_weight, rho, theta):
    """Smooth coat (Schlick, F0 of IOR 1.5), no darkening: E(wo) = w F + (1 - w F) rho, the
    albedo scaling of the OpenPBR spec, MaterialX and Cycles, here from a reciprocal BSDF."""
    mat = core.OpenPbrSurface(
        base_color=(rho, rho, rho),
        specular_weight=0.0,
        coat_weight=coat_weight,
        coat_roughness=0.0,
        coat_ior=1.5,
        coat_darkening=0.0,
    )
    f = coat_weight * _schlick(0.04, np.cos(np.radians(theta)))
    mean, err = _albedo(mat, theta)
    assert np.all(np.abs(mean - (f + (1 - f) * rho)) <= 5 * err + 1e-4), (mean, f + (1 - f) * rho)


@pytest.mark.parametrize("theta", ANGLES)
def test_white_furnace_dielectric_base_under_a_coat_loses_only_its_specular_share(theta):
    """A white opaque dielectric (specular IOR 2 under a coat of 1.5): the diffuse's share
    is returned; what the coat reflects of the base's specular lobe is not (never a gain:
    0.999 at 0 degrees, 0.959 and 0.948 at 75 and 85, where the specular reflects most;
    0.926, 0.912 and 0.929 before the return)."""
    mat = core.OpenPbrSurface(base_color=(1, 1, 1), specular_ior=2.0, coat_weight=1.0, coat_roughness=0.1, coat_ior=1.5)
    mean, err = _albedo(mat, theta)
    assert np.all(mean <= 1 + 5 * err + TABLE_ERROR), (mean, err)
    assert np.all(mean >= (0.995 if theta < 60 else 0.94)), mean


NEVER_GAINS = {
    "mirror_metal": dict(base_color=(1, 1, 1), base_metalness=1.0, specular_roughness=0.0),
    "rough_metal": dict(base_color=(1, 1, 1), base_metalness=1.0, specular_roughness=0.5),
    "f82_metal": dict(base_color=(0.9, 0.7, 0.4), base_metalness=1.0, specular_color=(0.6, 0.8, 1.0),
                      specular_roughness=0.3),
    "rough_glass": dict(transmission_weight=1.0, specular_roughness=0.3),
    "thin_glass": dict(transmission_weight=1.0, specular_roughness=0.3, geometry_thin_walled=True),
    "filmed_dielectric": dict(base_color=(1, 1, 1), thin_film_weight=1.0, thin_film_thickness=0.4),
    "half_metal": dict(base_color=(1, 1, 1), base_metalness=0.5, specular_roughness=0.2),
}


@pytest.mark.parametrize("name", list(NEVER_GAINS))
@pytest.mark.parametrize("coat_roughness", [0.0, 0.3])
@pytest.mark.parametrize("theta", ANGLES)
def test_white_furnace_no_base_gains_energy_under_a_coat(name, coat_roughness, theta):
    mat = core.OpenPbrSurface(**NEVER_GAINS[name], coat_weight=1.0, coat_roughness=coat_roughness, coat_ior=1.5)
    mean, err = _albedo(mat, theta)
    assert np.all(mean <= 1 + 5 * err + TABLE_ERROR), (mean, err)


@pytest.mark.parametrize("roughness", [0.5, 1.0])
@pytest.mark.parametrize("theta", ANGLES)
def test_white_furnace_rough_eon_under_a_coat_is_within_the_lambert_returns_error(roughness, theta):
    """The return assumes a Lambert-shaped base: over EON's rough diffuse it is off, by
    +0.4% at normal incidence and -1.6% at 85 degrees at roughness 1 (docs/materials.md)."""
    mat = core.OpenPbrSurface(base_color=(1, 1, 1), specular_weight=0.0, base_diffuse_roughness=roughness,
                              coat_weight=1.0, coat_roughness=0.3, coat_ior=1.5)
    mean, err = _albedo(mat, theta)
    assert np.all(mean <= 1 + 5 * err + 0.005), (mean, err)
    assert np.all(mean >= 0.98), mean


def test_mirror_metal_under_a_smooth_coat_keeps_exactly_its_two_passes():
    """Nothing is added to the specular base: a white mirror under a smooth coat at normal
    incidence reflects F + (1 - F)^2 (0.9616), where 1 / (1 - E_avg) would give > 1."""
    mat = core.OpenPbrSurface(
        base_color=(1, 1, 1), base_metalness=1.0, specular_roughness=0.0, coat_weight=1.0, coat_roughness=0.0,
        coat_ior=1.5,
    )
    # Both lobes are deltas: the albedo is the sum over lobes of selection probability
    # (the delta sample's pdf) times weight.
    u = np.stack([np.linspace(0, 1, 64, endpoint=False), np.full(64, 0.5), np.full(64, 0.5)], 1).astype(np.float32)
    wo = np.tile(np.array([0, 0, 1], np.float32), (64, 1))
    wi, weight, pdf, delta, ok = core.bsdf_sample(mat, wo, u)
    assert ok.all() and delta.all()
    lobes = {float(p): w for p, w in zip(pdf, weight)}
    assert len(lobes) == 2
    np.testing.assert_allclose(sum(p * w for p, w in lobes.items()), 0.04 + 0.96**2, rtol=0, atol=1e-5)


def test_the_return_is_zero_without_a_coat_and_grows_with_it():
    def coat_return(**kw):
        return np.array(core.openpbr_constants(core.OpenPbrSurface(base_color=(1, 1, 1), **kw))[3])

    assert np.all(coat_return() == 0)
    assert np.all(coat_return(coat_weight=1.0, base_metalness=1.0) == 0)  # no diffuse base
    a, b = coat_return(coat_weight=0.3), coat_return(coat_weight=1.0)
    assert np.all(a > 0) and np.all(b > a)
    # Smooth coat, no specular: Q / P = E_avg / (1 - E_avg), E_avg = F0 + (1 - F0) / 21.
    e = 0.04 + 0.96 / 21
    np.testing.assert_allclose(coat_return(coat_weight=1.0, coat_roughness=0.0, coat_ior=1.5, specular_weight=0.0),
                               e / (1 - e), rtol=1e-5)


COATED = {
    "clear_coat_lambert": dict(base_color=(0.7, 0.3, 0.2), specular_weight=0.0, coat_weight=1.0, coat_roughness=0.1),
    "coat_rough_eon": dict(base_color=(0.5, 0.6, 0.7), base_diffuse_roughness=0.7, coat_weight=0.8, coat_roughness=0.4),
    "coat_film": dict(base_color=(0.4, 0.4, 0.9), thin_film_weight=1.0, coat_weight=1.0, coat_roughness=0.3),
}


@pytest.mark.parametrize("name", list(COATED))
@pytest.mark.parametrize("theta", [10.0, 60.0, 85.0])
def test_coated_sampling_matches_pdf_chi_square(name, theta):
    p_value, chi2 = chi_square_p_value(core.OpenPbrSurface(**COATED[name]), _direction(theta), 200_000,
                                       int(theta * 100) + len(name))
    assert p_value > 0.01 / 9, f"{name} at {theta} deg: chi2={chi2:.1f}, p={p_value:.2e}"


@pytest.mark.parametrize("name", list(COATED))
def test_coated_reflection_is_reciprocal(name):
    check_reflection_is_reciprocal(core.OpenPbrSurface(**COATED[name]), atol=1e-7)


def test_white_furnace_render_of_a_coated_white_sphere_returns_the_dome():
    mat = core.OpenPbrSurface(base_color=(1, 1, 1), specular_weight=0.0, coat_weight=1.0, coat_roughness=0.1,
                              coat_ior=1.5)
    r = scenes.render(_sphere_scene(mat, 0.5, sun=False), scenes.settings(40, 40, samples=32, max_depth=32), ["color"])
    color = r.aovs["color"]
    v = color[color[..., 3] == 1][:, :3].reshape(-1)
    # Depth 32 of a sphere that reflects everything: all but roulette's noise is the dome.
    assert abs(v.mean() - 0.5) <= 5 * v.std(ddof=1) / np.sqrt(v.size) + 0.5 * TABLE_ERROR, v.mean()
    assert r.nan_count == 0
