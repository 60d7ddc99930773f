"""Tokens of the simulated encoder: image-observable evidence, blurred into a feature code.

Layout follows SMPLer-X's 31 task tokens: [0] shape, [1] camera, [2] expression, [3] jaw,
[4:6] hands, [6:31] body (tokens 6..27 hold the pelvis and the 21 body joints, 28..30 repeat the
view-level evidence). hand_tokens (2, D): left and right hand.

Each token is tanh(W x + e_k) + n, where x holds a few cues an image would show (each with its own
observation noise): a joint's 2D position in the body box, an occlusion cue (occlusion + noise), an
out-of-image flag, the log apparent size, a motion-blur cue, a relative depth cue, face / palm
facing cosines. W (D, 8) and the token embeddings e_k are fixed random matrices (the "encoder's
weights", seeded by TOKEN_CODE_SEED), n ~ N(0, 0.05^2). The simulator's noise levels never enter.
"""

from __future__ import annotations

from typing import Dict, Tuple

import numpy as np

from muc_ros.body.skeleton import JOINT_NAMES, LEFT_HAND_JOINTS, RIGHT_HAND_JOINTS
from muc_ros.sim.noise import ViewNoise
from muc_ros.sim.observation import BODY_JOINTS, ViewGeometry

NUM_TASK_TOKENS = 31
TASK_TOKEN_DIM = 32
NUM_HAND_TOKENS = 2
HAND_TOKEN_DIM = 32
NUM_CUES = 8
TOKEN_CODE_SEED = 20250301
_J = {name: i for i, name in enumerate(JOINT_NAMES)}


def token_shapes() -> Dict[str, Tuple[int, int]]:
    return {"task_tokens": (NUM_TASK_TOKENS, TASK_TOKEN_DIM), "hand_tokens": (NUM_HAND_TOKENS, HAND_TOKEN_DIM)}


class TokenCode:
    """The fixed projection from cues to token space (same for every camera and run)."""

    def __init__(self, seed: int = TOKEN_CODE_SEED):
        rng = np.random.default_rng(seed)
        self.w_task = rng.normal(0.0, 1.2 / np.sqrt(NUM_CUES), (TASK_TOKEN_DIM, NUM_CUES))
        self.e_task = rng.normal(0.0, 0.3, (NUM_TASK_TOKENS, TASK_TOKEN_DIM))
        self.w_hand = rng.normal(0.0, 1.2 / np.sqrt(NUM_CUES), (HAND_TOKEN_DIM, NUM_CUES))
        self.e_hand = rng.normal(0.0, 0.3, (NUM_HAND_TOKENS, HAND_TOKEN_DIM))

    def encode(self, geom: ViewGeometry, noise: ViewNoise, rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
        """(task_tokens (31, D), hand_tokens (2, Dh)) float32 for one view."""
        occ_cue = np.clip(geom.occlusion + rng.normal(0.0, 0.15, geom.occlusion.shape), 0.0, 1.0)
        out_cue = np.where(rng.random(geom.in_image.shape) < 0.03, geom.in_image, ~geom.in_image).astype(np.float64)
        size_cue = np.log(geom.body_size_px / 450.0) + rng.normal(0.0, 0.1)
        blur_cue = noise.blur + rng.normal(0.0, 0.1)
        box = geom.body_box.astype(np.float64)
        center, half = 0.5 * (box[:2] + box[2:]), np.maximum(0.5 * (box[2:] - box[:2]), 1.0)
        uv = (geom.uv - center) / half + rng.normal(0.0, 0.03, geom.uv.shape)
        depth = geom.joints_camera[:, 2]
        depth_cue = (depth - depth[0]) / 0.5 + rng.normal(0.0, 0.1, depth.shape)
        view = [size_cue, blur_cue, geom.truncation + rng.normal(0.0, 0.05), occ_cue[BODY_JOINTS].mean()]

        cues = np.zeros((NUM_TASK_TOKENS, NUM_CUES))
        cues[:, -1] = 1.0
        cues[0, :4] = view
        cues[1, :4] = view
        cues[1, 4:7] = (center[0] / geom.camera.width - 0.5, center[1] / geom.camera.height - 0.5,
                        np.log(geom.camera.fx / max(geom.body_size_px, 1.0)))
        face_cue = geom.face_facing + rng.normal(0.0, 0.15)
        face_size_cue = np.log(geom.face_size_px / 90.0) + rng.normal(0.0, 0.1)
        for k in (2, 3):
            cues[k, :7] = (face_cue, face_size_cue, occ_cue[_J["head"]], blur_cue, uv[_J["head"], 0], uv[_J["head"], 1],
                           out_cue[_J["head"]])
        hand_cues = np.zeros((NUM_HAND_TOKENS, NUM_CUES))
        hand_cues[:, -1] = 1.0
        for side, (name, ids) in enumerate((("left_wrist", LEFT_HAND_JOINTS), ("right_wrist", RIGHT_HAND_JOINTS))):
            j = _J[name]
            hand_cues[side, :7] = (geom.palm_facing[side] + rng.normal(0.0, 0.15),
                                   np.log(geom.hand_size_px[side] / 70.0) + rng.normal(0.0, 0.1),
                                   occ_cue[[j] + ids].mean(), out_cue[[j] + ids].mean(), blur_cue, uv[j, 0], uv[j, 1])
        cues[4:6] = hand_cues
        for k, j in enumerate(BODY_JOINTS):
            cues[6 + k, :7] = (uv[j, 0], uv[j, 1], occ_cue[j], out_cue[j], size_cue, blur_cue, depth_cue[j])
        cues[6 + len(BODY_JOINTS):, :4] = view

        task = np.tanh(cues @ self.w_task.T + self.e_task) + rng.normal(0.0, 0.05, (NUM_TASK_TOKENS, TASK_TOKEN_DIM))
        hand = np.tanh(hand_cues @ self.w_hand.T + self.e_hand) + rng.normal(0.0, 0.05, (NUM_HAND_TOKENS, HAND_TOKEN_DIM))
        return task.astype(np.float32), hand.astype(np.float32)
