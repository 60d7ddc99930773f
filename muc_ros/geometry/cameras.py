"""Pinhole cameras, the look-at pose, the camera the backends assume and the encoder's virtual crop camera.

A camera's optical frame follows REP 103: z forward, x right, y down. `world_T_camera` maps
camera coordinates to world coordinates (4 x 4, float64); the world frame is z up, metres (the
SMPL-X model frame is y up: pass MODEL_UP to look_at there).

The virtual crop camera is SMPLer-X's (REFERENCE.md: focal 5000 px, principal point (96, 128) in a
192 x 256 crop of the body box):
    crop height h_c = max(box height, box width / 0.75) pixels of the source image,
    t_z = 5000 * z_pelvis * h_c / (f_y * 256),
    t_x = (u_crop - 96) * t_z / 5000,  t_y = (v_crop - 128) * t_z / 5000,
with (u_crop, v_crop) the pelvis's pixel in the crop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

WORLD_UP = np.array([0.0, 0.0, 1.0])
MODEL_UP = np.array([0.0, 1.0, 0.0])
VIRTUAL_FOCAL = 5000.0
VIRTUAL_PRINCIPAL = (96.0, 128.0)
CROP_SIZE = (192, 256)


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
        return inverse_pose(self.world_T_camera)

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


def inverse_pose(pose: np.ndarray) -> np.ndarray:
    """(4, 4) float64 inverse of a rigid transform (4, 4): [R | t]^-1 = [R^T | -R^T t]."""
    r, t = np.asarray(pose, np.float64)[:3, :3], np.asarray(pose, np.float64)[:3, 3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t
    return out


def look_at(position: np.ndarray, target: np.ndarray, roll: float = 0.0, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """world_T_camera (4, 4) of an optical frame at `position` looking at `target`, metres.

    The image's down direction (optical y) is the world's `up` (default z, MODEL_UP for the SMPL-X
    model frame) turned into the image plane and reversed; `roll` (radians) turns the camera about
    its optical axis. Looking straight along `up`, the optical x is the world x.
    """
    position, target = np.asarray(position, np.float64), np.asarray(target, np.float64)
    z = target - position
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, np.float64))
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


def fov_intrinsics(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """(3, 3) float64 K: square pixels, principal point at the centre, `hfov_deg` across the width."""
    if not 1.0 < hfov_deg < 179.0:
        raise ValueError(f"field of view {hfov_deg} degrees, expected between 1 and 179")
    f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def assumed_camera(camera_id: str, width: int, height: int, hfov_deg: float) -> Camera:
    """Square pixels, principal point at the centre, `hfov_deg` across the image width, at the origin."""
    try:
        k = fov_intrinsics(width, height, hfov_deg)
    except ValueError as exc:
        raise ValueError(f"camera '{camera_id}': {exc}") from None
    return Camera(camera_id=camera_id, width=int(width), height=int(height), fx=k[0, 0], fy=k[1, 1], cx=k[0, 2],
                  cy=k[1, 2], world_T_camera=np.eye(4))


def virtual_camera(pelvis_camera: np.ndarray, body_box: np.ndarray, camera: Camera) -> np.ndarray:
    """(3,) float32 (tx, ty, tz) of the body in the virtual crop camera (see module docstring)."""
    width, height = max(body_box[2] - body_box[0], 1.0), max(body_box[3] - body_box[1], 1.0)
    crop_h = max(height, width / 0.75)
    crop_w = 0.75 * crop_h
    center = 0.5 * (body_box[:2] + body_box[2:])
    pelvis_uv = camera.project(pelvis_camera)
    u_crop = (pelvis_uv[0] - (center[0] - 0.5 * crop_w)) * CROP_SIZE[0] / crop_w
    v_crop = (pelvis_uv[1] - (center[1] - 0.5 * crop_h)) * CROP_SIZE[1] / crop_h
    tz = VIRTUAL_FOCAL * max(pelvis_camera[2], 0.1) * crop_h / (camera.fy * CROP_SIZE[1])
    return np.array([(u_crop - VIRTUAL_PRINCIPAL[0]) * tz / VIRTUAL_FOCAL,
                     (v_crop - VIRTUAL_PRINCIPAL[1]) * tz / VIRTUAL_FOCAL, tz], np.float32)
