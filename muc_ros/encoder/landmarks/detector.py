"""Person detection + 33 BlazePose landmarks per image, behind one small interface.

MediaPipePoseDetector wraps mediapipe's pose solution (the optional extra requirements/landmarks.txt,
`scripts/setup.sh --with-landmarks`). It ships the person detector and the "full" landmark model
(model_complexity=1) inside the wheel, so nothing downloads at run time; complexities 0 and 2 would
try to download and are refused here. One solution instance per camera keeps MediaPipe's tracking
state per camera (it crops the next frame around the previous landmarks).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Dict, Optional, Protocol

import numpy as np

from muc_ros.encoder.base import EncoderUnavailable
from muc_ros.encoder.landmarks.topology import NUM_LANDMARKS

log = logging.getLogger(__name__)

INSTALL_HINT = ("install the optional extra: scripts/setup.sh --with-landmarks "
                "(or pip install --no-deps -r requirements/landmarks.txt)")


@dataclass
class PoseLandmarks:
    """One person's landmarks in one image.

    image_xy: (33, 2) pixels (may lie outside the image for guessed landmarks);
    image_z: (33,) pixels, depth relative to the hips on the same scale as x (smaller = nearer);
    world: (33, 3) metres, origin between the hips, axes of the camera (x right, y down, z forward);
    visibility: (33,) in [0, 1], likelihood of being visible (not occluded);
    presence: (33,) in [0, 1], likelihood of lying inside the image;
    width, height: the image size in pixels.
    """

    image_xy: np.ndarray
    image_z: np.ndarray
    world: np.ndarray
    visibility: np.ndarray
    presence: np.ndarray
    width: int
    height: int

    def validated(self) -> "PoseLandmarks":
        """Checked float32 copy; raises ValueError naming the field."""
        shapes = {"image_xy": (NUM_LANDMARKS, 2), "image_z": (NUM_LANDMARKS,), "world": (NUM_LANDMARKS, 3),
                  "visibility": (NUM_LANDMARKS,), "presence": (NUM_LANDMARKS,)}
        out = {}
        for name, shape in shapes.items():
            arr = np.asarray(getattr(self, name), dtype=np.float32)
            if arr.shape != shape:
                raise ValueError(f"PoseLandmarks.{name}: got shape {arr.shape}, expected {shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"PoseLandmarks.{name}: contains NaN or Inf")
            out[name] = arr
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"PoseLandmarks: image size {self.width} x {self.height}, expected positive")
        return PoseLandmarks(**out, width=int(self.width), height=int(self.height))


def in_image(image_xy: np.ndarray, width: int, height: int) -> np.ndarray:
    """(N, 2) pixels -> (N,) float32, 1 inside the image, 0 outside."""
    inside = (image_xy[:, 0] >= 0) & (image_xy[:, 0] < width) & (image_xy[:, 1] >= 0) & (image_xy[:, 1] < height)
    return inside.astype(np.float32)


class LandmarkDetector(Protocol):
    """Finds one person's landmarks in an RGB image, or None."""

    def detect(self, camera_id: str, rgb: np.ndarray) -> Optional[PoseLandmarks]:
        """rgb: (H, W, 3) uint8."""

    def close(self) -> None:
        """Release the models."""


class MediaPipePoseDetector:
    """mediapipe.solutions.pose, one instance per camera.

    static_image_mode: detect the person in every image (deterministic per image) instead of
    tracking from the previous frame (faster on video). min_detection_confidence and
    min_tracking_confidence as in MediaPipe. presence: the 0.10.21 solution graph leaves
    MediaPipe's own presence at 0, so it is taken as "the landmark projects inside the image".
    """

    MODEL_COMPLEXITY = 1  # the only landmark model the wheel ships

    def __init__(self, static_image_mode: bool = False, min_detection_confidence: float = 0.5,
                 min_tracking_confidence: float = 0.5):
        try:
            import mediapipe as mp
        except ImportError as exc:
            raise EncoderUnavailable(f"the landmarks encoder needs mediapipe ({exc}); {INSTALL_HINT}") from exc
        self._pose_cls = mp.solutions.pose.Pose
        self.static_image_mode = static_image_mode
        self.min_detection_confidence = min_detection_confidence
        self.min_tracking_confidence = min_tracking_confidence
        self._solutions: Dict[str, object] = {}

    def _solution(self, camera_id: str):
        if camera_id not in self._solutions:
            self._solutions[camera_id] = self._pose_cls(
                static_image_mode=self.static_image_mode,
                model_complexity=self.MODEL_COMPLEXITY,
                smooth_landmarks=not self.static_image_mode,
                enable_segmentation=False,
                min_detection_confidence=self.min_detection_confidence,
                min_tracking_confidence=self.min_tracking_confidence,
            )
        return self._solutions[camera_id]

    def detect(self, camera_id: str, rgb: np.ndarray) -> Optional[PoseLandmarks]:
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"camera '{camera_id}': image must be (H, W, 3) uint8 RGB, got {rgb.shape} {rgb.dtype}")
        result = self._solution(camera_id).process(np.ascontiguousarray(rgb))
        if result.pose_landmarks is None or result.pose_world_landmarks is None:
            return None
        height, width = rgb.shape[:2]
        norm = np.array([[p.x, p.y, p.z, p.visibility] for p in result.pose_landmarks.landmark], dtype=np.float32)
        world = np.array([[p.x, p.y, p.z] for p in result.pose_world_landmarks.landmark], dtype=np.float32)
        image_xy = norm[:, :2] * np.array([width, height], dtype=np.float32)
        return PoseLandmarks(
            image_xy=image_xy,
            image_z=norm[:, 2] * width,
            world=world,
            visibility=np.clip(norm[:, 3], 0.0, 1.0),
            presence=in_image(image_xy, width, height),
            width=width,
            height=height,
        )

    def close(self) -> None:
        for solution in self._solutions.values():
            solution.close()
        self._solutions.clear()
