"""The blackbody emission table of volumes: radiance of a blackbody by temperature.

The core looks a voxel's temperature up in this table (`scene.set_blackbody_table`,
renderer/core/README.md) and scales it by the shader's blackbodyScale; docs/volumes.md
lists what it gives.
"""

from __future__ import annotations

import numpy as np

from tessera.renderer.color import ColorManager

# Blackbody table: temperatures 0..BLACKBODY_MAX_KELVIN in BLACKBODY_ENTRIES steps; the
# core clamps hotter voxels to the last entry.
BLACKBODY_ENTRIES = 1024
BLACKBODY_MAX_KELVIN = 12000.0
BLACKBODY_REFERENCE_KELVIN = 6500.0


def _cie_y(wavelength_nm: np.ndarray) -> np.ndarray:
    """CIE 1931 ybar by the multi-lobe Gaussian fit of Wyman, Sloan and Shirley (2013),
    "Simple Analytic Approximations to the CIE XYZ Color Matching Functions", eq. 2."""
    lam = wavelength_nm

    def g(x, mu, s1, s2):
        return np.exp(-0.5 * ((x - mu) / np.where(x < mu, s1, s2)) ** 2)

    return 0.821 * g(lam, 568.8, 46.9, 40.5) + 0.286 * g(lam, 530.9, 16.3, 31.1)


def blackbody_luminance(kelvin: np.ndarray) -> np.ndarray:
    """Relative luminance of a blackbody (Planck's law weighted by ybar, summed over
    360-830 nm), in arbitrary but consistent units; 0 at 0 K."""
    kelvin = np.atleast_1d(np.asarray(kelvin, dtype=np.float64))
    lam = np.linspace(360.0, 830.0, 471)  # nm, 1 nm steps
    lam_m = lam * 1e-9
    c2 = 1.4387769e-2  # m K, second radiation constant hc/k
    with np.errstate(over="ignore", divide="ignore"):
        x = c2 / (lam_m[None, :] * np.maximum(kelvin[:, None], 1e-6))
        planck = 1.0 / (lam_m[None, :] ** 5 * np.expm1(np.minimum(x, 700.0)))
    planck[kelvin <= 0] = 0.0
    return planck @ _cie_y(lam)


def blackbody_table(color: ColorManager, entries: int = BLACKBODY_ENTRIES,
                    max_kelvin: float = BLACKBODY_MAX_KELVIN) -> np.ndarray:
    """(entries, 3) float32 emitted radiance of a blackbody at T = max_kelvin * i /
    (entries - 1), in the rendering space: UsdLux's colorTemperature tint (ColorManager
    .blackbody, luminance 1) times the blackbody's luminance relative to 6500 K. So
    blackbodyScale = 1 at 6500 K emits white of luminance 1 per unit density, and cooler
    gas is as much dimmer as Planck's law says (1500 K: 2.5e-6, docs/volumes.md)."""
    kelvin = np.linspace(0.0, max_kelvin, entries)
    relative = blackbody_luminance(kelvin) / blackbody_luminance(
        np.array([BLACKBODY_REFERENCE_KELVIN]))[0]
    table = np.zeros((entries, 3), dtype=np.float32)
    for i, (t, scale) in enumerate(zip(kelvin, relative)):
        if scale <= 0.0:
            continue
        # UsdLux's tint table starts at 1000 K; below it only the brightness falls.
        table[i] = np.float32(color.blackbody(max(float(t), 1000.0))) * np.float32(scale)
    return table
