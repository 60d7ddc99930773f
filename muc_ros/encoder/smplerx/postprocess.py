"""SMPLer-X outputs of one crop -> the ViewEstimate fields, in the source camera's optical frame.

SMPLer-X predicts the body in a virtual camera of its 192 x 256 body input (focal 5000 px,
principal point (96, 128)). Seen from the source image, that camera has focal 5000 * w / 192 and
its principal point at the crop centre (w = crop width in source pixels). Both cameras share the
optical centre and axes, so the rotation carries over unchanged; the translation is re-solved so
that the pelvis projects to the same source pixel with the same apparent size in a pinhole of the
source camera (focal and principal point given, or assumed: see SourceCamera.assumed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.preprocess import Crop


@dataclass(frozen=True)
class SourceCamera:
    """Pinhole intrinsics of a source image: focal (fx, fy) and principal point (cx, cy), pixels."""

    fx: float
    fy: float
    cx: float
    cy: float

    @staticmethod
    def assumed(width: int, height: int, focal_px: "float | None" = None) -> "SourceCamera":
        """Principal point at the image centre; focal `focal_px`, or the image diagonal when None
        (a ~53 degree diagonal field of view, the usual guess for an uncalibrated camera)."""
        f = float(focal_px) if focal_px else math.hypot(width, height)
        return SourceCamera(f, f, width / 2.0, height / 2.0)


def virtual_camera(crop: Crop) -> Tuple[float, float, float, float]:
    """SMPLer-X's virtual camera expressed in source pixels: (fx, fy, cx, cy)."""
    sx = crop.w / C.INPUT_BODY_SHAPE[1]
    sy = crop.h / C.INPUT_BODY_SHAPE[0]
    return C.FOCAL[0] * sx, C.FOCAL[1] * sy, crop.x + C.PRINCPT[0] * sx, crop.y + C.PRINCPT[1] * sy


def source_translation(cam_trans: np.ndarray, pelvis: np.ndarray, crop: Crop, camera: SourceCamera) -> np.ndarray:
    """Virtual-camera translation -> smplx `transl` (3,) in the source camera frame, metres.

    cam_trans (3,): SMPLer-X's transl in its virtual camera; pelvis (3,): the rest pelvis joint of
    the body model for the predicted betas (the root joint does not move under pose), metres.
    The pelvis keeps its pixel, and depth scales by the focal ratio so the body keeps its size.
    """
    vfx, vfy, vcx, vcy = virtual_camera(crop)
    p = np.asarray(pelvis, np.float64) + np.asarray(cam_trans, np.float64)
    z = max(p[2], 1e-6)
    u = vfx * p[0] / z + vcx
    v = vfy * p[1] / z + vcy
    z_src = z * math.sqrt(camera.fx * camera.fy / (vfx * vfy))
    p_src = np.array([(u - camera.cx) * z_src / camera.fx, (v - camera.cy) * z_src / camera.fy, z_src])
    return (p_src - pelvis).astype(np.float32)
