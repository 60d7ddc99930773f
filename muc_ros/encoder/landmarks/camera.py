"""The camera the landmark backend assumes, and boxes around landmarks.

The cameras are uncalibrated, so unless the user gives intrinsics the backend assumes a pinhole
camera with square pixels, the principal point at the image centre and a 60 degree horizontal field
of view (the simulated encoder's assumption too). The body's translation is then fitted together
with its pose (fitting.py), so the mesh reprojects onto the person under that assumption.
"""

from __future__ import annotations

import math

import numpy as np

from muc_ros.sim.cameras import Camera

def assumed_camera(camera_id: str, width: int, height: int, hfov_deg: float) -> Camera:
    """Square pixels, principal point at the centre, `hfov_deg` across the image width."""
    if not 1.0 < hfov_deg < 179.0:
        raise ValueError(f"camera '{camera_id}': field of view {hfov_deg} degrees, expected between 1 and 179")
    f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
    return Camera(camera_id=camera_id, width=int(width), height=int(height), fx=f, fy=f, cx=width / 2.0,
                  cy=height / 2.0, world_T_camera=np.eye(4))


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
