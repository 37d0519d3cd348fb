"""The blackbody emission table (renderer/delegate/volumes/blackbody.py) against answers
computed here from physics and published data, and against the table in docs/volumes.md.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.volumes.blackbody import BLACKBODY_MAX_KELVIN, blackbody_table

DOCS = Path(__file__).resolve().parents[2] / "docs" / "volumes.md"
REC709_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # ITU-R BT.709 Y row

# CIE 1931 2-degree colour matching function ybar (= the photopic V(lambda)), 380-780 nm
# in 10 nm steps, as tabulated in CIE 015:2018. The code under test uses an analytic fit
# (Wyman, Sloan and Shirley 2013) summed at 1 nm instead: an independent answer.
CIE_YBAR_10NM = np.array([
    0.000039, 0.000120, 0.000396, 0.001210, 0.004000, 0.011600, 0.023000, 0.038000,
    0.060000, 0.090980, 0.139020, 0.208020, 0.323000, 0.503000, 0.710000, 0.862000,
    0.954000, 0.994950, 0.995000, 0.952000, 0.870000, 0.757000, 0.631000, 0.503000,
    0.381000, 0.265000, 0.175000, 0.107000, 0.061000, 0.032000, 0.017000, 0.008210,
    0.004102, 0.002091, 0.001047, 0.000520, 0.000249, 0.000120, 0.000060, 0.000030,
    0.000015])
WAVELENGTHS_M = np.arange(380, 781, 10) * 1e-9
# SI 2019 exact constants.
PLANCK_H = 6.62607015e-34
LIGHT_C = 299792458.0
BOLTZMANN_K = 1.380649e-23
# The fit and the 10 nm table weigh the red tail, which a 1000 K spectrum is made of,
# up to 0.9% apart (0.1% from 2500 K up); 2% stays clear of that and is far below what a
# wrong constant does (c2 1% off moves the 1000 K ratio by 20%).
CMF_TOLERANCE = 0.02


def planck_luminance(kelvin: float) -> float:
    """Y of a blackbody: Planck's spectral radiance times ybar, summed (unnormalised)."""
    lam = WAVELENGTHS_M
    radiance = 2 * PLANCK_H * LIGHT_C**2 / lam**5 / np.expm1(
        PLANCK_H * LIGHT_C / (lam * BOLTZMANN_K * kelvin))
    return float(radiance @ CIE_YBAR_10NM)


def table_at(kelvins: list[float], color: ColorManager) -> np.ndarray:
    """The table's entries at `kelvins` (all multiples of 100 K): the same function with a
    grid whose steps land on them, so no interpolation stands between."""
    entries = int(BLACKBODY_MAX_KELVIN / 100) + 1
    table = blackbody_table(color, entries=entries, max_kelvin=BLACKBODY_MAX_KELVIN)
    return table[[int(round(k / 100)) for k in kelvins]]


@pytest.mark.parametrize("kelvin", [1000.0, 1500.0, 2000.0, 3000.0, 4500.0, 6500.0, 9000.0,
                                    12000.0])
def test_table_luminance_is_plancks_law_relative_to_6500k(kelvin):
    """blackbodyScale 1 at 6500 K emits luminance 1, and any other temperature as much
    more or less as Planck's law weighted by the CIE luminous efficiency says."""
    rgb = table_at([kelvin], ColorManager("lin_rec709_scene"))[0]
    expected = planck_luminance(kelvin) / planck_luminance(6500.0)
    assert float(rgb @ REC709_LUMINANCE) == pytest.approx(expected, rel=CMF_TOLERANCE)


def test_table_is_white_at_6500k_and_black_at_0k():
    color = ColorManager("lin_rec709_scene")
    table = blackbody_table(color)
    assert table.shape == (1024, 3) and table.dtype == np.float32
    assert np.all(table[0] == 0)
    # The Planckian locus at 6500 K is within 0.005 of D65 in xy, Rec.709's white: the
    # three channels agree to a few percent.
    white = table_at([6500.0], color)[0]
    assert white == pytest.approx(np.full(3, white.mean()), rel=0.05)
    kelvin = np.linspace(0.0, BLACKBODY_MAX_KELVIN, len(table))
    luminance = table @ REC709_LUMINANCE
    assert np.all(np.diff(luminance[kelvin >= 500]) > 0)  # hotter is brighter


def _docs_table() -> dict[float, str]:
    """docs/volumes.md's "Relative to 6500 K" table: Kelvin -> luminance as printed."""
    text = DOCS.read_text()
    kelvin_row = re.search(r"^\s*\| K \|(.+)\|\s*$", text, re.MULTILINE)
    value_row = re.search(r"^\s*\| luminance \|(.+)\|\s*$", text, re.MULTILINE)
    assert kelvin_row and value_row, "the blackbody table is no longer in docs/volumes.md"
    kelvins = [float(k) for k in kelvin_row.group(1).split("|")]
    values = [v.strip() for v in value_row.group(1).split("|")]
    assert len(kelvins) == len(values)
    return dict(zip(kelvins, values))


def _half_unit_in_last_place(printed: str) -> float:
    """The rounding a printed number allows: 2.5e-6 -> 0.05e-6, 0.082 -> 0.0005."""
    mantissa, _, exponent = printed.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals)


def test_docs_luminance_table_is_what_the_code_computes():
    documented = _docs_table()
    rgb = table_at(list(documented), ColorManager("lin_rec709_scene"))
    for (kelvin, printed), entry in zip(documented.items(), rgb):
        computed = float(entry @ REC709_LUMINANCE)
        assert abs(computed - float(printed)) <= _half_unit_in_last_place(printed), (
            f"docs/volumes.md says {printed} at {kelvin:g} K; the table gives {computed:.3g}")
