"""Plausible random SMPL-X poses, shapes and expressions, and smooth motion through them.

Poses are drawn per degree of freedom inside hand-set joint limits (axis-angle components in the
model frame: y up, z forward, x = the subject's left), scaled by a per-sample "activity" so
rest-like and extreme poses both occur. Fingers curl about their bending axis by a per-finger
amount; the jaw opens about x. Motion interpolates between such key poses with smoothstep easing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict

import numpy as np

from muc_ros.body.skeleton import JOINT_NAMES

# (x, y, z) ranges in radians for the 21 body joints, in body_pose order (joints 1..21).
_BODY_LIMITS: Dict[str, tuple] = {
    "left_hip": ((-1.8, 0.4), (-0.5, 0.5), (-0.2, 0.8)),
    "right_hip": ((-1.8, 0.4), (-0.5, 0.5), (-0.8, 0.2)),
    "spine1": ((-0.3, 0.6), (-0.4, 0.4), (-0.3, 0.3)),
    "left_knee": ((0.0, 2.2), (-0.1, 0.1), (-0.1, 0.1)),
    "right_knee": ((0.0, 2.2), (-0.1, 0.1), (-0.1, 0.1)),
    "spine2": ((-0.2, 0.4), (-0.4, 0.4), (-0.2, 0.2)),
    "left_ankle": ((-0.5, 0.7), (-0.2, 0.2), (-0.2, 0.2)),
    "right_ankle": ((-0.5, 0.7), (-0.2, 0.2), (-0.2, 0.2)),
    "spine3": ((-0.2, 0.4), (-0.4, 0.4), (-0.2, 0.2)),
    "left_foot": ((-0.2, 0.2), (-0.1, 0.1), (-0.1, 0.1)),
    "right_foot": ((-0.2, 0.2), (-0.1, 0.1), (-0.1, 0.1)),
    "neck": ((-0.4, 0.6), (-0.6, 0.6), (-0.3, 0.3)),
    "left_collar": ((-0.1, 0.1), (-0.2, 0.2), (-0.3, 0.3)),
    "right_collar": ((-0.1, 0.1), (-0.2, 0.2), (-0.3, 0.3)),
    "head": ((-0.3, 0.4), (-0.5, 0.5), (-0.2, 0.2)),
    "left_shoulder": ((-0.8, 0.8), (-1.5, 0.6), (-1.4, 0.6)),
    "right_shoulder": ((-0.8, 0.8), (-0.6, 1.5), (-0.6, 1.4)),
    "left_elbow": ((-0.5, 0.5), (-2.3, 0.0), (-0.2, 0.2)),
    "right_elbow": ((-0.5, 0.5), (0.0, 2.3), (-0.2, 0.2)),
    "left_wrist": ((-0.6, 0.6), (-0.3, 0.3), (-0.6, 0.6)),
    "right_wrist": ((-0.6, 0.6), (-0.3, 0.3), (-0.6, 0.6)),
}
BODY_LIMITS = np.array([_BODY_LIMITS[name] for name in JOINT_NAMES[1:22]], np.float64)  # (21, 3, 2)

# Per finger segment (1, 2, 3): the largest flexion, radians.
_FLEXION = np.array([1.4, 1.6, 1.0])
NUM_FINGERS = 5
THUMB = 4


@dataclass
class PoseSample:
    """One body configuration (float32 arrays, axis-angle radians)."""

    body_pose: np.ndarray  # (63,)
    left_hand_pose: np.ndarray  # (45,)
    right_hand_pose: np.ndarray  # (45,)
    jaw_pose: np.ndarray  # (3,)
    betas: np.ndarray  # (NB,)
    expression: np.ndarray  # (NE,)


def sample_body_pose(rng: np.random.Generator) -> np.ndarray:
    """(63,) body pose inside BODY_LIMITS; an activity in [0.25, 1] pulls it toward the rest pose."""
    lo, hi = BODY_LIMITS[..., 0], BODY_LIMITS[..., 1]
    activity = rng.uniform(0.25, 1.0)
    pose = np.clip(activity * rng.uniform(lo, hi), lo, hi)
    return pose.reshape(63).astype(np.float32)


def sample_hand_pose(rng: np.random.Generator, side: str) -> np.ndarray:
    """(45,) hand pose relative to the flat hand: per-finger curl, a little spread, a free thumb."""
    sign = -1.0 if side == "left" else 1.0  # fingers point along +x (left) / -x (right); curl toward the palm
    pose = np.zeros((NUM_FINGERS, 3, 3))
    curl = rng.beta(0.8, 0.8, NUM_FINGERS)
    pose[:, :, 2] = sign * curl[:, None] * _FLEXION[None, :]
    pose[:, 0, 1] = rng.uniform(-0.2, 0.2, NUM_FINGERS)
    pose[THUMB] = rng.uniform(-0.4, 0.4, (3, 3))
    return pose.reshape(45).astype(np.float32)


def sample_pose(rng: np.random.Generator, num_betas: int = 10, num_expression: int = 10) -> PoseSample:
    """A random body, hands, jaw, shape (betas ~ N(0,1) clipped to +-2.5) and expression (~N(0,0.8))."""
    jaw = np.zeros(3, np.float32)
    jaw[0] = rng.uniform(0.0, 0.4)
    return PoseSample(
        body_pose=sample_body_pose(rng),
        left_hand_pose=sample_hand_pose(rng, "left"),
        right_hand_pose=sample_hand_pose(rng, "right"),
        jaw_pose=jaw,
        betas=np.clip(rng.normal(0.0, 1.0, num_betas), -2.5, 2.5).astype(np.float32),
        expression=np.clip(rng.normal(0.0, 0.8, num_expression), -2.0, 2.0).astype(np.float32),
    )


class MotionSequence:
    """Smooth motion through random key poses, one every `key_interval_s` seconds.

    Shape stays fixed; pose, jaw and expression ease between keys (smoothstep of the axis-angle
    components, which stays inside the joint limits since each key does). The root yaws slowly and
    walks back and forth on the floor plane (within 1.6 m of its start).
    """

    def __init__(self, rng: np.random.Generator, duration_s: float, key_interval_s: float = 1.2,
                 num_betas: int = 10, num_expression: int = 10):
        if duration_s <= 0:
            raise ValueError(f"MotionSequence: duration_s must be > 0, got {duration_s}")
        self.key_interval_s = key_interval_s
        num_keys = int(np.ceil(duration_s / key_interval_s)) + 2
        keys = [sample_pose(rng, num_betas, num_expression) for _ in range(num_keys)]
        self.betas = keys[0].betas
        self._keys = {name: np.stack([getattr(k, name) for k in keys]) for name in
                      ("body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "expression")}
        self.yaw0 = rng.uniform(-np.pi, np.pi)
        self.yaw_rate = rng.normal(0.0, 0.3)  # rad/s
        self.start_xy = rng.normal(0.0, 0.3, 2)
        self.sway_rate = rng.uniform(0.1, 0.4, 2)  # rad/s of the back-and-forth walk
        self.sway_phase = rng.uniform(0.0, 2.0 * np.pi, 2)

    def at(self, t: float) -> Dict[str, np.ndarray]:
        """The pose at time t (s): PoseSample fields plus 'yaw' (rad) and 'xy' (2,) metres."""
        k = t / self.key_interval_s
        i = int(np.clip(np.floor(k), 0, len(self._keys["body_pose"]) - 2))
        a = float(np.clip(k - i, 0.0, 1.0))
        a = a * a * (3.0 - 2.0 * a)
        out = {name: ((1.0 - a) * v[i] + a * v[i + 1]).astype(np.float32) for name, v in self._keys.items()}
        out["betas"] = self.betas
        out["yaw"] = np.float64(self.yaw0 + self.yaw_rate * t)
        out["xy"] = self.start_xy + 0.8 * (np.sin(self.sway_rate * t + self.sway_phase) - np.sin(self.sway_phase))
        return out
