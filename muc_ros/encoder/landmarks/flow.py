"""The body's landmarks carried from one image of a camera to the next by optical flow (no rclpy).

Between two runs of the landmark model (backend.py: `landmark_every`), a camera's 33 pose
landmarks are followed by OpenCV's pyramidal Lucas-Kanade flow from the previous image to this one,
on grey copies at most `max_side` pixels high or wide (a few ms against ~25 ms for the landmark
model at 544 x 960 on this machine). A point the flow loses (status 0, or its forward-backward
error above `max_fb_px` pixels of the grey copy) moves with the median of the points kept and
its visibility is halved; when fewer than `min_kept` visible points are kept, tracking gives up and
the caller runs the model. World landmarks, depths and hand / face landmarks are not tracked: the
world landmarks are the previous ones (their pose changes little in one frame), the hands and face
are left out (`parts_fresh=False`: the estimator carries the last ones it fitted).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional, Tuple

import cv2
import numpy as np

from muc_ros.encoder.landmarks.detector import PoseLandmarks, in_image

SEEN = 0.5  # a landmark counts as visible (for min_kept) from this visibility


@dataclass
class _Previous:
    gray: np.ndarray
    landmarks: PoseLandmarks


class LandmarkFlow:
    """Per camera: remember(camera, rgb, landmarks) after every image, track(camera, rgb) on the next.

    window: Lucas-Kanade window side in pixels of the grey copy; levels: pyramid levels above it;
    max_fb_px: forward-backward error (pixels of the grey copy) above which a point counts as lost;
    min_kept: visible points that must be kept for the track to hold; max_side: the grey copy's
    largest side in pixels.
    """

    def __init__(self, window: int = 15, levels: int = 2, max_fb_px: float = 1.0, min_kept: int = 8,
                 max_side: int = 480):
        self.max_side = int(max_side)
        self.window = int(window)
        self.levels = int(levels)
        self.max_fb_px = float(max_fb_px)
        self.min_kept = int(min_kept)
        self._previous: Dict[str, _Previous] = {}
        self._criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03)
        self._last: Optional[Tuple[np.ndarray, np.ndarray]] = None  # (the image, its grey copy)

    def _scale(self, rgb: np.ndarray) -> float:
        return min(1.0, self.max_side / max(rgb.shape[:2]))

    def _gray(self, rgb: np.ndarray) -> np.ndarray:
        """The image's grey copy (made once for track and remember of the same image)."""
        if self._last is None or self._last[0] is not rgb:
            gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
            scale = self._scale(rgb)
            if scale < 1.0:
                gray = cv2.resize(gray, (round(gray.shape[1] * scale), round(gray.shape[0] * scale)),
                                  interpolation=cv2.INTER_AREA)
            self._last = (rgb, gray)
        return self._last[1]

    def remember(self, camera_id: str, rgb: np.ndarray, landmarks: PoseLandmarks) -> None:
        """The landmarks of `rgb` (full-image pixels), the start of the next track."""
        self._previous[camera_id] = _Previous(self._gray(rgb), landmarks)
        self._last = None

    def forget(self, camera_id: str) -> None:
        self._previous.pop(camera_id, None)

    def track(self, camera_id: str, rgb: np.ndarray) -> Optional[PoseLandmarks]:
        """The previous image's landmarks moved onto `rgb` (same size), or None when there is no
        previous image of that size or too few points could be followed."""
        previous = self._previous.get(camera_id)
        if previous is None or (previous.landmarks.height, previous.landmarks.width) != rgb.shape[:2]:
            return None
        gray = self._gray(rgb)
        lm = previous.landmarks
        scale = self._scale(rgb)
        start = (scale * lm.image_xy).astype(np.float32).reshape(-1, 1, 2)
        options = dict(winSize=(self.window, self.window), maxLevel=self.levels, criteria=self._criteria)
        moved, status, _ = cv2.calcOpticalFlowPyrLK(previous.gray, gray, start, None, **options)
        back, back_status, _ = cv2.calcOpticalFlowPyrLK(gray, previous.gray, moved, None, **options)
        error = np.linalg.norm((back - start).reshape(-1, 2), axis=1)
        kept = (status.ravel() == 1) & (back_status.ravel() == 1) & (error <= self.max_fb_px)
        if int((kept & (lm.visibility >= SEEN)).sum()) < self.min_kept:
            return None
        moved = moved.reshape(-1, 2) / scale
        shift = np.median(moved[kept] - lm.image_xy[kept], axis=0)
        image_xy = np.where(kept[:, None], moved, lm.image_xy + shift).astype(np.float32)
        visibility = np.where(kept, lm.visibility, 0.5 * lm.visibility).astype(np.float32)
        height, width = rgb.shape[:2]
        return PoseLandmarks(image_xy=image_xy, image_z=lm.image_z, world=lm.world, visibility=visibility,
                             presence=in_image(image_xy, width, height), width=width, height=height,
                             parts_fresh=False, tracked=True)
