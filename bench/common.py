"""Helpers shared by the benchmarks: image error metrics and table printing."""

from __future__ import annotations

import math

import numpy as np


def relative_mse(image: np.ndarray, reference: np.ndarray, epsilon: float = 1e-2) -> float:
    """Mean over pixels and channels of (x - ref)^2 / (ref^2 + eps): the usual relMSE."""
    diff = image[..., :3].astype(np.float64) - reference[..., :3]
    return float(np.mean(diff**2 / (reference[..., :3].astype(np.float64) ** 2 + epsilon)))


def time_to_reach(errors: list[tuple[float, float]], target: float) -> float:
    """Interpolated (log-log) time at which a renderer's error reaches `target`, from its
    (seconds, relMSE) measurements at increasing sample counts; extrapolated as 1/N beyond."""
    pts = sorted(errors)
    for (t0, e0), (t1, e1) in zip(pts, pts[1:]):
        if e0 >= target >= e1:
            if e0 == e1:
                return t0
            f = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0)))
    t_last, e_last = pts[-1] if target < pts[-1][1] else pts[0]
    return t_last * e_last / target


def print_table(title: str, header: list[str], rows: list[list]) -> None:
    print(f"\n{title}")
    widths = [max(len(str(h)), *(len(_fmt(r[i])) for r in rows)) for i, h in enumerate(header)]
    print("  ".join(str(h).ljust(w) for h, w in zip(header, widths)))
    for r in rows:
        print("  ".join(_fmt(v).ljust(w) for v, w in zip(r, widths)))


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def save_png(path, rgb: np.ndarray) -> None:
    import OpenImageIO as oiio

    h, w = rgb.shape[:2]
    srgb = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.power(np.clip(rgb, 0, None), 1 / 2.4) - 0.055)
    out = oiio.ImageBuf(oiio.ImageSpec(w, h, 3, "uint8"))
    out.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, 3), (np.clip(srgb[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8))
    out.write(str(path))
