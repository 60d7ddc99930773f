"""Which person in a camera's images is the subject: chosen once, then kept by tracking (no rclpy, numpy only).

Real scenes hold bystanders. Per camera, a SubjectTracker takes the person candidates a detector
found in each frame (boxes in pixels, any detector) and answers with the subject's box:
- the first subject is the largest, most central candidate: score = sqrt(box area) x
  (1 - centre_weight x distance of the box centre from the image centre / half the image diagonal),
  chosen again at each detection until a measurement of it is taken (`confirmed`);
- after that the subject is followed by its measurements (`observe`: the box of the landmarks found
  around it, every frame): its box centre moves with a smoothed velocity (extrapolated at most
  `max_coast_s`), and a measurement is the subject only when its centre lies within `gate` box
  heights of the prediction and its height within a factor of 2, so a model that jumps to a
  bystander is caught;
- detections (`update`) re-acquire the subject only once it has not been measured for
  `lost_after_s`, with the same gate, which then widens with the time lost (to 1.5 x), still
  around the last place seen: a bystander elsewhere in the image is never taken; only after `forget_after_s` (the
  subject left the view) is the subject chosen anew;
- `persons_in_view` says how many candidates the last detection had (several = bystanders).
Where persons overlap in the image, position alone cannot tell them apart (a landmark model can
slide from one to the other over a few frames): `Appearance` keeps the colours of the subject's
torso and refuses a measurement whose torso looks like someone else's.
A box given from outside (a person_box topic, another detector) replaces the track (`force`).

Boxes are (4,) float [x_min, y_min, x_max, y_max] in image pixels; stamps integer nanoseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import cv2
import numpy as np


def box_center(box: np.ndarray) -> np.ndarray:
    return 0.5 * (np.asarray(box[:2], np.float64) + np.asarray(box[2:], np.float64))


def box_height(box: np.ndarray) -> float:
    return max(float(box[3] - box[1]), 1.0)


def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two xyxy boxes (0 when either is empty)."""
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def selection_score(box: np.ndarray, width: int, height: int, centre_weight: float = 0.5) -> float:
    """Largest and most central first: sqrt(area) x (1 - centre_weight x normalised centre distance)."""
    size = math.sqrt(max(float((box[2] - box[0]) * (box[3] - box[1])), 0.0))
    offset = np.linalg.norm(box_center(box) - [width / 2.0, height / 2.0]) / (0.5 * math.hypot(width, height))
    return size * (1.0 - centre_weight * min(float(offset), 1.0))


@dataclass
class SubjectTracker:
    """One camera's subject (see the module docstring)."""

    centre_weight: float = 0.5
    gate: float = 0.25
    lost_after_s: float = 0.3
    forget_after_s: float = 5.0
    max_coast_s: float = 0.2
    box: Optional[np.ndarray] = None
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    last_stamp_ns: int = -1
    seen_stamp_ns: int = -1
    persons_in_view: int = 0
    switches_refused: int = 0
    confirmed: bool = False  # a measurement was taken since the subject was chosen

    def reset(self) -> None:
        self.box, self.velocity, self.persons_in_view = None, np.zeros(2), 0
        self.last_stamp_ns = self.seen_stamp_ns = -1

    def predicted(self, stamp_ns: int) -> Optional[np.ndarray]:
        """The subject's box moved on to `stamp_ns` with its velocity (pixels per second)."""
        if self.box is None:
            return None
        shift = self.velocity * min(max(0.0, (stamp_ns - self.last_stamp_ns) / 1e9), self.max_coast_s)
        return self.box + np.concatenate([shift, shift])

    def _gate(self, stamp_ns: int) -> float:
        """`gate`, widened by half of it per second lost beyond lost_after_s, at most 1.5 x."""
        lost_s = (stamp_ns - self.seen_stamp_ns) / 1e9
        return self.gate * min(1.0 + 0.5 * max(0.0, lost_s - self.lost_after_s), 1.5)

    def matches(self, box: np.ndarray, stamp_ns: int) -> bool:
        """Whether `box` can be the subject at `stamp_ns` (centre within the gate, height within 2x)."""
        pred = self.predicted(stamp_ns)
        if pred is None:
            return True
        distance = np.linalg.norm(box_center(box) - box_center(pred)) / box_height(pred)
        ratio = box_height(box) / box_height(pred)
        return bool(distance <= self._gate(stamp_ns) and 0.5 <= ratio <= 2.0)

    def update(self, stamp_ns: int, candidates: Sequence[np.ndarray], width: int, height: int) -> Optional[np.ndarray]:
        """A detection's candidates (possibly none) -> the subject's box at `stamp_ns`, or None when
        no subject was ever found (or it was forgotten)."""
        candidates = [np.asarray(c, np.float64).reshape(4) for c in candidates]
        self.persons_in_view = len(candidates)
        if self.box is not None and (stamp_ns - self.seen_stamp_ns) / 1e9 > self.forget_after_s:
            self.reset()
        if self.box is None or not self.confirmed:  # choose (again, while no measurement confirmed it)
            if not candidates:
                return self.predicted(stamp_ns)
            best = max(candidates, key=lambda c: selection_score(c, width, height, self.centre_weight))
            self._start(stamp_ns, best)
            return self.box.copy()
        pred = self.predicted(stamp_ns)
        if (stamp_ns - self.seen_stamp_ns) / 1e9 <= self.lost_after_s:
            return pred  # measured recently: the detection only counts the persons in view
        fitting = [c for c in candidates if self.matches(c, stamp_ns)]
        if fitting:
            self._start(stamp_ns, min(fitting, key=lambda c: np.linalg.norm(box_center(c) - box_center(pred))))
        return self.box.copy() if fitting else pred

    def observe(self, stamp_ns: int, box: np.ndarray) -> bool:
        """A measurement of the subject (e.g. the box of the landmarks found in its region): taken
        when it fits the track (True), refused when it is someone else (False)."""
        box = np.asarray(box, np.float64).reshape(4)
        if self.box is None:
            self._start(stamp_ns, box)
        elif not self.matches(box, stamp_ns):
            self.switches_refused += 1
            return False
        else:
            self._measure(stamp_ns, box)
        self.confirmed = True
        return True

    def force(self, stamp_ns: int, box: np.ndarray) -> np.ndarray:
        """A box from outside (person_box topic, a detector) is the subject from now on."""
        self._start(stamp_ns, np.asarray(box, np.float64).reshape(4))
        self.confirmed = True
        return self.box.copy()

    def _start(self, stamp_ns: int, box: np.ndarray) -> None:
        self.box, self.velocity, self.confirmed = box.copy(), np.zeros(2), False
        self.last_stamp_ns = self.seen_stamp_ns = stamp_ns

    def _measure(self, stamp_ns: int, box: np.ndarray) -> None:
        dt = (stamp_ns - self.last_stamp_ns) / 1e9
        if dt > 0:
            measured = (box_center(box) - box_center(self.box)) / dt
            self.velocity = 0.7 * self.velocity + 0.3 * measured
        self.box = box.copy()
        self.last_stamp_ns = self.seen_stamp_ns = stamp_ns


def region_around(box: np.ndarray, width: int, height: int, margin: float = 1.4) -> np.ndarray:
    """(4,) int xyxy region of the image around `box`: its height x margin, as wide (square) at least,
    clipped to the image. The image region an estimator looks at for the subject."""
    centre = box_center(box)
    half = 0.5 * margin * max(box_height(box), float(box[2] - box[0]))
    lo = np.floor(np.maximum(centre - half, 0.0))
    hi = np.ceil(np.minimum(centre + half, [width, height]))
    return np.concatenate([lo, hi]).astype(np.int64)



def colour_histogram(rgb: np.ndarray, box: np.ndarray) -> Optional[np.ndarray]:
    """Hue-saturation histogram (12 x 8 bins, sums to 1) of the image inside `box`, or None when
    the box holds fewer than 64 pixels."""
    height, width = rgb.shape[:2]
    x0, y0 = (int(max(v, 0)) for v in np.floor(box[:2]))
    x1, y1 = int(min(np.ceil(box[2]), width)), int(min(np.ceil(box[3]), height))
    if (x1 - x0) * (y1 - y0) < 64:
        return None
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1], None, [12, 8], [0, 180, 0, 256]).astype(np.float32)
    return hist / max(float(hist.sum()), 1.0)


@dataclass
class Appearance:
    """The subject's torso colours, learnt from the measurements taken (slowly, `rate` a frame).
    max_distance: Bhattacharyya distance in [0, 1] above which a torso is someone else's."""

    max_distance: float = 0.5
    rate: float = 0.05
    reference: Optional[np.ndarray] = None

    def distance(self, hist: np.ndarray) -> float:
        if self.reference is None:
            return 0.0
        return float(cv2.compareHist(self.reference, hist, cv2.HISTCMP_BHATTACHARYYA))

    def accepts(self, hist: Optional[np.ndarray]) -> bool:
        return hist is None or self.distance(hist) <= self.max_distance

    def learn(self, hist: Optional[np.ndarray]) -> None:
        if hist is not None:
            self.reference = hist.copy() if self.reference is None else \
                (1.0 - self.rate) * self.reference + self.rate * hist
