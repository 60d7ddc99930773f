"""The landmark backend's tokens: the evidence a fusion network needs to judge this view.

The layout follows SMPLer-X's 31 task tokens, which the JRN and SRN index (fusion/jrn.py):
[0] shape and [1] camera = view token, [2] expression and [3] jaw = face token, [4:6] left / right
hand tokens, [6:28] joint tokens of the pelvis and the 21 body joints, [28:31] view token again.
All tokens are 16 floats; the last one is always 1.

Joint token of joint j, over the landmarks that pin down its rotation (topology.joint_evidence_matrix):
    [0] mean visibility  [1] mean presence (inside the image)  [2] mean fit residual, decimetres
    [3:5] mean pixel position relative to the body box, (u - centre) / half-size
    [5:8] mean world landmark, metres, hip-centred, camera axes
    [8] mean MediaPipe image depth / body box size
    [9:12] the fitted joint, metres, relative to the fitted root, camera axes
    [12] the fitted joint's depth relative to the root / 0.5 m (nearer joints are seen better)
    [13] min visibility  [14] 0, except the head's: 1 when its rotation comes from the face mesh
    (the face was estimated; estimator.head_from_face)
View token: [0] log(body box size / 450 px) [1:3] box centre / image size - 0.5 [3] mean visibility
    [4] mean presence [5] fit RMS residual, decimetres [6] log body scale [7] log(focal / box size)
    [8] root depth / 10 m [9] 1 if warm-started [10] fraction of landmarks outside the image.
Face token: the joint-token features over the pose's 11 face landmarks, [9] how far the nose is in
    front of the ears (m, camera axes; > 0 = seen from the front), and from the face mesh
    (parts.py): [10] 1 if MediaPipe found it [11] jaw / expression fit RMS residual, cm on the
    neutral face [12] fraction of its 51 fitted points inside the image [14] 1 if jaw and
    expression were estimated (fitted and accepted), 0 = neutral.
Hand token (left, right; also hand_tokens (2, 16)): the joint-token features over the pose's wrist
    and knuckle landmarks, [9] log(hand box size / 70 px), and from the hand landmarks: [10] 1 if
    MediaPipe found the hand [11] hand fit RMS bone-direction residual, radians [12] fraction of
    its 21 landmarks inside the image [14] 1 if the hand pose was estimated, 0 = neutral.
A part MediaPipe did not find has [10], [11], [12] and [14] = 0, as every part had before hands and
face were fitted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np

from muc_ros.encoder.landmarks.detector import PoseLandmarks
from muc_ros.encoder.landmarks.parts import PartEstimate, ViewParts
from muc_ros.encoder.landmarks.topology import FACE_LANDMARKS, LANDMARK_NAMES, NUM_FIT_JOINTS, joint_evidence_matrix

TOKEN_DIM = 16
NUM_TASK_TOKENS = 31
NUM_HAND_TOKENS = 2
SHAPE_TOKEN, CAMERA_TOKEN, EXPRESSION_TOKEN, JAW_TOKEN, FIRST_HAND_TOKEN, FIRST_JOINT_TOKEN = 0, 1, 2, 3, 4, 6
HAND_LANDMARKS = {side: np.array([LANDMARK_NAMES.index(f"{side}_{n}") for n in ("wrist", "pinky", "index", "thumb")])
                  for side in ("left", "right")}
_EARS = [LANDMARK_NAMES.index("left_ear"), LANDMARK_NAMES.index("right_ear")]
_NOSE = LANDMARK_NAMES.index("nose")
HEAD_JOINT = 15


def token_shapes() -> Dict[str, Tuple[int, int]]:
    return {"task_tokens": (NUM_TASK_TOKENS, TOKEN_DIM), "hand_tokens": (NUM_HAND_TOKENS, TOKEN_DIM)}


@dataclass
class ViewFit:
    """What the fit found for one view (inputs of the tokens).

    joints: (22, 3) metres, fitted root + body joints, camera axes (any origin);
    model_landmarks: (33, 3) metres, fitted landmarks, same frame; residual_m: (33,) metres;
    scale: observed / body size; root_camera: (3,) root joint in the camera frame, metres;
    focal_px; body_box, hand_boxes (2, 4): pixels xyxy; warm: warm-started; parts: the hands and
    face (parts.py).
    """

    joints: np.ndarray
    model_landmarks: np.ndarray
    residual_m: np.ndarray
    scale: float
    root_camera: np.ndarray
    focal_px: float
    body_box: np.ndarray
    hand_boxes: np.ndarray
    warm: bool
    parts: ViewParts


def _part_features(token: np.ndarray, part: PartEstimate, residual_unit: float) -> None:
    """Write a hand's or the face's fields [10], [11], [12], [14] (module docstring) into `token` (16,)."""
    token[10] = float(part.found)
    token[11] = part.residual / residual_unit
    token[12] = part.inside
    token[14] = float(part.estimated)


class TokenPacker:
    """Builds the tokens of one view (see module docstring)."""

    def __init__(self) -> None:
        evidence = joint_evidence_matrix()[:NUM_FIT_JOINTS]  # (22, 33), rows average
        groups = [evidence]
        for ids in (FACE_LANDMARKS, HAND_LANDMARKS["left"], HAND_LANDMARKS["right"]):
            row = np.zeros((1, evidence.shape[1]), np.float32)
            row[0, ids] = 1.0 / len(ids)
            groups.append(row)
        self._average = np.concatenate(groups)  # (25, 33): 22 joints, face, left hand, right hand
        self._members = self._average > 0

    def _evidence(self, lm: PoseLandmarks, fit: ViewFit, centre: np.ndarray, half: np.ndarray,
                  box_size: float) -> np.ndarray:
        """(25, 16) evidence features of the 22 joints, the face and the two hands."""
        avg = self._average
        out = np.zeros((avg.shape[0], TOKEN_DIM), np.float32)
        out[:, 0] = avg @ lm.visibility
        out[:, 1] = avg @ lm.presence
        out[:, 2] = avg @ (10.0 * fit.residual_m)
        out[:, 3:5] = avg @ ((lm.image_xy - centre) / half)
        out[:, 5:8] = avg @ lm.world
        out[:, 8] = avg @ (lm.image_z / box_size)
        out[:, 13] = np.where(self._members, lm.visibility[None], np.inf).min(1)
        out[:, 15] = 1.0
        return out

    def pack(self, lm: PoseLandmarks, fit: ViewFit) -> Tuple[np.ndarray, np.ndarray]:
        """(task_tokens (31, 16), hand_tokens (2, 16)) float32 for one view."""
        size = np.array([lm.width, lm.height], dtype=np.float32)
        centre = 0.5 * (fit.body_box[:2] + fit.body_box[2:])
        half = np.maximum(0.5 * (fit.body_box[2:] - fit.body_box[:2]), 1.0)
        box_size = float(2.0 * half.max())
        evidence = self._evidence(lm, fit, centre, half, box_size)
        joints = evidence[:NUM_FIT_JOINTS]
        rel = fit.joints - fit.joints[0]
        joints[:, 9:12] = rel
        joints[:, 12] = rel[:, 2] / 0.5
        joints[HEAD_JOINT, 14] = float(fit.parts.face.estimated)

        view = np.zeros(TOKEN_DIM, np.float32)
        view[0] = np.log(box_size / 450.0)
        view[1:3] = centre / size - 0.5
        view[3] = lm.visibility.mean()
        view[4] = lm.presence.mean()
        view[5] = 10.0 * np.sqrt(np.mean(fit.residual_m**2))
        view[6] = np.log(max(fit.scale, 1e-3))
        view[7] = np.log(fit.focal_px / box_size)
        view[8] = fit.root_camera[2] / 10.0
        view[9] = float(fit.warm)
        view[10] = 1.0 - lm.presence.mean()
        view[15] = 1.0

        face = evidence[NUM_FIT_JOINTS]
        face[9] = fit.model_landmarks[_EARS, 2].mean() - fit.model_landmarks[_NOSE, 2]
        hands = evidence[NUM_FIT_JOINTS + 1:]
        _part_features(face, fit.parts.face, 0.01)
        hands[:, 9] = np.log(np.maximum(fit.hand_boxes[:, 2] - fit.hand_boxes[:, 0], 1.0) / 70.0)
        for row, part in enumerate((fit.parts.left_hand, fit.parts.right_hand)):
            _part_features(hands[row], part, 1.0)

        task = np.zeros((NUM_TASK_TOKENS, TOKEN_DIM), np.float32)
        task[[SHAPE_TOKEN, CAMERA_TOKEN]] = view
        task[[EXPRESSION_TOKEN, JAW_TOKEN]] = face
        task[FIRST_HAND_TOKEN:FIRST_HAND_TOKEN + 2] = hands
        task[FIRST_JOINT_TOKEN:FIRST_JOINT_TOKEN + NUM_FIT_JOINTS] = joints
        task[FIRST_JOINT_TOKEN + NUM_FIT_JOINTS:] = view
        return task, hands.copy()
