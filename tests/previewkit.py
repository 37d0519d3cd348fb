"""Expected preview PNGs, computed without Tessera's color code: the built-in OCIO
config's default view by an OCIO processor made here, Un-tone-mapped by usd-core's
Gf.ColorSpace and the sRGB formula. For tests/output and tests/cli."""

from __future__ import annotations

import numpy as np
import PyOpenColorIO as ocio

from tessera.renderer._usd import Gf


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1's sRGB transfer function (the inverse EOTF), values in [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def un_tone_mapped(acescg: np.ndarray) -> np.ndarray:
    """ACEScg (..., 3) to the sRGB display without tone mapping: usd-core's Gf.ColorSpace
    (an implementation of the primaries independent of OCIO), then the sRGB formula."""
    ap1, rec709 = Gf.ColorSpace(Gf.ColorSpaceNames.LinearAP1), Gf.ColorSpace(Gf.ColorSpaceNames.LinearRec709)
    flat = acescg.reshape(-1, 3)
    linear = np.array([Gf.Color(Gf.Color(Gf.Vec3f(*map(float, rgb)), ap1), rec709).GetRGB() for rgb in flat])
    return srgb_encode(linear).reshape(acescg.shape)


def default_view(acescg: np.ndarray) -> np.ndarray:
    """ACEScg (..., 3) through the built-in config's default display and view (docs/color.md:
    the sRGB display, the ACES 2.0 SDR view)."""
    config = ocio.Config.CreateFromFile("ocio://cg-config-latest")
    display = config.getDefaultDisplay()
    transform = ocio.DisplayViewTransform(src="ACEScg", display=display, view=config.getDefaultView(display))
    cpu = config.getProcessor(transform).getDefaultCPUProcessor()
    return np.array([cpu.applyRGB(list(map(float, rgb))) for rgb in acescg.reshape(-1, 3)]).reshape(acescg.shape)


def assert_preview_equals(png: np.ndarray, display: np.ndarray) -> None:
    """An 8-bit preview made from float pixels is `display` rounded to nearest, exactly,
    except where the reference lands within 0.01 of a rounding boundary: OCIO's float32
    processor and these float64 references agree to about 2e-6 (5e-4 of a code value),
    far inside that margin."""
    code = np.clip(display, 0.0, 1.0) * 255
    clear = np.abs(code - np.floor(code) - 0.5) > 0.01
    assert clear.mean() > 0.9
    np.testing.assert_array_equal(png.astype(int)[clear], np.rint(code[clear]).astype(int))
    assert np.abs(png.astype(int) - np.rint(code)).max() <= 1
