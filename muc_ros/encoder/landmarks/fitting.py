"""Fit SMPL-X global orientation, body pose and translation to landmarks: batched Levenberg-Marquardt.

Per sample the unknowns are the 22 local rotations R_j (root = global orientation, then the 21 body
joints), an offset t (3) and a log scale log s for the world landmarks, and the camera translation
T (3): the skeleton's landmarks p_i plus t should match s times the observed world landmarks y_i
(s absorbs the size difference between the person and the neutral body, betas stay 0), and p_i + T
should project onto the observed pixels (normalised image coordinates r_i = K^-1 u_i). Residuals,
all in metres:

    world   sqrt(a_i) * (p_i + t - s * y_i)                        (33 x 3)
    image   sqrt(b_i) * z_ref * (q_xy / q_z - r_i),  q = p_i + T    (33 x 2)  z_ref = current T_z
    prior   (1 cm / sigma_j) * log(R_j)                             (63)      stiff spine, soft limbs
    limits  (1 m / rad) * hinge outside topology.body_pose_limits() (63)
    scale   (1 cm / sigma_s) * log s                                (1)

a_i = world_weight x w_i, b_i = image_weight x w_i x presence_i with w_i = fit weight x visibility.
MediaPipe's pixels are sharper than its metric depth, so the image term pins the limbs across the
view and the world term mostly decides depth. Each iteration linearises R_j exp(d_j) at d = 0,
whose Jacobian is closed-form (dp_i/dd_j = -[p_i - o_j]x G_j for every joint j on landmark i's
chain, o_j, G_j the joint's global position and rotation; the prior's is the inverse right
Jacobian of SO(3)). The batched Levenberg-Marquardt loop (solver.levenberg_marquardt) runs a fixed
number of iterations, so the fit costs the same every frame and is deterministic for the same input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Tuple

import torch

from muc_ros.encoder.landmarks.skeleton import LandmarkSkeleton
from muc_ros.encoder.landmarks.solver import kabsch_rotation, levenberg_marquardt, set_diagonal_blocks
from muc_ros.encoder.landmarks.topology import (
    LANDMARK_FIT_WEIGHT,
    LANDMARK_NAMES,
    NUM_FIT_JOINTS,
    NUM_LANDMARKS,
    TORSO_LANDMARKS,
    body_pose_limits,
)
from muc_ros.geometry.rotations import axis_angle_to_matrix, inverse_right_jacobian, rotation_log, swing

NUM_UNKNOWNS = 3 * NUM_FIT_JOINTS + 7  # rotation updates (66), offset (3), log scale (1), translation (3)
_OFFSET, _LOG_SCALE, _TRANSL = slice(66, 69), 69, slice(70, 73)
MIN_DEPTH_M = 0.2
_STIFF_JOINTS = (3, 6, 9, 12, 13, 14)  # spine, neck, collars: body joint numbers (1..21)
_EYE2 = torch.eye(2)
_STATE_FIELDS = ("local_rotations", "offset", "log_scale", "transl")
# Cold-start bone swings, applied group by group: (joint, landmark at the bone's start, at its end)
LIMB_INIT_GROUPS = tuple(
    tuple((joint, LANDMARK_NAMES.index(start), LANDMARK_NAMES.index(end)) for joint, start, end in group)
    for group in (
        ((1, "left_hip", "left_knee"), (2, "right_hip", "right_knee"),
         (16, "left_shoulder", "left_elbow"), (17, "right_shoulder", "right_elbow")),
        ((4, "left_knee", "left_ankle"), (5, "right_knee", "right_ankle"),
         (18, "left_elbow", "left_wrist"), (19, "right_elbow", "right_wrist")),
        ((7, "left_ankle", "left_foot_index"), (8, "right_ankle", "right_foot_index")),
    )
)


@dataclass
class FitState:
    """A batch's solution (or warm start): local_rotations (B, 22, 3, 3), offset (B, 3) metres,
    log_scale (B,), transl (B, 3) metres (camera translation, SMPL-X transl)."""

    local_rotations: torch.Tensor
    offset: torch.Tensor
    log_scale: torch.Tensor
    transl: torch.Tensor

    def fields(self) -> Tuple[torch.Tensor, ...]:
        """(local_rotations, offset, log_scale, transl), the solver's state."""
        return tuple(getattr(self, f) for f in _STATE_FIELDS)

    def select(self, index: int) -> "FitState":
        """One sample's state, kept batched: (1, ...)."""
        return FitState(*(getattr(self, f)[index : index + 1].clone() for f in _STATE_FIELDS))

    @staticmethod
    def cat(states: List["FitState"]) -> "FitState":
        return FitState(*(torch.cat([getattr(s, f) for s in states]) for f in _STATE_FIELDS))


@dataclass
class FitResult:
    """global_orient (B, 3) and body_pose (B, 63) axis-angle, radians, in the landmarks' frame;
    model_landmarks (B, 33, 3) and joints (B, 22, 3) metres, the fitted skeleton's landmarks and
    joints (body model frame, transl = 0); residual_m (B, 33) metres, distance between fitted and observed landmark (the
    observation rescaled to the body's size); scale (B,) observed size / body size;
    transl (B, 3) metres, SMPL-X transl in the camera frame; state: warm start for the next frame."""

    global_orient: torch.Tensor
    body_pose: torch.Tensor
    transl: torch.Tensor
    model_landmarks: torch.Tensor
    joints: torch.Tensor
    residual_m: torch.Tensor
    scale: torch.Tensor
    state: FitState


@dataclass
class FitTarget:
    """What one batch is fitted to.

    world: (B, 33, 3) metres, hip-centred world landmarks in the camera's axes (x right, y down,
    z forward); rays: (B, 33, 2) normalised image coordinates ((u - cx) / fx, (v - cy) / fy);
    world_sqrt_w, image_sqrt_w: (B, 33) square roots of the residual weights.
    """

    world: torch.Tensor
    rays: torch.Tensor
    world_sqrt_w: torch.Tensor
    image_sqrt_w: torch.Tensor


class PoseFitter:
    """Batched Levenberg-Marquardt fit of a LandmarkSkeleton to world and image landmarks."""

    def __init__(
        self,
        skeleton: LandmarkSkeleton,
        iterations: int = 6,
        warm_iterations: int = 3,
        world_weight: float = 1.0,
        image_weight: float = 1.0,
        prior_sigma_rad: float = 1.5,
        stiff_prior_sigma_rad: float = 0.5,
        scale_sigma: float = 0.15,
        initial_damping: float = 1e-3,
        min_visibility_weight: float = 0.1,
    ):
        self.skeleton = skeleton
        self.iterations = iterations
        self.warm_iterations = warm_iterations
        self.world_weight = world_weight
        self.image_weight = image_weight
        self.initial_damping = initial_damping
        self.min_visibility_weight = min_visibility_weight
        sigma = torch.full((21, 3), prior_sigma_rad)
        for joint in _STIFF_JOINTS:
            sigma[joint - 1] = stiff_prior_sigma_rad
        self._prior = (0.01 / sigma).reshape(-1)  # metres of landmark error per radian
        lo, hi = body_pose_limits()
        self._lo, self._hi = torch.as_tensor(lo), torch.as_tensor(hi)
        self._scale_weight = 0.01 / scale_sigma
        self._fit_weight = torch.as_tensor(LANDMARK_FIT_WEIGHT)
        #: LIMB_INIT_GROUPS as (joints, start landmarks, end landmarks) index tensors per group
        self._limb_groups = [tuple(torch.as_tensor(column) for column in zip(*group)) for group in LIMB_INIT_GROUPS]
        self._rest_points = skeleton.forward_kinematics(torch.eye(3).expand(1, NUM_FIT_JOINTS, 3, 3))[0]  # (1, 33, 3)

    def target(self, world: torch.Tensor, rays: torch.Tensor, visibility: torch.Tensor,
               presence: torch.Tensor) -> FitTarget:
        """FitTarget from world (B, 33, 3) m, rays (B, 33, 2), visibility and presence (B, 33) in [0, 1]."""
        floor = self.min_visibility_weight
        w = self._fit_weight * (floor + (1.0 - floor) * visibility.to(torch.float32).clamp(0.0, 1.0))
        return FitTarget(world=world.to(torch.float32), rays=rays.to(torch.float32),
                         world_sqrt_w=(self.world_weight * w).sqrt(),
                         image_sqrt_w=(self.image_weight * w * presence.to(torch.float32).clamp(0.0, 1.0)).sqrt())

    def initial_state(self, target: FitTarget) -> FitState:
        """Cold start: root rotation from the torso (weighted Kabsch), each limb bone swung onto its
        observed direction (hips and shoulders, then knees and elbows, then ankles), offset from the
        torso, translation from the pixels by linear least squares."""
        world, weight = target.world, target.world_sqrt_w**2
        batch = world.shape[0]
        local = torch.eye(3).expand(batch, NUM_FIT_JOINTS, 3, 3).clone()
        rest = self._rest_points.expand(batch, -1, -1)
        src, dst = rest[:, TORSO_LANDMARKS], world[:, TORSO_LANDMARKS]
        w = weight[:, TORSO_LANDMARKS, None]
        src_mean = (w * src).sum(1, keepdim=True) / w.sum(1, keepdim=True)
        dst_mean = (w * dst).sum(1, keepdim=True) / w.sum(1, keepdim=True)
        local[:, 0] = kabsch_rotation((w * (dst - dst_mean)).transpose(1, 2) @ (src - src_mean))[0]
        for joints, starts, ends in self._limb_groups:  # the bones of a group lie on different limbs
            posed, _, rotations = self.skeleton.forward_kinematics(local)
            turn = swing(posed[:, ends] - posed[:, starts], world[:, ends] - world[:, starts])  # (B, n, 3, 3)
            parent = rotations[:, self.skeleton.parents[joints]]
            local[:, joints] = parent.transpose(-1, -2) @ turn @ parent @ local[:, joints]
        posed, _, _ = self.skeleton.forward_kinematics(local)
        offset = (dst_mean - (w * posed[:, TORSO_LANDMARKS]).sum(1, keepdim=True) / w.sum(1, keepdim=True))[:, 0]
        return FitState(local, offset, torch.zeros(batch), self._linear_translation(posed, target))

    @staticmethod
    def _linear_translation(points: torch.Tensor, target: FitTarget) -> torch.Tensor:
        """(B, 3) T with (x_i + T_x) = r_x (z_i + T_z), (y_i + T_y) = r_y (z_i + T_z), weighted LS."""
        a, b = target.rays[..., 0], target.rays[..., 1]
        w = target.image_sqrt_w**2
        ones, zeros = torch.ones_like(a), torch.zeros_like(a)
        rows = torch.cat([torch.stack([ones, zeros, -a], -1), torch.stack([zeros, ones, -b], -1)], 1)  # (B, 66, 3)
        rhs = torch.cat([a * points[..., 2] - points[..., 0], b * points[..., 2] - points[..., 1]], 1)
        ww = torch.cat([w, w], 1)[..., None]
        normal = (rows * ww).transpose(1, 2) @ rows + 1e-6 * torch.eye(3)
        transl = torch.linalg.solve(normal, (rows * ww).transpose(1, 2) @ rhs[..., None])[..., 0]
        min_z = MIN_DEPTH_M - points[..., 2].min(1).values
        return torch.cat([transl[:, :2], torch.maximum(transl[:, 2], min_z)[:, None]], 1)

    def evaluate(self, state: FitState, target: FitTarget, jacobian: bool
                 ) -> Tuple[torch.Tensor, Optional[torch.Tensor], Tuple[torch.Tensor, torch.Tensor]]:
        """Residuals (B, 292), their Jacobian (B, 292, 73) or None, and the posed skeleton: landmarks
        (B, 33, 3) and joints (B, 22, 3)."""
        batch = target.world.shape[0]
        points, positions, rotations = self.skeleton.forward_kinematics(state.local_rotations)
        scale = torch.exp(state.log_scale)[:, None, None]
        world_res = target.world_sqrt_w[..., None] * (points + state.offset[:, None] - scale * target.world)
        q = points + state.transl[:, None]
        depth = q[..., 2:3].clamp_min(1e-3)
        z_ref = state.transl[:, 2:3].detach().clamp_min(0.5)[:, None]  # (B, 1, 1)
        image_scale = target.image_sqrt_w[..., None] * z_ref
        image_res = image_scale * (q[..., :2] / depth - target.rays)
        theta = rotation_log(state.local_rotations[:, 1:]).reshape(batch, 63)
        limits = torch.relu(theta - self._hi) - torch.relu(self._lo - theta)
        residuals = torch.cat([world_res.reshape(batch, -1), image_res.reshape(batch, -1), self._prior * theta, limits,
                               self._scale_weight * state.log_scale[:, None]], dim=1)
        if not jacobian:
            return residuals, None, (points, positions)
        n_world, n_image = 3 * NUM_LANDMARKS, 2 * NUM_LANDMARKS
        jac = torch.zeros(batch, residuals.shape[1], NUM_UNKNOWNS)
        lever = (points[:, :, None] - positions[:, None]) * self.skeleton.chain[None, :, :, None]  # (B, 33, 22, 3)
        # d_point[..., k, :] = dp_i / dd_jk = column k of -[lever]x G_j = G_j e_k x lever: (B, 33, 22, 3, 3)
        d_point = torch.linalg.cross(rotations.transpose(-1, -2)[:, None], lever[..., None, :])
        d_world = d_point * target.world_sqrt_w[:, :, None, None, None]
        jac[:, :n_world, :66] = d_world.permute(0, 1, 4, 2, 3).reshape(batch, n_world, -1)
        jac[:, :n_world, _OFFSET] = (target.world_sqrt_w[..., None, None] * torch.eye(3)).reshape(batch, n_world, 3)
        jac[:, :n_world, _LOG_SCALE] = -(target.world_sqrt_w[..., None] * scale * target.world).reshape(batch, n_world)
        inv_z = 1.0 / depth  # (B, 33, 1)
        d_proj = torch.cat([inv_z[..., None] * _EYE2, -(q[..., :2] * inv_z**2)[..., None]], -1)  # (B, 33, 2, 3)
        d_proj = d_proj * image_scale[..., None]
        d_image = d_point @ d_proj.transpose(-1, -2)[:, :, None]  # (B, 33, 22, 3, 2): joint, k, image axis
        rows = slice(n_world, n_world + n_image)
        jac[:, rows, :66] = d_image.permute(0, 1, 4, 2, 3).reshape(batch, n_image, -1)
        jac[:, rows, _TRANSL] = d_proj.reshape(batch, n_image, 3)
        inv_jr = inverse_right_jacobian(theta.reshape(batch, 21, 3))  # (B, 21, 3, 3)
        first = n_world + n_image
        set_diagonal_blocks(jac[:, first:first + 63, 3:66], self._prior.reshape(21, 3, 1) * inv_jr)
        active = ((theta > self._hi) | (theta < self._lo)).to(theta.dtype)
        set_diagonal_blocks(jac[:, first + 63:first + 126, 3:66], active.reshape(batch, 21, 3, 1) * inv_jr)
        jac[:, -1, _LOG_SCALE] = self._scale_weight
        return residuals, jac, (points, positions)

    @staticmethod
    def _apply(state: FitState, step: torch.Tensor) -> FitState:
        delta = axis_angle_to_matrix(step[:, :66].reshape(-1, NUM_FIT_JOINTS, 3))
        return FitState(state.local_rotations @ delta, state.offset + step[:, _OFFSET],
                        state.log_scale + step[:, _LOG_SCALE], state.transl + step[:, _TRANSL])

    def fit(self, target: FitTarget, init: Optional[FitState] = None, iterations: Optional[int] = None) -> FitResult:
        """Fit a batch; init: warm start (same batch) or None for a cold start; iterations: instead of
        the cold / warm count."""
        state = self.initial_state(target) if init is None else init
        if iterations is None:
            iterations = self.iterations if init is None else self.warm_iterations
        final, _, posed = levenberg_marquardt(
            state.fields(),
            lambda s, jacobian: self.evaluate(FitState(*s), target, jacobian),
            lambda s, step: self._apply(FitState(*s), step).fields(),
            iterations, self.initial_damping)
        state = FitState(*final)
        points, positions = posed
        scale = torch.exp(state.log_scale)
        residual_m = (points + state.offset[:, None] - scale[:, None, None] * target.world).norm(dim=-1)
        axis_angle = rotation_log(state.local_rotations)
        return FitResult(
            global_orient=axis_angle[:, 0],
            body_pose=axis_angle[:, 1:].reshape(-1, 63),
            transl=state.transl.clone(),
            model_landmarks=points,
            joints=positions,
            residual_m=residual_m,
            scale=scale,
            state=state,
        )
