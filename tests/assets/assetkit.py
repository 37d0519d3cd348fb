"""Helpers of the public-asset tests (docs/public-assets.md): where the assets are, a real
`tessera render` process, images read as float arrays, and the conversions that put a
Tessera render and another renderer's display-referred reference side by side.

The assets live beside the checkouts (/work/shared/assets, README there), found from this
file's folder upwards as tests/shading/shadingkit.py finds them, so a clone anywhere
under /work (the CI's /work/ci-run too) reads the same folder. Absent: the tests skip.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

ASSETS = next((p / "shared" / "assets" for p in Path(__file__).resolve().parents
               if (p / "shared" / "assets").is_dir()), Path("/nonexistent/shared/assets"))
ARNOLD = ASSETS / "arnold-usd-testsuite"
USD_WG = ASSETS / "usd-wg"
needs_assets = pytest.mark.skipif(not ASSETS.is_dir(),
                                  reason=f"the shared public assets are not here ({ASSETS})")


def arnold_stage(tmp_path: Path, test: str) -> Path:
    """arnold-usd's test `test` laid out as its runner lays it out: the files of data/ in
    test_NNNN/, beside common/ (the stages reach textures as ../common/...). Symlinks: the
    assets are read where they are, never copied."""
    root = tmp_path / "arnold"
    (root / test).mkdir(parents=True, exist_ok=True)
    if not (root / "common").exists():
        (root / "common").symlink_to(ARNOLD / "common")
    for f in (ARNOLD / test / "data").iterdir():
        link = root / test / f.name
        if not link.exists():
            link.symlink_to(f)
    return root / test / "test.usda"


def render(stage: Path, out: Path, cache: Path, *args: str) -> tuple[np.ndarray, str]:
    """`tessera render STAGE -o OUT ARGS...` as a process: (float RGBA pixels, stderr).
    The EXR holds the rendering space (ACEScg with the built-in config)."""
    env = dict(os.environ, TESSERA_TEXTURE_CACHE=str(cache))
    proc = subprocess.run([sys.executable, "-m", "tessera.renderer.cli.main", "render", str(stage),
                           "-o", str(out), *args], capture_output=True, text=True, env=env,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    return read(out), proc.stderr


def read(path: Path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    pixels = np.asarray(buf.get_pixels(oiio.FLOAT))
    if pixels.shape[2] == 3:
        pixels = np.concatenate([pixels, np.ones(pixels.shape[:2] + (1,), np.float32)], axis=2)
    return pixels


def resized(path: Path, width: int, height: int) -> np.ndarray:
    """An 8-bit reference screenshot averaged down to width x height (box filter)."""
    buf = oiio.ImageBufAlgo.resize(oiio.ImageBuf(str(path)), roi=oiio.ROI(0, width, 0, height))
    return np.asarray(buf.get_pixels(oiio.FLOAT))


def to_linear_rec709(rgb: np.ndarray) -> np.ndarray:
    """The render's rendering-space colours as linear Rec.709 (the built-in config)."""
    from tessera.renderer.color import ColorManager

    color = ColorManager()
    return color.array_convert(np.ascontiguousarray(rgb[..., :3], np.float32),
                               color.rendering_space, "lin_rec709_scene")


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear to the sRGB curve, clipped to [0, 1] as an 8-bit display image is."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    return np.where(encoded <= 0.04045, encoded / 12.92, np.power((encoded + 0.055) / 1.055, 2.4))


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., :3] @ np.array([0.2126, 0.7152, 0.0722])


def cell_means(image: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int],
               cells: tuple[int, int]) -> np.ndarray:
    """Mean colour of the masked pixels in each cell of a grid over `box` (x0, y0, x1,
    y1; cells = (columns, rows)), NaN where a cell has no masked pixel."""
    x0, y0, x1, y1 = box
    cols, rows = cells
    out = np.full((rows, cols, 3), np.nan)
    xs = np.linspace(x0, x1, cols + 1).round().astype(int)
    ys = np.linspace(y0, y1, rows + 1).round().astype(int)
    for r in range(rows):
        for c in range(cols):
            m = mask[ys[r]:ys[r + 1], xs[c]:xs[c + 1]]
            if m.sum() > 0:
                out[r, c] = image[ys[r]:ys[r + 1], xs[c]:xs[c + 1], :3][m].mean(axis=0)
    return out


def bounds(mask: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def tile_means(image: np.ndarray, box: tuple[int, int, int, int], cells: tuple[int, int],
               inner: float = 0.5) -> np.ndarray:
    """Mean colour of the central `inner` fraction (per axis) of each cell of a grid over
    `box`: the inside of each tile, without its frame."""
    x0, y0, x1, y1 = box
    cols, rows = cells
    w, h = (x1 - x0) / cols, (y1 - y0) / rows
    out = np.zeros((rows, cols, 3))
    for r in range(rows):
        for c in range(cols):
            cx, cy = x0 + (c + 0.5) * w, y0 + (r + 0.5) * h
            xa, xb = round(cx - inner * w / 2), round(cx + inner * w / 2)
            ya, yb = round(cy - inner * h / 2), round(cy + inner * h / 2)
            out[r, c] = image[ya:yb, xa:xb, :3].reshape(-1, 3).mean(axis=0)
    return out
