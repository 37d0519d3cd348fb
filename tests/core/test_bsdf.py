"""Statistical tests of the UsdPreviewSurface BSDF: sampling matches its pdf (chi-square),
values are reciprocal, and no material reflects more energy than it receives."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from tessera.renderer import _core as core

MATERIALS = {
    "lambert": dict(diffuse_color=(0.8, 0.8, 0.8), use_specular_workflow=True, specular_color=(0, 0, 0)),
    "default_plastic": dict(),
    "rough_plastic": dict(diffuse_color=(0.6, 0.3, 0.2), roughness=0.8),
    "glossy_metal": dict(diffuse_color=(0.9, 0.6, 0.3), metallic=1.0, roughness=0.3),
    "rough_metal": dict(diffuse_color=(0.9, 0.9, 0.9), metallic=1.0, roughness=0.7),
    "coated": dict(diffuse_color=(0.2, 0.4, 0.8), roughness=0.6, clearcoat=1.0, clearcoat_roughness=0.3),
    "specular_workflow": dict(diffuse_color=(0.3, 0.5, 0.3), use_specular_workflow=True,
                              specular_color=(0.5, 0.4, 0.2), roughness=0.45),
    "rough_glass": dict(opacity=0.0, roughness=0.4, ior=1.5),
    "half_glass": dict(diffuse_color=(0.5, 0.5, 0.5), opacity=0.5, roughness=0.5, ior=1.33),
    # Rough reflection lobes over a dielectric part: their samples that fall under the
    # surface must be rejected (pdf() there is the transmission's alone).
    "coated_half_glass": dict(opacity=0.5, roughness=0.8, clearcoat=1.0, clearcoat_roughness=0.7, ior=1.5),
}
OPAQUE = [m for m in MATERIALS if "glass" not in m]
ANGLES_DEG = [10.0, 50.0, 80.0]
CHI2_CASES = [(m, a) for m in MATERIALS for a in ANGLES_DEG] + [("rough_glass", 130.0), ("half_glass", 160.0),
                                                               ("coated_half_glass", 88.0)]
# Significance 1% over the whole family of chi-square tests (Bonferroni).
ALPHA = 0.01 / len(CHI2_CASES)

N_COS, N_PHI, SUB = 20, 40, 32


def _material(name: str) -> core.PreviewSurface:
    return core.PreviewSurface(**MATERIALS[name])


def _direction(theta_deg: float, phi: float = 0.3) -> np.ndarray:
    t = np.radians(theta_deg)
    return np.array([np.sin(t) * np.cos(phi), np.sin(t) * np.sin(phi), np.cos(t)], dtype=np.float32)


def _sample(mat, wo, n, seed):
    rng = np.random.default_rng(seed)
    u = rng.random((n, 3), dtype=np.float32)
    wos = np.ascontiguousarray(np.broadcast_to(wo, (n, 3)), dtype=np.float32)
    return core.bsdf_sample(mat, wos, u)


def _pdf_mass(mat, wo, cos_edges, phi_edges, sub):
    """Integral of the pdf over each cell of a (cos theta, phi) grid: midpoint rule on
    `sub` x `sub` sub-cells per cell."""
    nc, nphi = len(cos_edges) - 1, len(phi_edges) - 1
    cf = np.concatenate([np.linspace(a, b, sub + 1)[:-1] for a, b in zip(cos_edges[:-1], cos_edges[1:])])
    dc = np.repeat(np.diff(cos_edges) / sub, sub)
    pf = np.concatenate([np.linspace(a, b, sub + 1)[:-1] for a, b in zip(phi_edges[:-1], phi_edges[1:])])
    dp = np.repeat(np.diff(phi_edges) / sub, sub)
    cc, pp = np.meshgrid(cf + dc / 2, pf + dp / 2, indexing="ij")
    s = np.sqrt(np.maximum(0, 1 - cc**2))
    wi = np.stack([s * np.cos(pp), s * np.sin(pp), cc], -1).reshape(-1, 3).astype(np.float32)
    wos = np.ascontiguousarray(np.broadcast_to(wo, wi.shape), dtype=np.float32)
    pdf = core.bsdf_pdf(mat, wos, np.ascontiguousarray(wi)).reshape(cc.shape)
    mass = pdf * np.outer(dc, dp)
    return mass.reshape(nc, sub, nphi, sub).sum(axis=(1, 3))


def _expected_bin_mass(mat, wo) -> np.ndarray:
    """Pdf mass per histogram bin; the few bins holding the lobes' peaks are integrated
    again on a much finer grid, where a midpoint rule on a sharp peak is least accurate."""
    cos_edges = np.linspace(-1, 1, N_COS + 1)
    phi_edges = np.linspace(0, 2 * np.pi, N_PHI + 1)
    mass = _pdf_mass(mat, wo, cos_edges, phi_edges, SUB)
    for i, j in zip(*np.nonzero(mass > 0.01)):
        mass[i, j] = _pdf_mass(mat, wo, cos_edges[i : i + 2], phi_edges[j : j + 2], 256)[0, 0]
    return mass


def chi_square_p_value(mat, wo, n: int, seed: int) -> tuple[float, float]:
    """Pearson's chi-square of n samples of `mat` at wo against its pdf, on a (cos theta,
    phi) histogram with sparse bins pooled: (p-value, chi2). Also tests/core/test_openpbr.py's."""
    wi, weight, pdf, delta, ok = _sample(mat, wo, n, seed=seed)
    assert not delta.any(), "rough materials must not produce delta samples"
    good = ok.astype(bool)
    cos_bin = np.clip(((wi[good, 2] + 1) / 2 * N_COS).astype(int), 0, N_COS - 1)
    phi = np.mod(np.arctan2(wi[good, 1], wi[good, 0]), 2 * np.pi)
    phi_bin = np.clip((phi / (2 * np.pi) * N_PHI).astype(int), 0, N_PHI - 1)
    observed = np.zeros((N_COS, N_PHI))
    np.add.at(observed, (cos_bin, phi_bin), 1)
    mass = _expected_bin_mass(mat, wo)
    # The pdf integrates to the fraction of samples the BSDF accepts (the rest fall below
    # the surface or into total internal reflection); quadrature limits this to ~0.5%.
    assert abs(mass.sum() - good.mean()) < 5e-3, (mass.sum(), good.mean())
    observed = observed.ravel()
    expected = mass.ravel() * good.sum() / mass.sum()
    # Pool sparse bins so the chi-square approximation holds (expected >= 5).
    order = np.argsort(expected)
    small = expected[order] < 5
    pooled_obs = np.append(observed[order][~small], observed[order][small].sum())
    pooled_exp = np.append(expected[order][~small], expected[order][small].sum())
    if pooled_exp[-1] < 5:
        pooled_obs[-2] += pooled_obs[-1]
        pooled_exp[-2] += pooled_exp[-1]
        pooled_obs, pooled_exp = pooled_obs[:-1], pooled_exp[:-1]
    chi2 = float(((pooled_obs - pooled_exp) ** 2 / pooled_exp).sum())
    return float(stats.chi2.sf(chi2, len(pooled_obs) - 1)), chi2


@pytest.mark.parametrize("name,theta", CHI2_CASES)
def test_sampling_matches_pdf_chi_square(name, theta):
    p_value, chi2 = chi_square_p_value(_material(name), _direction(theta), 200_000, int(theta * 1000) + len(name))
    assert p_value > ALPHA, f"{name} at {theta} deg: chi2={chi2:.1f}, p={p_value:.2e}"


def check_sample_weight_is_value_over_pdf(mat) -> None:
    """sample()'s weight and pdf are eval()'s f / pdf and pdf() at the sampled directions
    (shared with the OpenPBR tests: any BSDF kind)."""
    wo = _direction(35.0)
    wi, weight, pdf, delta, ok = _sample(mat, wo, 4000, seed=7)
    good = ok.astype(bool) & ~delta.astype(bool)
    wos = np.ascontiguousarray(np.broadcast_to(wo, (good.sum(), 3)), dtype=np.float32)
    f = core.bsdf_eval(mat, wos, np.ascontiguousarray(wi[good]))
    p = core.bsdf_pdf(mat, wos, np.ascontiguousarray(wi[good]))
    # The same float32 expressions either way: equal up to rounding (1e-5 is some 80 ulps;
    # measured: the pdfs are equal, the weights within 3 ulps).
    np.testing.assert_allclose(p, pdf[good], rtol=1e-5, atol=0)
    np.testing.assert_allclose(f / p[:, None], weight[good], rtol=1e-5, atol=0)


def check_reflection_is_reciprocal(mat, atol: float = 0.0) -> None:
    """f(a, b) / |cos b| == f(b, a) / |cos a| over random pairs above the surface."""
    rng = np.random.default_rng(3)
    n = 2000
    a = rng.normal(size=(n, 3)).astype(np.float32)
    b = rng.normal(size=(n, 3)).astype(np.float32)
    a[:, 2] = np.abs(a[:, 2]) + 0.05
    b[:, 2] = np.abs(b[:, 2]) + 0.05
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    f_ab = core.bsdf_eval(mat, a, b) / b[:, 2:3]
    f_ba = core.bsdf_eval(mat, b, a) / a[:, 2:3]
    # Float32 evaluations in either order: equal up to rounding (2e-5 is some 160 ulps;
    # measured: within 4e-6).
    np.testing.assert_allclose(f_ab, f_ba, rtol=2e-5, atol=atol)


@pytest.mark.parametrize("name", list(MATERIALS))
def test_sample_weight_is_value_over_pdf(name):
    check_sample_weight_is_value_over_pdf(_material(name))


@pytest.mark.parametrize("name", OPAQUE)
def test_reflection_is_reciprocal(name):
    check_reflection_is_reciprocal(_material(name))


@pytest.mark.parametrize("name", list(MATERIALS))
@pytest.mark.parametrize("theta", [0.0, 30.0, 60.0, 85.0, 89.0])
def test_directional_albedo_never_exceeds_one(name, theta):
    mat = _material(name)
    wo = _direction(theta)
    n = 100_000
    wi, weight, pdf, delta, ok = _sample(mat, wo, n, seed=11)
    w = np.where(ok[:, None].astype(bool), weight, 0.0)
    mean = w.mean(axis=0)
    stderr = w.std(axis=0, ddof=1) / np.sqrt(n)
    assert np.all(mean <= 1 + 4 * stderr + 1e-4), (mean, stderr)


# The diffuse lobe gets 1 - E(mu) of the GGX lobe's albedo from a table (1024 samples of a
# (0,2)-sequence per entry, linear interpolation over 32 x 32 entries): the energy
# balance holds to the table's accuracy, measured at 5e-4 at roughness 0.5.
ALBEDO_TABLE_ERROR = 1e-3


def test_white_lambert_under_specular_conserves_energy():
    """A white diffuse base under a dielectric GGX coat of its own loses nothing."""
    mat = core.PreviewSurface(diffuse_color=(1, 1, 1), roughness=0.5, ior=1.5)
    n = 200_000
    for theta in [0.0, 45.0, 75.0]:
        wi, weight, pdf, delta, ok = _sample(mat, _direction(theta), n, seed=5)
        w = np.where(ok[:, None].astype(bool), weight, 0.0)
        mean, stderr = w.mean(axis=0), w.std(axis=0, ddof=1) / np.sqrt(n)
        # Z = 5 (a false failure is rarer than 1e-6) plus the table's error.
        assert np.all(np.abs(mean - 1.0) <= 5 * stderr + ALBEDO_TABLE_ERROR), (theta, mean, stderr)
