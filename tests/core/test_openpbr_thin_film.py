"""OpenPBR's thin film (materials/thin_film.*, piecewise_fresnel.*): the Belcour & Barla
reflectance against the Airy reflectance integrated over the spectrum independently,
white furnaces with the film on, its sampling, reciprocity and the thin_film_weight mix."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

from .test_bsdf import _direction, check_reflection_is_reciprocal, chi_square_p_value
from .test_openpbr import TABLE_ERROR, _albedo

# Belcour & Barla's Gaussian fits of the CIE XYZ matching functions (their supplemental
# code, as MaterialX's mx_eval_sensitivity): (amplitude, position in 1/m, variance) per
# lobe; x has two lobes. As spectra over wavenumber k they are (a / sqrt 2) exp(-(k -
# pos)^2 / (4 var)), whose Fourier transforms are the code's closed form.
CMF = {
    0: [(5.4856e-13, 1.6810e06, 4.3278e09), (9.7470e-14, 2.2399e06, 4.5282e09)],
    1: [(4.4201e-13, 1.7953e06, 9.3046e09)],
    2: [(5.2481e-13, 2.2084e06, 6.6121e09)],
}
CMF_NORM = 1.0685e-7
XYZ_TO_CIE_RGB = np.array(
    [[2.3706743, -0.9000405, -0.4706338], [-0.5138850, 1.4253036, 0.0885814], [0.0052982, -0.0146949, 1.0093968]]
)


def airy_reflectance_normal_incidence(n1: float, n2: float, n3: float, d_m: float, k: np.ndarray) -> np.ndarray:
    """|r|^2 of a film of index n2 and thickness d between n1 and n3, at wavenumbers k
    (1/m): the Airy sum of every internal reflection, in closed form."""
    r12 = (n1 - n2) / (n1 + n2)
    r23 = (n2 - n3) / (n2 + n3)
    phase = np.exp(1j * 2 * np.pi * (2 * n2 * d_m) * k)
    r = (r12 + r23 * phase) / (1 + r12 * r23 * phase)
    return np.abs(r) ** 2


def spectral_rgb(reflectance) -> np.ndarray:
    k = np.linspace(0.6e6, 3.4e6, 40001)
    xyz = np.zeros(3)
    for i, lobes in CMF.items():
        cmf = sum(a / np.sqrt(2) * np.exp(-((k - pos) ** 2) / (4 * var)) for a, pos, var in lobes)
        xyz[i] = np.trapezoid(reflectance(k) * cmf, k) / CMF_NORM
    return np.clip(XYZ_TO_CIE_RGB @ xyz, 0, 1)


def _mirror_weight(**film) -> np.ndarray:
    """The reflectance of a smooth, black OpenPBR dielectric seen at normal incidence: its
    one lobe's delta sample weight."""
    mat = core.OpenPbrSurface(base_weight=0.0, specular_roughness=0.0, **film)
    wo = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
    wi, weight, pdf, delta, ok = core.bsdf_sample(mat, wo, np.full((4, 3), 0.5, np.float32))
    assert ok.all() and delta.all()
    np.testing.assert_allclose(wi, wo, atol=1e-6)  # the mirror direction
    return weight[0]


@pytest.mark.parametrize(
    "thickness_um,film_ior,substrate_ior",
    [(0.3, 1.33, 1.5), (0.5, 1.4, 1.5), (0.25, 2.0, 1.5), (0.8, 1.6, 1.3), (0.4, 1.3, 2.4)],
)
def test_normal_incidence_matches_the_spectrally_integrated_airy_reflectance(thickness_um, film_ior, substrate_ior):
    ours = _mirror_weight(
        specular_ior=substrate_ior, thin_film_weight=1.0, thin_film_thickness=thickness_um, thin_film_ior=film_ior
    )
    expected = spectral_rgb(
        lambda k: airy_reflectance_normal_incidence(1.0, film_ior, substrate_ior, thickness_um * 1e-6, k)
    )
    # The series stops at its third Fourier term (the next is below r123^4 ~ 1e-3 of the
    # amplitude here) and runs in float: within 1e-3 (measured: 1.5e-4).
    np.testing.assert_allclose(ours, expected, atol=1e-3)
    # Not the film-less reflectance: the film changes the colour.
    assert np.abs(ours - ((substrate_ior - 1) / (substrate_ior + 1)) ** 2).max() > 0.01


def test_a_vanishing_film_leaves_the_bare_interface():
    """At 0.1 nm the film's phase is nothing: what remains is the Fresnel reflectance of air
    on the substrate, ((n - 1) / (n + 1))^2, whatever the film's index."""
    for film_ior in (1.2, 2.0):
        ours = _mirror_weight(specular_ior=1.5, thin_film_weight=1.0, thin_film_thickness=1e-4, thin_film_ior=film_ior)
        np.testing.assert_allclose(ours, 0.04, atol=1e-4)


def test_a_thick_film_fades_to_the_incoherent_sum():
    """A 20 um film is many coherence lengths thick: the spectral integral averages its
    fringes away, leaving R12 + T^2 R23 / (1 - R12 R23) (grey)."""
    n1, n2, n3 = 1.0, 1.4, 1.5
    r12, r23 = ((n1 - n2) / (n1 + n2)) ** 2, ((n2 - n3) / (n2 + n3)) ** 2
    incoherent = r12 + (1 - r12) ** 2 * r23 / (1 - r12 * r23)
    ours = _mirror_weight(specular_ior=n3, thin_film_weight=1.0, thin_film_thickness=20.0, thin_film_ior=n2)
    np.testing.assert_allclose(ours, incoherent, atol=1e-4)


FILMS = {
    "film_over_white": dict(
        base_color=(1, 1, 1), specular_roughness=0.4, thin_film_weight=1.0, thin_film_thickness=0.4, thin_film_ior=1.8
    ),
    "smooth_film_over_white": dict(
        base_color=(1, 1, 1), specular_roughness=0.0, thin_film_weight=1.0, thin_film_thickness=0.35, thin_film_ior=2.2
    ),
    "half_film_over_white": dict(
        base_color=(1, 1, 1), specular_roughness=0.2, thin_film_weight=0.5, thin_film_thickness=0.6, thin_film_ior=1.5
    ),
    "film_over_white_metal": dict(
        base_metalness=1.0, base_color=(1, 1, 1), specular_roughness=0.3, thin_film_weight=1.0, thin_film_ior=1.5
    ),
    "film_coated_white": dict(
        base_color=(1, 1, 1),
        specular_roughness=0.3,
        coat_weight=1.0,
        coat_roughness=0.2,
        thin_film_weight=1.0,
        thin_film_thickness=0.3,
        thin_film_ior=2.0,
    ),
}


@pytest.mark.parametrize("name", ["film_over_white", "smooth_film_over_white", "half_film_over_white"])
@pytest.mark.parametrize("theta", [0.0, 45.0, 75.0])
def test_white_furnace_film_over_white_lambert_keeps_all_energy(name, theta):
    """The diffuse base takes, channel by channel, what the filmed specular does not
    reflect (the film's albedo is tabulated from the same piecewise Fresnel the lobe
    evaluates): a white base under a film reflects everything, Z = 5 plus the tables'
    error."""
    mean, err = _albedo(core.OpenPbrSurface(**FILMS[name]), theta)
    assert np.all(np.abs(mean - 1) <= 5 * err + TABLE_ERROR), (mean, err)


@pytest.mark.parametrize("name", list(FILMS))
@pytest.mark.parametrize("theta", [0.0, 45.0, 75.0, 85.0])
def test_white_furnace_with_thin_film_never_gains_energy(name, theta):
    mean, err = _albedo(core.OpenPbrSurface(**FILMS[name]), theta)
    assert np.all(mean <= 1 + 5 * err + TABLE_ERROR), (mean, err)


SAMPLED = ["film_over_white", "film_over_white_metal", "film_coated_white"]
CHI2_CASES = [(m, a) for m in SAMPLED for a in (10.0, 50.0, 80.0)]
ALPHA = 0.01 / len(CHI2_CASES)


@pytest.mark.parametrize("name,theta", CHI2_CASES)
def test_thin_film_sampling_matches_pdf_chi_square(name, theta):
    mat = core.OpenPbrSurface(**{**FILMS[name], "base_color": (0.3, 0.5, 0.7)})
    p_value, chi2 = chi_square_p_value(mat, _direction(theta), 200_000, int(theta * 77) + len(name))
    assert p_value > ALPHA, f"{name} at {theta} deg: chi2={chi2:.1f}, p={p_value:.2e}"


@pytest.mark.parametrize("name", list(FILMS))
def test_thin_film_reflection_is_reciprocal(name):
    check_reflection_is_reciprocal(core.OpenPbrSurface(**FILMS[name]), atol=1e-7)


def _pairs(n=1500, seed=2):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, 3)).astype(np.float32)
    b = rng.normal(size=(n, 3)).astype(np.float32)
    a[:, 2] = np.abs(a[:, 2]) + 0.05
    b[:, 2] = np.abs(b[:, 2]) + 0.05
    return a / np.linalg.norm(a, axis=1, keepdims=True), b / np.linalg.norm(b, axis=1, keepdims=True)


def test_thin_film_weight_zero_is_no_film_to_the_bit():
    wo, wi = _pairs()
    plain = core.OpenPbrSurface(base_color=(0.5, 0.4, 0.3), coat_weight=0.5, base_metalness=0.4)
    off = core.OpenPbrSurface(
        base_color=(0.5, 0.4, 0.3), coat_weight=0.5, base_metalness=0.4, thin_film_thickness=0.9, thin_film_ior=2.0
    )
    np.testing.assert_array_equal(core.bsdf_eval(plain, wo, wi), core.bsdf_eval(off, wo, wi))
    np.testing.assert_array_equal(core.bsdf_pdf(plain, wo, wi), core.bsdf_pdf(off, wo, wi))


def test_thin_film_weight_mixes_the_metal_fresnel_linearly():
    """On a metal (no diffuse coupling) the BSDF is linear in the Fresnel, which
    thin_film_weight mixes: the half-weight film is the mean of none and full."""
    wo, wi = _pairs()
    base = dict(base_metalness=1.0, base_color=(0.9, 0.7, 0.4), specular_roughness=0.35, thin_film_thickness=0.45)
    f = {w: core.bsdf_eval(core.OpenPbrSurface(**base, thin_film_weight=w), wo, wi) for w in (0.0, 0.5, 1.0)}
    np.testing.assert_allclose(f[0.5], (f[0.0] + f[1.0]) / 2, rtol=1e-5, atol=1e-7)
    assert np.abs(f[1.0] - f[0.0]).max() > 1e-2


def test_film_colour_shifts_with_angle():
    """Iridescence: the filmed mirror's colour at 60 degrees is not the one at normal
    incidence (the path inside the film is shorter), while the bare mirror stays grey."""
    mat = core.OpenPbrSurface(
        base_weight=0.0, specular_roughness=0.0, thin_film_weight=1.0, thin_film_thickness=0.4, thin_film_ior=1.6
    )
    wo = np.stack([_direction(0.0), _direction(60.0)])
    _, weight, _, _, ok = core.bsdf_sample(mat, wo, np.full((2, 3), 0.5, np.float32))
    assert ok.all()
    hue = weight / weight.sum(axis=1, keepdims=True)
    assert np.abs(hue[0] - hue[1]).max() > 0.03, hue
