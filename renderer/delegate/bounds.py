"""Axis-aligned boxes in world space, for the default camera and the tile planner."""

from __future__ import annotations

import numpy as np

Bounds = tuple[np.ndarray, np.ndarray]  # (lo, hi), float64 (3,) each


def transform_bounds(bounds: Bounds | None, xform: np.ndarray) -> Bounds | None:
    """The world box around a local box's eight corners under `xform` (USD row-vector
    layout: p_world = p_local @ xform)."""
    if bounds is None:
        return None
    lo, hi = bounds
    corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    world = corners @ xform
    return world[:, :3].min(axis=0), world[:, :3].max(axis=0)


def union(boxes: list[Bounds]) -> Bounds | None:
    if not boxes:
        return None
    return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
