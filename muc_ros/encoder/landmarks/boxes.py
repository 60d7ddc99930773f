"""Boxes around landmarks (pixels)."""

from __future__ import annotations

import numpy as np


def box_of(pixels: np.ndarray, weight: np.ndarray, width: int, height: int, margin: float,
           square: bool = False) -> np.ndarray:
    """(4,) [x_min, y_min, x_max, y_max] around the weighted-in pixels, grown by `margin`, clipped.

    All zeros when fewer than two pixels have positive weight.
    """
    pts = pixels[weight > 0]
    if len(pts) < 2:
        return np.zeros(4, np.float32)
    lo, hi = pts.min(0), pts.max(0)
    centre, half = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo) * margin, 1.0)
    if square:
        half = np.full(2, half.max())
    box = np.concatenate([centre - half, centre + half])
    return np.clip(box, 0.0, [width, height, width, height]).astype(np.float32)
