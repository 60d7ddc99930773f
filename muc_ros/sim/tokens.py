"""What the simulated encoder sees of a view (cues), its tokens and its per-joint confidence.

Cues are only what an image shows, each observed with noise of its own (a random stream that no
error draw shares, see views.py): the 2D positions of the joints a keypoint detector finds (inside
the image; occluded joints are missed more often), the size of the box around them, a noisy
occlusion estimate, the detected fraction of the body, motion blur, face and palm facing and the
sizes of the face and hands. Joints outside the image give no position and no size. Nothing is read
from the noise model: sigmas, failure draws and sampled errors never enter.

Tokens follow SMPLer-X's 31 task tokens: [0] shape, [1] camera, [2] expression, [3] jaw, [4:6]
hands, [6:31] body (tokens 6..27 hold the pelvis and the 21 body joints, 28..30 repeat the
view-level evidence). hand_tokens (2, D): left and right hand. Each token is tanh(W x + e_k) + n
with x a few cues, W (D, 8) and the token embeddings e_k fixed random matrices (the "encoder's
weights", seeded by TOKEN_CODE_SEED), n ~ N(0, 0.05^2).

The published joint_confidence (55,) is a fixed rule on the same cues, as a real encoder's
visibility score: detected x (1 - 0.6 occlusion cue) x size term x (1 - 0.5 blur cue), with the
hand and face terms for fingers and jaw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np

from muc_ros.body.skeleton import JOINT_NAMES, LEFT_HAND_JOINTS, RIGHT_HAND_JOINTS
from muc_ros.sim.observation import BODY_JOINTS, ViewGeometry

NUM_TASK_TOKENS = 31
TASK_TOKEN_DIM = 32
NUM_HAND_TOKENS = 2
HAND_TOKEN_DIM = 32
NUM_CUES = 8
TOKEN_CODE_SEED = 20250301
_J = {name: i for i, name in enumerate(JOINT_NAMES)}
_HANDS = (("left_wrist", LEFT_HAND_JOINTS), ("right_wrist", RIGHT_HAND_JOINTS))
MISS_GAIN = 0.3  # probability that the detector misses a fully occluded joint


def token_shapes() -> Dict[str, Tuple[int, int]]:
    return {"task_tokens": (NUM_TASK_TOKENS, TASK_TOKEN_DIM), "hand_tokens": (NUM_HAND_TOKENS, HAND_TOKEN_DIM)}


@dataclass
class ViewCues:
    """What the encoder sees of one view, each with observation noise.

    detected (55,) float 0/1; uv (55, 2) detected joints in the detected box, [-1, 1] over the box
    (0 where not detected); occlusion (55,) in [0, 1] (0.5 outside the image); log_size: log(box size / 450 px); detected
    fraction of the 22 body joints; blur; box_center (2,) in the image, [-0.5, 0.5]; log_focal:
    log(fx / box size); face_facing, face_log_size (log(px / 90)); palm_facing (2,), hand_log_size
    (2,) (log(px / 70)), 0 for a face or hand whose root joint is not detected.
    """

    detected: np.ndarray
    uv: np.ndarray
    occlusion: np.ndarray
    log_size: float
    detected_fraction: float
    blur: float
    box_center: np.ndarray
    log_focal: float
    face_facing: float
    face_log_size: float
    palm_facing: np.ndarray
    hand_log_size: np.ndarray


def observe_cues(geom: ViewGeometry, blur: float, rng: np.random.Generator) -> ViewCues:
    """The cues of one view (a fixed number of draws from `rng`)."""
    occ_noise = rng.normal(0.0, 0.25, geom.occlusion.shape)
    miss = rng.random(geom.in_image.shape) < MISS_GAIN * geom.occlusion
    uv_noise = rng.normal(0.0, 0.03, geom.uv.shape)
    scalar = rng.normal(0.0, 1.0, 9)
    detected = (geom.in_image & ~miss).astype(np.float64)
    box = geom.body_box.astype(np.float64)
    center, half = 0.5 * (box[:2] + box[2:]), np.maximum(0.5 * (box[2:] - box[:2]), 1.0)
    uv = ((geom.uv - center) / half + uv_noise) * detected[:, None]
    size = max(geom.visible_size_px, 1.0)
    head = detected[_J["head"]]
    wrists = detected[[_J["left_wrist"], _J["right_wrist"]]]
    return ViewCues(
        detected=detected,
        uv=uv,
        occlusion=np.where(geom.in_image, np.clip(geom.occlusion + occ_noise, 0.0, 1.0), 0.5),  # outside: unknown
        log_size=float(np.log(size / 450.0) + 0.1 * scalar[0]),
        detected_fraction=float(detected[BODY_JOINTS].mean()),
        blur=float(blur + 0.1 * scalar[1]),
        box_center=np.array([center[0] / geom.camera.width - 0.5, center[1] / geom.camera.height - 0.5]),
        log_focal=float(np.log(geom.camera.fx / size) + 0.1 * scalar[2]),
        face_facing=float(head * (geom.face_facing + 0.25 * scalar[3])),
        face_log_size=float(head * (np.log(geom.face_size_px / 90.0) + 0.1 * scalar[4])),
        palm_facing=wrists * (geom.palm_facing + 0.25 * scalar[5:7]),
        hand_log_size=wrists * (np.log(geom.hand_size_px / 70.0) + 0.1 * scalar[7:9]),
    )


def _quality(log_size) -> np.ndarray:
    """Confidence term of apparent size: 1 at or above the reference size, falling below it."""
    return 1.0 / (1.0 + 0.6 * np.maximum(0.0, -np.asarray(log_size)))


def joint_confidence(cues: ViewCues) -> np.ndarray:
    """(55,) float32 in [0, 1]: the encoder's per-joint confidence from its cues (module docstring)."""
    blur = 1.0 - 0.5 * np.clip(cues.blur, 0.0, 1.0)
    conf = cues.detected * (1.0 - 0.6 * cues.occlusion) * _quality(cues.log_size) * blur
    for side, (wrist, ids) in enumerate(_HANDS):
        j = _J[wrist]
        hand = (cues.detected[j] * _quality(cues.hand_log_size[side]) * (1.0 - 0.5 * max(0.0, -cues.palm_facing[side]))
                * (1.0 - 0.6 * cues.occlusion[ids]) * blur)
        conf[ids] = hand
    face = cues.detected[_J["head"]] * _quality(cues.face_log_size) * np.clip(0.5 * (1.0 + cues.face_facing), 0.0, 1.0)
    for name in ("jaw", "left_eye_smplhf", "right_eye_smplhf"):
        conf[_J[name]] = face * blur
    return np.clip(conf, 0.0, 1.0).astype(np.float32)


class TokenCode:
    """The fixed projection from cues to token space (same for every camera and run)."""

    def __init__(self, seed: int = TOKEN_CODE_SEED):
        rng = np.random.default_rng(seed)
        self.w_task = rng.normal(0.0, 1.2 / np.sqrt(NUM_CUES), (TASK_TOKEN_DIM, NUM_CUES))
        self.e_task = rng.normal(0.0, 0.3, (NUM_TASK_TOKENS, TASK_TOKEN_DIM))
        self.w_hand = rng.normal(0.0, 1.2 / np.sqrt(NUM_CUES), (HAND_TOKEN_DIM, NUM_CUES))
        self.e_hand = rng.normal(0.0, 0.3, (NUM_HAND_TOKENS, HAND_TOKEN_DIM))

    def encode(self, cues: ViewCues, rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
        """(task_tokens (31, D), hand_tokens (2, Dh)) float32 for one view's cues."""
        c = cues
        occ = c.occlusion
        view = [c.log_size, c.blur, 1.0 - c.detected_fraction, occ[BODY_JOINTS].mean()]
        cues_task = np.zeros((NUM_TASK_TOKENS, NUM_CUES))
        cues_task[:, -1] = 1.0
        cues_task[0, :4] = view
        cues_task[1, :4] = view
        cues_task[1, 4:7] = (c.box_center[0], c.box_center[1], c.log_focal)
        head = _J["head"]
        for k in (2, 3):
            cues_task[k, :7] = (c.face_facing, c.face_log_size, occ[head], c.blur, c.uv[head, 0], c.uv[head, 1],
                                c.detected[head])
        hand_cues = np.zeros((NUM_HAND_TOKENS, NUM_CUES))
        hand_cues[:, -1] = 1.0
        for side, (wrist, ids) in enumerate(_HANDS):
            j = _J[wrist]
            hand_cues[side, :7] = (c.palm_facing[side], c.hand_log_size[side], occ[[j] + ids].mean(), c.detected[j],
                                   c.blur, c.uv[j, 0], c.uv[j, 1])
        cues_task[4:6] = hand_cues
        for k, j in enumerate(BODY_JOINTS):
            cues_task[6 + k, :7] = (c.uv[j, 0], c.uv[j, 1], occ[j], c.detected[j], c.log_size, c.blur, c.face_facing)
        cues_task[6 + len(BODY_JOINTS):, :4] = view
        task = np.tanh(cues_task @ self.w_task.T + self.e_task) + rng.normal(0.0, 0.05, (NUM_TASK_TOKENS, TASK_TOKEN_DIM))
        hand = np.tanh(hand_cues @ self.w_hand.T + self.e_hand) + rng.normal(0.0, 0.05, (NUM_HAND_TOKENS, HAND_TOKEN_DIM))
        return task.astype(np.float32), hand.astype(np.float32)
