"""Where an encoder gets the person box of a frame: the full frame, a box topic, or a detector.

A box is a (4,) float32 [x_min, y_min, x_max, y_max] in source-image pixels; None means "no person
in this frame" (the encoder then publishes nothing for it).
"""

from __future__ import annotations

import abc
import threading
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from muc_ros.geometry.types import ImageFrame, InvalidInput

#: detector(pixels (H, W, 3) uint8 RGB) -> list of (box (4,) xyxy pixels, score in [0, 1]) for persons
Detector = Callable[[np.ndarray], Sequence[Tuple[np.ndarray, float]]]


class PersonBoxSource(abc.ABC):
    """Gives the person box for a frame."""

    name: str = ""

    @abc.abstractmethod
    def box_for(self, frame: ImageFrame) -> Optional[np.ndarray]:
        """(4,) xyxy box in the frame's pixels, or None when the frame has no person."""


class FullFrameBoxes(PersonBoxSource):
    """The whole image is the person box (one person filling the view, or a pre-cropped stream)."""

    name = "full_frame"

    def box_for(self, frame: ImageFrame) -> Optional[np.ndarray]:
        h, w = np.asarray(frame.pixels).shape[:2]
        return np.array([0.0, 0.0, w, h], np.float32)


class TopicBoxes(PersonBoxSource):
    """Boxes pushed from outside (e.g. a detection topic), the latest per camera.

    A frame uses its camera's latest box when that box is at most `max_age_ns` away from the
    frame's stamp; otherwise the frame has no person. Thread-safe (callbacks may push concurrently).
    """

    name = "topic"

    def __init__(self, max_age_ns: int = 200_000_000):
        self.max_age_ns = int(max_age_ns)
        self._latest: Dict[str, Tuple[int, np.ndarray]] = {}
        self._lock = threading.Lock()

    def update(self, camera_id: str, stamp_ns: int, box_xyxy: np.ndarray) -> None:
        box = np.asarray(box_xyxy, np.float32).reshape(-1)
        if box.size != 4 or not np.all(np.isfinite(box)) or box[2] <= box[0] or box[3] <= box[1]:
            raise InvalidInput(f"person box for camera '{camera_id}': got {box.tolist()}, expected x_min < x_max, y_min < y_max", "bad_box")
        with self._lock:
            self._latest[camera_id] = (int(stamp_ns), box)

    def box_for(self, frame: ImageFrame) -> Optional[np.ndarray]:
        with self._lock:
            entry = self._latest.get(frame.camera_id)
        if entry is None or abs(entry[0] - frame.stamp_ns) > self.max_age_ns:
            return None
        return entry[1].copy()


class DetectorBoxes(PersonBoxSource):
    """A person detector: the largest box scoring at least `min_score` and at least `min_size` pixels.

    SMPLer-X's demo keeps boxes of at least 50 px wide and 150 px high; the defaults here keep any.
    """

    name = "detector"

    def __init__(self, detector: Detector, min_score: float = 0.5, min_size: Tuple[float, float] = (0.0, 0.0)):
        self.detector = detector
        self.min_score = float(min_score)
        self.min_size = (float(min_size[0]), float(min_size[1]))

    def box_for(self, frame: ImageFrame) -> Optional[np.ndarray]:
        best, best_area = None, 0.0
        for box, score in self.detector(frame.pixels):
            b = np.asarray(box, np.float32).reshape(4)
            w, h = b[2] - b[0], b[3] - b[1]
            if score >= self.min_score and w >= self.min_size[0] and h >= self.min_size[1] and w * h > best_area:
                best, best_area = b, float(w * h)
        return best


def make_box_source(spec: "str | PersonBoxSource") -> PersonBoxSource:
    """A box source from its name ('full_frame', 'topic') or an instance (a DetectorBoxes needs a detector)."""
    if isinstance(spec, PersonBoxSource):
        return spec
    if spec == "full_frame":
        return FullFrameBoxes()
    if spec == "topic":
        return TopicBoxes()
    raise ValueError(f"unknown person box source '{spec}' (allowed: full_frame, topic, or a DetectorBoxes instance)")
