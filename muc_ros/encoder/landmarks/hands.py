"""MediaPipe's 21 hand landmarks on the SMPL-X hand, and the batched fit of the hand pose to them.

MediaPipe hand landmarks: 0 wrist; then 4 per finger, thumb (1 CMC, 2 MCP, 3 IP, 4 tip), index
(5 MCP, 6 PIP, 7 DIP, 8 tip), middle (9-12), ring (13-16), pinky (17-20). On SMPL-X (127-joint set,
smplx-library order) the wrist is joint 20 (left) / 21 (right), the first three landmarks of a
finger are its joints <finger>1..3 and the fourth is the fingertip vertex joint (66-70 left,
71-75 right, in thumb, index, middle, ring, pinky order). MediaPipe Holistic's "left hand" is the
person's left hand (it crops around the pose's left wrist; checked on rendered images in
test_landmarks_images.py: each hand's wrist lands on the pose's wrist of the same side), as in the
pose topology. A hand fitted as the wrong side leaves a large residual (test_landmarks_hands.py).

The fit is scale-free: each of the 20 bones (a landmark minus its parent landmark) should point
the same way in the fitted hand as in the observation, so image-normalised MediaPipe coordinates
(x, y in pixels, z on the scale of x) work without knowing the hand's size or distance. Unknowns
per hand: the hand's orientation in the camera axes (3) and the 15 finger joints' local rotations
(45, the body layer's hand_pose convention: relative to the flat hand). Residuals:

    bones   (v_i / |o_i| - u_i)                      (20 x 3)  v_i = Q_a(i) o_i, u_i observed unit direction
    prior   (direction noise / sigma_jc) * log(R_j)_c (45)      curl soft, spread and twist stiff
    limits  4 x hinge outside hand_pose_limits()      (45)      stiff: noisy short bones bend backwards

o_i is the rest bone, Q_a(i) the global rotation of the joint the bone hangs from, so
d v_i / d d_j = -[v_i]x Q_j for every joint j from the wrist down to a(i). A finger bone's twist
about itself is not observable from directions; the prior keeps it near zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Tuple

import numpy as np
import torch

from muc_ros.encoder.landmarks.solver import kabsch_rotation, levenberg_marquardt, set_diagonal_blocks
from muc_ros.geometry.rotations import axis_angle_to_matrix, inverse_right_jacobian, rotation_log, swing

NUM_HAND_LANDMARKS = 21
NUM_FINGER_JOINTS = 15
HAND_SIDES = ("left", "right")
LIMIT_WEIGHT = 4.0  # bone-direction units per radian outside the limits
MEDIAPIPE_FINGERS = ("thumb", "index", "middle", "ring", "pinky")  # 4 landmarks each, after the wrist
SMPLX_FINGERS = ("index", "middle", "pinky", "ring", "thumb")  # hand_pose order, 3 joints each
_WRIST = {"left": 20, "right": 21}
_FIRST_FINGER_JOINT = {"left": 25, "right": 40}
_FIRST_TIP = {"left": 66, "right": 71}  # thumb, index, middle, ring, pinky
_TIP_ORDER = ("thumb", "index", "middle", "ring", "pinky")


def _hand_tables() -> Tuple[np.ndarray, np.ndarray]:
    """(parent landmark (21,), hand joint each bone hangs from (21,)), -1 for the wrist.

    Hand joints: 0 = wrist, 1 + 3 f + k = SMPL-X finger f (SMPLX_FINGERS), segment k.
    """
    parent = np.full(NUM_HAND_LANDMARKS, -1)
    hangs_from = np.full(NUM_HAND_LANDMARKS, -1)
    for f, finger in enumerate(MEDIAPIPE_FINGERS):
        base = 1 + 3 * SMPLX_FINGERS.index(finger)
        for k in range(4):
            i = 1 + 4 * f + k
            parent[i] = 0 if k == 0 else i - 1
            hangs_from[i] = 0 if k == 0 else base + k - 1
    return parent, hangs_from


PARENT_LANDMARK, BONE_JOINT = _hand_tables()
#: (16,) parent of each hand joint (-1 for the wrist)
HAND_JOINT_PARENTS = np.array([-1] + [0 if k == 0 else 1 + 3 * f + k - 1 for f in range(5) for k in range(3)])
_BONES = np.arange(1, NUM_HAND_LANDMARKS)  # every landmark but the wrist ends one bone
_PALM_BONES = np.array([1 + 4 * f for f in range(5)])  # wrist -> thumb CMC and the four knuckles


def smplx_points_of_hand(side: str) -> np.ndarray:
    """(21,) index in the smplx 127-joint set of each MediaPipe hand landmark of the `side` hand."""
    out = np.empty(NUM_HAND_LANDMARKS, np.int64)
    out[0] = _WRIST[side]
    for f, finger in enumerate(MEDIAPIPE_FINGERS):
        for k in range(3):
            out[1 + 4 * f + k] = _FIRST_FINGER_JOINT[side] + 3 * SMPLX_FINGERS.index(finger) + k
        out[4 + 4 * f] = _FIRST_TIP[side] + _TIP_ORDER.index(finger)
    return out


def hand_pose_limits(side: str) -> Tuple[np.ndarray, np.ndarray]:
    """(lo, hi), each (45,) radians: soft box limits on hand_pose's axis-angle components.

    SMPL-X rest frame: the left hand's fingers point along +x with the palm down, so curling toward
    the palm is a negative rotation about z, spreading is about y, twist about x; the right hand
    is its mirror image (y and z components flip sign). The thumb gets a generous box.
    """
    per_segment = np.array([  # (segment, axis, lo/hi), left hand
        [(-0.3, 0.3), (-0.5, 0.5), (-1.8, 0.3)],
        [(-0.2, 0.2), (-0.2, 0.2), (-2.0, 0.2)],
        [(-0.2, 0.2), (-0.2, 0.2), (-1.6, 0.2)],
    ])
    limits = np.tile(per_segment[None], (5, 1, 1, 1))
    limits[SMPLX_FINGERS.index("thumb")] = np.array([(-1.0, 1.0)] * 3)[None]
    if side == "right":
        limits[..., 1:, :] = -limits[..., 1:, ::-1]
    limits = limits.reshape(NUM_FINGER_JOINTS * 3, 2).astype(np.float32)
    return limits[:, 0].copy(), limits[:, 1].copy()


def hand_pose_sigma(side: str) -> np.ndarray:
    """(45,) radians, the prior's spread of each hand_pose component (curl loose, twist stiff)."""
    sigma = np.tile(np.array([[0.15, 0.3, 1.0], [0.1, 0.1, 1.0], [0.1, 0.1, 1.0]])[None], (5, 1, 1))
    sigma[SMPLX_FINGERS.index("thumb")] = 0.5
    return sigma.reshape(-1).astype(np.float32)


@dataclass
class HandFit:
    """hand_pose (B, 45) axis-angle radians relative to the flat hand; residual_rad (B,) RMS angle
    between fitted and observed bones; local_rotations (B, 16, 3, 3) the fitted rotations (the first
    is the hand's rotation from the body model frame to the camera axes)."""

    hand_pose: torch.Tensor
    residual_rad: torch.Tensor
    local_rotations: torch.Tensor


class HandFitter:
    """Batched LM fit of SMPL-X hands, left and right mixed in one batch, to MediaPipe hand
    landmarks (module docstring).

    body_model: a muc_ros.body BodyModel (its rest pose, betas 0, gives the bones).
    direction_noise: the typical error of an observed bone direction (radians), which scales the prior.
    Every fit starts from its own landmarks (initial_rotations), never from the previous frame: that
    start is within a few degrees of the optimum, so `iterations` LM steps (2: on synthetic hands,
    perfect, 3 mm noisy or jittered by 1-2 px, a third changes nothing) finish it, where the
    previous frame's hand, several degrees off under 1-2 px of landmark jitter, led LM into poorer
    minima (higher residual, more hands rejected).
    """

    def __init__(self, body_model, iterations: int = 2, direction_noise: float = 0.1, initial_damping: float = 1e-3):
        self.iterations = iterations
        self.initial_damping = initial_damping
        with torch.no_grad():
            rest = body_model(betas=torch.zeros(1, body_model.num_betas, dtype=body_model.dtype)).joints[0]
        parents = torch.as_tensor(PARENT_LANDMARK[_BONES])
        points = torch.stack([rest[torch.as_tensor(smplx_points_of_hand(side))] for side in HAND_SIDES]).float()
        self._rest_bones = points[:, _BONES] - points[:, parents]  # (2, 20, 3) metres, left then right
        self._bone_length = self._rest_bones.norm(dim=-1)  # (2, 20)
        self._bone_joint = torch.as_tensor(BONE_JOINT[_BONES])
        chain = torch.zeros(len(_BONES), 16)
        for b, joint in enumerate(BONE_JOINT[_BONES].tolist()):
            while joint >= 0:
                chain[b, joint] = 1.0
                joint = int(HAND_JOINT_PARENTS[joint])
        self._chain = chain  # (20, 16): 1 where joint j's rotation turns bone b
        self._levels = [torch.arange(1, 16, 3), torch.arange(2, 16, 3), torch.arange(3, 16, 3)]
        #: per level, the bone hanging from each of its joints
        self._level_bones = [torch.as_tensor([int(np.flatnonzero(BONE_JOINT[_BONES] == j)[0]) for j in level.tolist()])
                             for level in self._levels]
        self._parents = torch.as_tensor(HAND_JOINT_PARENTS)
        self._prior = torch.stack([torch.as_tensor(direction_noise / hand_pose_sigma(side)) for side in HAND_SIDES])
        limits = [hand_pose_limits(side) for side in HAND_SIDES]
        self._lo = torch.stack([torch.as_tensor(lo) for lo, _ in limits])  # (2, 45)
        self._hi = torch.stack([torch.as_tensor(hi) for _, hi in limits])

    @staticmethod
    def observed_directions(landmarks: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """landmarks (B, 21, 3) camera axes (any common scale) -> unit bone directions (B, 20, 3) and
        weights (B, 20): 0 for bones shorter than 1e-6 of the hand's size (degenerate input)."""
        bones = landmarks[:, _BONES] - landmarks[:, torch.as_tensor(PARENT_LANDMARK[_BONES])]
        length = bones.norm(dim=-1)
        size = length.amax(1, keepdim=True).clamp_min(1e-9)
        ok = (length > 1e-6 * size).to(bones.dtype)
        return bones / length.clamp_min(1e-12)[..., None], ok

    @staticmethod
    def global_rotations(local: torch.Tensor) -> torch.Tensor:
        """(B, 16, 3, 3) local rotations (wrist = the hand's orientation) -> global rotations. Hand
        joint 1 + 3 f + k is segment k of finger f, so the five fingers chain down together."""
        segments = local[:, 1:].reshape(-1, 5, 3, 3, 3)  # (B, finger, segment, 3, 3)
        chain = [local[:, :1]]
        for k in range(3):
            chain.append(chain[-1] @ segments[:, :, k])
        return torch.cat([local[:, :1], torch.stack(chain[1:], 2).reshape(-1, 15, 3, 3)], 1)

    def initial_rotations(self, directions: torch.Tensor, weight: torch.Tensor, sides: torch.Tensor) -> torch.Tensor:
        """Cold start (B, 16, 3, 3): the palm's orientation by Kabsch on the five wrist bones, then each
        finger segment swung onto its observed direction, knuckle to tip (five fingers at a time)."""
        batch = directions.shape[0]
        rest_bones = self._rest_bones[sides]
        rest = rest_bones / self._bone_length[sides][..., None]
        palm = _PALM_BONES - 1
        w = weight[:, palm, None]
        local = torch.eye(3).expand(batch, 16, 3, 3).clone()
        local[:, 0] = kabsch_rotation((w * directions[:, palm]).transpose(1, 2) @ rest[:, palm])[0]
        for level, bones in zip(self._levels, self._level_bones):
            glob = self.global_rotations(local)
            current = (glob[:, level] @ rest_bones[:, bones, :, None])[..., 0]
            turn = swing(current, directions[:, bones])
            parent = glob[:, self._parents[level]]
            local[:, level] = parent.transpose(-1, -2) @ turn @ parent @ local[:, level]
        return local

    def _evaluate(self, local: torch.Tensor, directions: torch.Tensor, weight: torch.Tensor, sides: torch.Tensor,
                  jacobian: bool):
        """Residuals (B, 150), their Jacobian (B, 150, 48) or None, and the fitted unit bones (B, 20, 3)."""
        batch = local.shape[0]
        prior, lo, hi = self._prior[sides], self._lo[sides], self._hi[sides]
        glob = self.global_rotations(local)
        bone_rot = glob[:, self._bone_joint]  # (B, 20, 3, 3)
        fitted = (bone_rot @ self._rest_bones[sides][..., None])[..., 0] / self._bone_length[sides][..., None]
        bone_res = weight[..., None] * (fitted - directions)
        theta = rotation_log(local[:, 1:]).reshape(batch, 45)
        limits = torch.relu(theta - hi) - torch.relu(lo - theta)
        residuals = torch.cat([bone_res.reshape(batch, -1), prior * theta, LIMIT_WEIGHT * limits], 1)
        if not jacobian:
            return residuals, None, (fitted,)
        jac = torch.zeros(batch, residuals.shape[1], 48)
        # column k of -[v_i]x Q_j is Q_j e_k x v_i: (B, bone i, joint j, k, xyz), zero off the chain
        lever = (weight[..., None] * fitted)[:, :, None] * self._chain[None, :, :, None]  # (B, 20, 16, 3)
        d_bone = torch.linalg.cross(glob.transpose(-1, -2)[:, None], lever[..., None, :])  # (B, 20, 16, 3, 3)
        jac[:, :60] = d_bone.permute(0, 1, 4, 2, 3).reshape(batch, 60, 48)
        inv_jr = inverse_right_jacobian(theta.reshape(batch, 15, 3))  # (B, 15, 3, 3)
        set_diagonal_blocks(jac[:, 60:105, 3:], prior.reshape(batch, 15, 3, 1) * inv_jr)
        active = ((theta > hi) | (theta < lo)).to(theta.dtype)
        set_diagonal_blocks(jac[:, 105:, 3:], (LIMIT_WEIGHT * active).reshape(batch, 15, 3, 1) * inv_jr)
        return residuals, jac, (fitted,)

    @staticmethod
    def _apply(state, step: torch.Tensor):
        (local,) = state
        return (local @ axis_angle_to_matrix(step.reshape(-1, 16, 3)),)

    def fit(self, landmarks: torch.Tensor, sides: Sequence[str]) -> HandFit:
        """landmarks (B, 21, 3) MediaPipe hand landmarks in the camera axes (x right, y down, z
        forward; pixels or any scale), sides: B of "left" / "right"."""
        if landmarks.dim() != 3 or landmarks.shape[1:] != (NUM_HAND_LANDMARKS, 3) or len(sides) != landmarks.shape[0]:
            raise ValueError(f"HandFitter.fit: landmarks of shape {tuple(landmarks.shape)} for {len(sides)} sides, "
                             f"expected (B, 21, 3) and B sides")
        unknown = set(sides) - set(HAND_SIDES)
        if unknown:
            raise ValueError(f"HandFitter.fit: sides {sorted(unknown)}, expected {HAND_SIDES}")
        side_ids = torch.as_tensor([HAND_SIDES.index(s) for s in sides], dtype=torch.long)
        directions, weight = self.observed_directions(landmarks.to(torch.float32))
        (local,), _, (fitted,) = levenberg_marquardt(
            [self.initial_rotations(directions, weight, side_ids)],
            lambda s, jacobian: self._evaluate(s[0], directions, weight, side_ids, jacobian), self._apply,
            self.iterations, self.initial_damping)
        cos = (fitted * directions).sum(-1).clamp(-1.0, 1.0)
        angle = torch.acos(cos) * weight
        residual = (angle.pow(2).sum(1) / weight.sum(1).clamp_min(1.0)).sqrt()
        return HandFit(hand_pose=rotation_log(local[:, 1:]).reshape(-1, 45), residual_rad=residual,
                       local_rotations=local)
