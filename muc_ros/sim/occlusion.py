"""Geometric self-occlusion of joints, from a capsule model of the posed body.

The body is approximated by capsules on the skeleton's bones (torso, limbs, palms) and a sphere for
the head. A joint is occluded from a camera when the ray from the optical centre to the joint
passes through a capsule the joint does not belong to, in front of the joint. The occlusion
amount is 1 when the ray passes within half a radius of the capsule's axis, falling linearly to 0
at the surface; the largest amount over all capsules is kept. Everything is vectorised over
cameras, joints and capsules.
"""

from __future__ import annotations

from typing import List, Tuple

import numpy as np

from muc_ros.body.skeleton import JOINT_NAMES

_J = {name: i for i, name in enumerate(JOINT_NAMES)}

# (joint a, joint b, radius in metres). A sphere is a capsule with a == b.
_CAPSULES: List[Tuple[str, str, float]] = [
    ("pelvis", "spine1", 0.14), ("spine1", "spine2", 0.14), ("spine2", "spine3", 0.14),
    ("spine3", "neck", 0.11), ("neck", "head", 0.06), ("head", "head", 0.11),
    ("pelvis", "left_hip", 0.10), ("pelvis", "right_hip", 0.10),
    ("left_hip", "left_knee", 0.075), ("right_hip", "right_knee", 0.075),
    ("left_knee", "left_ankle", 0.055), ("right_knee", "right_ankle", 0.055),
    ("left_ankle", "left_foot", 0.045), ("right_ankle", "right_foot", 0.045),
    ("spine3", "left_collar", 0.07), ("spine3", "right_collar", 0.07),
    ("left_collar", "left_shoulder", 0.06), ("right_collar", "right_shoulder", 0.06),
    ("left_shoulder", "left_elbow", 0.05), ("right_shoulder", "right_elbow", 0.05),
    ("left_elbow", "left_wrist", 0.04), ("right_elbow", "right_wrist", 0.04),
    ("left_wrist", "left_middle1", 0.035), ("right_wrist", "right_middle1", 0.035),
]
CAPSULE_A = np.array([_J[a] for a, _, _ in _CAPSULES])
CAPSULE_B = np.array([_J[b] for _, b, _ in _CAPSULES])
CAPSULE_RADIUS = np.array([r for _, _, r in _CAPSULES])


def _hand_of(joint: int) -> int:
    """0 left, 1 right, -1 not a hand joint (wrists count as hand)."""
    if joint == _J["left_wrist"] or 25 <= joint < 40:
        return 0
    if joint == _J["right_wrist"] or 40 <= joint < 55:
        return 1
    return -1


def _own_capsules(num_joints: int) -> np.ndarray:
    """(J, K) bool: capsule k belongs to joint j (joint is an endpoint, or a hand joint on its palm)."""
    own = (CAPSULE_A[None, :] == np.arange(num_joints)[:, None]) | (CAPSULE_B[None, :] == np.arange(num_joints)[:, None])
    palms = {0: _CAPSULES.index(("left_wrist", "left_middle1", 0.035)),
             1: _CAPSULES.index(("right_wrist", "right_middle1", 0.035))}
    head = _CAPSULES.index(("head", "head", 0.11))
    for j in range(num_joints):
        side = _hand_of(j)
        if side >= 0:
            own[j, palms[side]] = True
        if JOINT_NAMES[j] in ("jaw", "left_eye_smplhf", "right_eye_smplhf"):
            own[j, head] = True
    return own


_OWN = _own_capsules(len(JOINT_NAMES))


def _segment_distance(p0, p1, q0, q1):
    """Closest distance between segments p0-p1 and q0-q1 (broadcast over leading dims), and the
    parameter s in [0, 1] of the closest point on p."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = (d1 * d1).sum(-1)
    e = (d2 * d2).sum(-1)
    f = (d2 * r).sum(-1)
    c = (d1 * r).sum(-1)
    b = (d1 * d2).sum(-1)
    denom = a * e - b * b
    e_safe = np.maximum(e, 1e-12)
    s = np.where(denom > 1e-12, np.clip((b * f - c * e) / np.maximum(denom, 1e-12), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_safe
    t_clipped = np.clip(t, 0.0, 1.0)
    s = np.where(t != t_clipped, np.clip((b * t_clipped - c) / np.maximum(a, 1e-12), 0.0, 1.0), s)
    point_q = e <= 1e-12  # q is a point (a sphere's centre)
    s = np.where(point_q, np.clip(-c / np.maximum(a, 1e-12), 0.0, 1.0), s)
    t = np.where(point_q, 0.0, t_clipped)
    closest = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return np.linalg.norm(closest, axis=-1), s


def joint_occlusion(joints_world: np.ndarray, camera_centers: np.ndarray) -> np.ndarray:
    """Self-occlusion of every joint from every camera.

    joints_world (55, 3) metres; camera_centers (C, 3) metres. Returns (C, 55) in [0, 1].
    """
    joints = np.asarray(joints_world, np.float64)
    centers = np.asarray(camera_centers, np.float64)
    # ray from the camera to just in front of the joint (stop a capsule radius short of it)
    ray = joints[None, :, :] - centers[:, None, :]  # (C, J, 3)
    length = np.linalg.norm(ray, axis=-1, keepdims=True)
    direction = ray / np.maximum(length, 1e-9)
    stop = length[..., None] - CAPSULE_RADIUS[None, None, :, None] - 0.03  # (C, J, K, 1)
    p0 = centers[:, None, None, :]
    p1 = p0 + direction[:, :, None, :] * np.maximum(stop, 0.0)
    q0 = joints[CAPSULE_A][None, None]
    q1 = joints[CAPSULE_B][None, None]
    dist, _ = _segment_distance(p0, p1, q0, q1)  # (C, J, K)
    amount = np.clip((CAPSULE_RADIUS - dist) / (0.5 * CAPSULE_RADIUS), 0.0, 1.0)
    amount = np.where(_OWN[None], 0.0, amount)
    return amount.max(-1)
