"""The embedded face: relief (nose, eye sockets, brows, lips, chin, cheeks), ten expression
blendshapes and the 51 + 17 x 79 landmark definitions, all on the head tube.

Coordinates are the model frame (metres, y up, z forward, subject's left at +x). Each feature is
a Gaussian bump over (x, y) on the front of the head, pushed along the outward direction.
"""

from __future__ import annotations

from typing import List, Tuple

import numpy as np

from muc_ros.body.embedded.anatomy import EYE_POS
from muc_ros.body.embedded.sweep import smoothstep

EX, EY = EYE_POS[0], EYE_POS[1]
MOUTH_Y, MOUTH_HALF = 0.386, 0.024
BROW_Y = 0.474
NOSE_TIP_Y = 0.424


def _bump(x, y, cx, cy, sx, sy):
    return np.exp(-0.5 * (((x - cx) / sx) ** 2 + ((y - cy) / sy) ** 2))


def outward(v: np.ndarray, centres: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Horizontal outward unit direction from the ring centre (N,3) and a front weight (N,) in [0,1]."""
    d = v - centres
    d[:, 1] = 0.0
    n = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    return n, smoothstep(n[:, 2], 0.25, 0.7)


def relief(v: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(N,) outward displacement in metres that turns the head tube into a face."""
    x, y = v[:, 0], v[:, 1]
    _, front = outward(v, centres)
    ax = np.abs(x)
    h = np.zeros(len(v))
    # Nose: a ridge from the bridge to the tip, then the underside back to the lip.
    ridge = np.interp(y, [0.404, 0.412, NOSE_TIP_Y, 0.440, 0.462, 0.478],
                      [0.0, 0.010, 0.025, 0.016, 0.006, 0.0])
    width = np.interp(y, [0.404, 0.418, 0.44, 0.47], [0.013, 0.014, 0.0085, 0.008])
    h += ridge * np.exp(-0.5 * (x / width) ** 2)
    h += 0.005 * _bump(ax, y, 0.014, 0.414, 0.006, 0.005)            # nostril wings
    h -= 0.013 * _bump(ax, y, EX, EY, 0.0125, 0.0085)               # eye sockets
    h += 0.0055 * _bump(ax, y, EX, BROW_Y, 0.017, 0.0045)           # brow ridges
    h += 0.0065 * _bump(x, y, 0.0, 0.393, 0.018, 0.0038)            # upper lip
    h += 0.0060 * _bump(x, y, 0.0, 0.378, 0.016, 0.0040)            # lower lip
    h -= 0.0030 * _bump(x, y, 0.0, MOUTH_Y, 0.022, 0.0012)          # mouth line
    h += 0.0060 * _bump(x, y, 0.0, 0.360, 0.014, 0.007)             # chin
    h += 0.0040 * _bump(ax, y, 0.050, 0.438, 0.015, 0.012)          # cheekbones
    h -= 0.0030 * _bump(ax, y, 0.062, 0.465, 0.010, 0.012)          # temples
    return h * front


def expression_dirs(v: np.ndarray, centres: np.ndarray, face: np.ndarray) -> np.ndarray:
    """(N, 3, 10) vertex offsets in metres per unit expression coefficient (zero off the face).

    0 jaw drop, 1 smile, 2 brow raise, 3 frown, 4 pucker, 5 cheek puff, 6 squint, 7 mouth stretch,
    8 nose wrinkle, 9 left smirk. face (N,) bool: the face-region vertices (the only ones moved;
    every field has faded out before the region's border).
    """
    x, y = v[:, 0], v[:, 1]
    ax, sx = np.abs(x), np.sign(x)
    n, _ = outward(v, centres)
    front = smoothstep(n[:, 2], 0.45, 0.8) * smoothstep(y, 0.347, 0.36) * (1 - smoothstep(y, 0.49, 0.505))
    up = np.array([0.0, 1.0, 0.0])
    fwd = np.array([0.0, 0.0, 1.0])
    e = np.zeros((len(v), 3, 10))
    lower = (1 - smoothstep(y, MOUTH_Y - 0.004, MOUTH_Y + 0.002)) * front
    e[:, :, 0] = -0.006 * lower[:, None] * (up + 0.3 * fwd)
    corner = _bump(ax, y, MOUTH_HALF, MOUTH_Y, 0.012, 0.010) * front
    e[:, :, 1] = 0.004 * corner[:, None] * (up + 0.6 * np.stack([sx, 0 * x, -0.5 + 0 * x], 1))
    brow = _bump(ax, y, EX, BROW_Y + 0.004, 0.022, 0.010) * front
    e[:, :, 2] = 0.004 * brow[:, None] * up
    inner = _bump(ax, y, 0.014, BROW_Y, 0.012, 0.008) * front
    e[:, :, 3] = 0.003 * inner[:, None] * (-up - np.stack([sx, 0 * x, 0 * x], 1))
    lips = _bump(x, y, 0.0, MOUTH_Y, 0.022, 0.011) * front
    e[:, :, 4] = 0.004 * lips[:, None] * (fwd - 0.5 * np.stack([sx, 0 * x, 0 * x], 1))
    cheek = _bump(ax, y, 0.045, 0.400, 0.016, 0.016) * front
    e[:, :, 5] = 0.005 * cheek[:, None] * n
    lid = _bump(ax, y, EX, EY, 0.016, 0.012) * front
    e[:, :, 6] = 0.0025 * lid[:, None] * (np.stack([0 * x, np.sign(EY - y), 0 * x], 1) - 0.3 * n)
    e[:, :, 7] = 0.004 * corner[:, None] * np.stack([sx, 0 * x, 0 * x], 1)
    nose = _bump(x, y, 0.0, 0.445, 0.012, 0.012) * front
    e[:, :, 8] = 0.0025 * nose[:, None] * (up - fwd)
    left = corner * smoothstep(x, 0.0, 0.01)
    e[:, :, 9] = 0.005 * left[:, None] * up
    return e * face[:, None, None]


def static_landmarks() -> np.ndarray:
    """(51, 2) (x, y) of the 68-point face layout without its 17 contour points, in its order:
    brows (subject's right, then left), nose bridge, nose base, right eye, left eye, outer lips,
    inner lips. The subject's right is -x."""
    pts: List[Tuple[float, float]] = []
    for sgn in (-1, 1):
        xs = np.linspace(0.056, 0.014, 5) if sgn < 0 else np.linspace(0.014, 0.056, 5)
        arch = BROW_Y + 0.004 * np.sin(np.pi * (xs - 0.014) / 0.042)
        pts += [(sgn * xv, yv) for xv, yv in zip(xs, arch)]
    pts += [(0.0, yv) for yv in np.linspace(0.458, NOSE_TIP_Y + 0.004, 4)]
    pts += [(xv, 0.412 + 0.002 * abs(xv) / 0.014) for xv in np.linspace(-0.014, 0.014, 5)]
    # Each eye: 6 points on an ellipse, starting at the corner nearer the subject's right (the
    # right eye's outer corner, the left eye's inner corner) and going over the upper lid.
    ang = np.radians([180, 120, 60, 0, -60, -120])
    for cx in (-EX, EX):
        pts += [(cx + 0.0115 * np.cos(a), EY + 0.0048 * np.sin(a)) for a in ang]
    outer = [(-MOUTH_HALF, MOUTH_Y), (-0.016, 0.392), (-0.006, 0.396), (0.0, 0.395), (0.006, 0.396),
             (0.016, 0.392), (MOUTH_HALF, MOUTH_Y), (0.016, 0.378), (0.007, 0.374), (0.0, 0.373),
             (-0.007, 0.374), (-0.016, 0.378)]
    inner = [(-0.019, MOUTH_Y), (-0.007, 0.388), (0.0, 0.388), (0.007, 0.388), (0.019, MOUTH_Y),
             (0.007, 0.384), (0.0, 0.384), (-0.007, 0.384)]
    pts += outer + inner
    return np.array(pts, np.float64)


def contour_azimuths() -> Tuple[np.ndarray, np.ndarray]:
    """Per yaw bin (79: 0..39 degrees, then -1..-39) the 17 contour points as azimuth (radians,
    0 = straight ahead, + toward the subject's left) and height (m). The points run from the
    subject's right over the chin to the left; when the head turns, the contour slides with the
    silhouette (a plain shift of the azimuths by half the yaw, kept inside +-85 degrees)."""
    yaw = np.concatenate([np.arange(40), -np.arange(1, 40)]).astype(np.float64)
    base = np.linspace(-80.0, 80.0, 17)
    az = np.clip(base[None] + 0.5 * yaw[:, None], -85.0, 85.0)
    height = 0.352 + 0.085 * (np.abs(base) / 80.0) ** 1.6
    return np.radians(az), np.broadcast_to(height, az.shape).copy()
