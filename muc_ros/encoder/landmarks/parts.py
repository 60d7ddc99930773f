"""Hands and face of a batch of views: MediaPipe hand landmarks and face mesh -> SMPL-X hand poses,
jaw pose and expression, with per-camera warm starts of the face (the hands start from their own
landmarks every frame, see hands.py) and the confidences the tokens carry.

A part MediaPipe did not find stays neutral (zero pose, confidence 0). A found part whose fit
residual stays above its acceptance threshold (a hand seen edge-on, a hand crop that caught the
other hand, a face mesh on something else) is reported as found but not estimated: neutral,
confidence 0, its residual in the tokens. Confidence of an estimated part = fraction of its
landmarks inside the image x 1 / (1 + (residual / residual_scale)^2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from muc_ros.encoder.landmarks.detector import PoseLandmarks, in_image
from muc_ros.encoder.landmarks.face import MEDIAPIPE_OF_SMPLX_FACE, FaceFitter
from muc_ros.encoder.landmarks.hands import HAND_SIDES, HandFitter

HAND_RESIDUAL_SCALE_RAD = 0.15
FACE_RESIDUAL_SCALE_M = 0.002
MAX_HAND_RESIDUAL_RAD = 0.35  # acceptance: a posed hand fitted as the other side leaves ~0.5
MAX_FACE_RESIDUAL_M = 0.008  # acceptance: a real portrait on the embedded face leaves ~5-6 mm


@dataclass
class PartEstimate:
    """One hand or the face of one view.

    found: MediaPipe found it; estimated: fitted and accepted (else the pose is neutral);
    pose: (45,) hand_pose or (3,) jaw_pose, axis-angle radians; expression: (NE,) (face only);
    residual: RMS fit residual (hands: radians of bone direction; face: metres on the neutral face);
    inside: fraction of its landmarks inside the image; confidence in [0, 1]; points: (N, 2)
    pixels of its landmarks (for its box), empty when not found; rotation: (3, 3) the face's
    rotation from the body model frame to the camera axes (estimated face only, else None).
    """

    found: bool
    estimated: bool
    pose: np.ndarray
    expression: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    residual: float = 0.0
    inside: float = 0.0
    confidence: float = 0.0
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    rotation: Optional[np.ndarray] = None


@dataclass
class ViewParts:
    """left_hand, right_hand, face: PartEstimate each."""

    left_hand: PartEstimate
    right_hand: PartEstimate
    face: PartEstimate

    def hand(self, side: str) -> PartEstimate:
        return self.left_hand if side == "left" else self.right_hand


def _found_part(lm: PoseLandmarks, points: np.ndarray, accepted: bool, residual: float, residual_scale: float,
                pose: np.ndarray, expression: Optional[np.ndarray] = None,
                rotation: Optional[np.ndarray] = None) -> PartEstimate:
    """The PartEstimate of a part MediaPipe found (points (N, 2) pixels): its fit if accepted, else neutral."""
    inside = float(in_image(points, lm.width, lm.height).mean())
    quality = 1.0 / (1.0 + (residual / residual_scale) ** 2)
    expression = np.zeros(0, np.float32) if expression is None else expression

    def kept(x: np.ndarray) -> np.ndarray:
        return x.astype(np.float32) if accepted else np.zeros(x.shape, np.float32)

    return PartEstimate(True, accepted, kept(pose), kept(expression), residual=residual, inside=inside,
                        confidence=inside * quality if accepted else 0.0, points=points,
                        rotation=rotation if accepted else None)


class PartFitter:
    """Fits the hands and faces of a batch of views (module docstring).

    warm_start: start a camera's face fit from its previous accepted solution when that is at most
    max_warm_gap_ns older. max_hand_residual_rad, max_face_residual_m: acceptance thresholds.
    """

    def __init__(self, body_model, warm_start: bool = True, max_warm_gap_ns: int = 500_000_000,
                 max_hand_residual_rad: float = MAX_HAND_RESIDUAL_RAD,
                 max_face_residual_m: float = MAX_FACE_RESIDUAL_M):
        self.hands = HandFitter(body_model)
        self.face = FaceFitter(body_model)
        self.num_expression = self.face.rig.num_expression
        self.warm_start = warm_start
        self.max_warm_gap_ns = max_warm_gap_ns
        self.max_hand_residual_rad = max_hand_residual_rad
        self.max_face_residual_m = max_face_residual_m
        self._previous: Dict[Tuple[str, str], Tuple[int, tuple]] = {}

    def reset(self) -> None:
        """Forget every camera's previous solutions."""
        self._previous.clear()

    def _warm(self, key: Tuple[str, str], stamp_ns: int) -> Optional[tuple]:
        if not self.warm_start or key not in self._previous:
            return None
        stamp, state = self._previous[key]
        return state if 0 < stamp_ns - stamp <= self.max_warm_gap_ns else None

    def _fit_batches(self, keys: List[Tuple[str, str]], stamps: List[int],
                     run: Callable[[List[int], Optional[tuple]], Tuple[torch.Tensor, tuple, list]],
                     threshold: float) -> List[Tuple[bool, float, list]]:
        """Cold and warm starts as two batches. run(rows, init) -> (residual (n,), states (tuple of
        batch-first tensors), per-row outputs). Per row: (accepted, residual, outputs)."""
        warm = [self._warm(k, s) for k, s in zip(keys, stamps)]
        out: List[Optional[Tuple[bool, float, list]]] = [None] * len(keys)
        for use_warm in (False, True):
            ids = [i for i, w in enumerate(warm) if (w is not None) == use_warm]
            if not ids:
                continue
            init = tuple(torch.cat([warm[i][n] for i in ids]) for n in range(len(warm[ids[0]]))) if use_warm else None
            residual, states, rows = run(ids, init)
            for row, i in enumerate(ids):
                ok = bool(residual[row] < threshold)
                out[i] = (ok, float(residual[row]), rows[row])
                if self.warm_start and ok:
                    self._previous[keys[i]] = (stamps[i], tuple(s[row:row + 1].clone() for s in states))
                else:
                    self._previous.pop(keys[i], None)
        return out

    def _hands(self, views: Sequence[Tuple[str, int, PoseLandmarks]]) -> Dict[str, List[PartEstimate]]:
        """Both hands of every view, fitted in one batch: side -> one PartEstimate per view."""
        out = {side: [PartEstimate(False, False, np.zeros(45, np.float32)) for _ in views] for side in HAND_SIDES}
        found = [(i, side) for i, (_, _, lm) in enumerate(views) for side in HAND_SIDES
                 if getattr(lm, f"{side}_hand") is not None]
        if not found:
            return out
        observed = torch.as_tensor(np.stack([getattr(views[i][2], f"{side}_hand") for i, side in found]))
        fit = self.hands.fit(observed, [side for _, side in found])
        accepted = (fit.residual_rad < self.max_hand_residual_rad).tolist()
        for (i, side), ok, residual, pose in zip(found, accepted, fit.residual_rad.tolist(), fit.hand_pose.numpy()):
            lm = views[i][2]
            out[side][i] = _found_part(lm, getattr(lm, f"{side}_hand")[:, :2], ok, residual, HAND_RESIDUAL_SCALE_RAD,
                                       pose)
        return out

    def _faces(self, views: Sequence[Tuple[str, int, PoseLandmarks]]) -> List[PartEstimate]:
        ne = self.num_expression
        out = [PartEstimate(False, False, np.zeros(3, np.float32), np.zeros(ne, np.float32)) for _ in views]
        found = [i for i, (_, _, lm) in enumerate(views) if lm.face is not None]
        for i, (camera_id, _, _) in enumerate(views):
            if i not in found:
                self._previous.pop((camera_id, "face"), None)
        if not found:
            return out
        observed = torch.as_tensor(np.stack([views[i][2].face[MEDIAPIPE_OF_SMPLX_FACE] for i in found]))

        def run(rows: List[int], init: Optional[tuple]):
            fit = self.face.fit(observed[rows], init=init)
            rows = list(zip(fit.jaw_pose.numpy(), fit.expression.numpy(), fit.head_rotation.numpy()))
            return fit.residual_m, (fit.jaw_rotation, fit.expression), rows

        results = self._fit_batches([(views[i][0], "face") for i in found], [views[i][1] for i in found],
                                    run, self.max_face_residual_m)
        for i, (ok, residual, (jaw, expression, rotation)) in zip(found, results):
            lm = views[i][2]
            out[i] = _found_part(lm, lm.face[MEDIAPIPE_OF_SMPLX_FACE, :2], ok, residual, FACE_RESIDUAL_SCALE_M, jaw,
                                 expression, rotation)
        return out

    def fit(self, views: Sequence[Tuple[str, int, PoseLandmarks]]) -> List[ViewParts]:
        """views: (camera_id, stamp_ns, validated landmarks) each -> ViewParts each, same order."""
        hands = self._hands(views)
        return [ViewParts(lh, rh, face) for lh, rh, face in zip(hands["left"], hands["right"], self._faces(views))]
