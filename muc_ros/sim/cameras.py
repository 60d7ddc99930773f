"""Pinhole cameras and random multi-camera rigs around a person (world frame: z up, metres).

A camera's optical frame follows REP 103: z forward, x right, y down. `world_T_camera` maps
camera coordinates to world coordinates (4 x 4, float64).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

RESOLUTIONS: Tuple[Tuple[int, int], ...] = ((640, 480), (1280, 720), (1920, 1080))
WORLD_UP = np.array([0.0, 0.0, 1.0])


@dataclass
class Camera:
    """One pinhole camera: intrinsics in pixels, pose as world_T_camera (4, 4) float64."""

    camera_id: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    world_T_camera: np.ndarray

    @property
    def intrinsics(self) -> Tuple[float, float, float, float]:
        """(fx, fy, cx, cy) in pixels."""
        return (self.fx, self.fy, self.cx, self.cy)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def camera_T_world(self) -> np.ndarray:
        """(4, 4) float64 inverse of world_T_camera."""
        r, t = self.world_T_camera[:3, :3], self.world_T_camera[:3, 3]
        out = np.eye(4)
        out[:3, :3] = r.T
        out[:3, 3] = -r.T @ t
        return out

    @property
    def center(self) -> np.ndarray:
        """(3,) optical centre in the world, metres."""
        return self.world_T_camera[:3, 3].copy()

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """(..., 3) world points, metres -> (..., 3) in this camera's optical frame."""
        m = self.camera_T_world
        return points_world @ m[:3, :3].T + m[:3, 3]

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """(..., 3) points in the optical frame -> (..., 2) pixels (depth clamped at 1 cm)."""
        z = np.maximum(points_camera[..., 2:3], 0.01)
        uv = points_camera[..., :2] / z
        return np.concatenate([uv[..., :1] * self.fx + self.cx, uv[..., 1:] * self.fy + self.cy], -1)


def look_at(position: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """world_T_camera (4, 4) of an optical frame at `position` looking at `target` (z up world)."""
    z = target - position
    z = z / np.linalg.norm(z)
    x = np.cross(z, WORLD_UP)
    if np.linalg.norm(x) < 1e-6:  # looking straight up or down
        x = np.array([1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    out = np.eye(4)
    out[:3, :3] = np.stack([x, y, z], 1)
    out[:3, 3] = position
    return out


def sample_rig(rng: np.random.Generator, num_cameras: int, pelvis_world: np.ndarray,
               closeup_prob: float = 0.2) -> List[Camera]:
    """A random rig of `num_cameras` cameras around a person whose pelvis is at `pelvis_world` (3,).

    Cameras sit 2 to 8 m away (horizontal distance), spread in azimuth with jitter, 0.3 to 2.8 m
    high, aimed near the torso with varied tilt and a little roll; horizontal field of view 45 to 80
    degrees. A close-up (probability `closeup_prob`) uses a 18 to 35 degree lens aimed at the chest
    or head, so the legs are often cut off by the image border.
    """
    if num_cameras < 1:
        raise ValueError(f"sample_rig: num_cameras must be >= 1, got {num_cameras}")
    base = rng.uniform(0.0, 2.0 * np.pi)
    cameras = []
    for i in range(num_cameras):
        azimuth = base + 2.0 * np.pi * i / num_cameras + rng.uniform(-1.0, 1.0) * np.pi / num_cameras
        distance = rng.uniform(2.0, 8.0)
        height = rng.uniform(0.3, 2.8)
        position = pelvis_world + np.array([distance * np.cos(azimuth), distance * np.sin(azimuth), 0.0])
        position[2] = height
        closeup = rng.random() < closeup_prob
        target = pelvis_world + np.array([0.0, 0.0, rng.uniform(0.35, 0.7) if closeup else rng.normal(0.1, 0.2)])
        target[:2] += rng.normal(0.0, 0.15, 2)
        width, height_px = RESOLUTIONS[rng.integers(len(RESOLUTIONS))]
        fov = np.deg2rad(rng.uniform(18.0, 35.0) if closeup else rng.uniform(45.0, 80.0))
        fx = 0.5 * width / np.tan(0.5 * fov)
        cameras.append(
            Camera(
                camera_id=f"cam{i}",
                width=int(width),
                height=int(height_px),
                fx=float(fx),
                fy=float(fx),
                cx=0.5 * width,
                cy=0.5 * height_px,
                world_T_camera=look_at(position, target, roll=rng.normal(0.0, np.deg2rad(3.0))),
            )
        )
    return cameras
