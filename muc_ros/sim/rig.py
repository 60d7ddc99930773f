"""Random multi-camera rigs around a person (world frame: z up, metres; cameras as geometry.cameras)."""

from __future__ import annotations

from typing import List, Tuple

import numpy as np

from muc_ros.geometry.cameras import Camera, look_at

RESOLUTIONS: Tuple[Tuple[int, int], ...] = ((640, 480), (1280, 720), (1920, 1080))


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
