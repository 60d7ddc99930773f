"""MediaPipe's face mesh on the SMPL-X face landmarks, and the batched fit of jaw pose and expression.

SMPL-X's 51 face landmarks (joints 76-126 of the 127-joint set) are the iBUG-68 points 17-67:
brows (10), nose bridge (4) and nostrils (5), eyes (12), outer (12) and inner (8) lips.
MEDIAPIPE_OF_SMPLX_FACE lists the MediaPipe face-mesh vertex (0..467) at each of them: the
widely used MediaPipe-to-68 table, checked point by point by drawing it on a portrait through
the installed face-mesh model (all 51 land on their feature, the subject's right side on the
image's left as in iBUG). Landmarks are on the person's own sides in both.

FaceRig reads the body model once: with the body at rest and betas 0, a face landmark l is a
barycentric mix of three vertices, each blended between the head (identity at rest) and the jaw
joint, so (exactly, without pose correctives)

    p_l(R, e) = a_l + A_l e + (R - I) (b_l + B_l e)

with R the jaw rotation and e the expression coefficients. The fit aligns the observed mesh points
to the rig by a weighted similarity transform (Umeyama: scale, rotation, translation; the face
mesh's coordinates are image-normalised, so its size and place do not matter) and then takes a
Gauss-Newton step on (jaw, expression) whose Jacobian has the similarity's own directions projected
out (Kaufman's variable projection: the alignment is re-solved after every step, so the step must
not spend itself on what the alignment absorbs), damped as in solver.py.
Residuals, metres on the neutral face:

    points      w_l (p_l - aligned observation_l)     (51 x 3)
    jaw prior   (noise / sigma_jaw_c) log(R)_c        (3)    opening free, sideways stiff
    jaw limits  hinge outside JAW_LIMITS              (3)
    expression  (noise / sigma_e) e                   (NE)

Which expression coefficients the landmarks can tell apart depends on the body model: a
blendshape that moves no landmark (the embedded model's cheek puff) stays at the prior (0), and
one that moves them like the jaw does (its "jaw drop") shares the mouth opening with the jaw pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
import torch

from muc_ros.encoder.landmarks.solver import EYE3, kabsch_rotation, levenberg_marquardt
from muc_ros.geometry.rotations import axis_angle_to_matrix, inverse_right_jacobian, rotation_log, skew

NUM_FACE_MESH = 468
FIRST_SMPLX_FACE_JOINT = 76
NUM_SMPLX_FACE = 51
#: MediaPipe face-mesh vertex of each SMPL-X face landmark (iBUG 17..67)
MEDIAPIPE_OF_SMPLX_FACE = np.array([
    71, 63, 105, 66, 107,                     # right brow, outer to inner (iBUG 17-21)
    336, 296, 334, 293, 301,                  # left brow, inner to outer (22-26)
    168, 197, 5, 4,                           # nose bridge, top to tip (27-30)
    75, 97, 2, 326, 305,                      # nostrils, right to left (31-35)
    33, 160, 158, 133, 153, 144,              # right eye from the outer corner (36-41)
    362, 385, 387, 263, 373, 380,             # left eye from the inner corner (42-47)
    61, 39, 37, 0, 267, 269, 291, 405, 314, 17, 84, 181,  # outer lips from the right corner (48-59)
    78, 82, 13, 312, 308, 317, 14, 87,        # inner lips from the right corner (60-67)
], dtype=np.int64)
#: (3, 2) radians: jaw_pose box, about x opens the mouth
JAW_LIMITS = np.array([(-0.1, 0.6), (-0.15, 0.15), (-0.15, 0.15)], np.float32)
JAW_SIGMA = np.array([0.3, 0.05, 0.05], np.float32)
EXPRESSION_SIGMA = 1.0


@dataclass
class FaceFit:
    """jaw_pose (B, 3) axis-angle radians; expression (B, NE); residual_m (B,) RMS distance of the
    fitted to the aligned observed landmarks, metres on the neutral face; head_rotation (B, 3, 3)
    the face's rotation from the body model frame to the camera axes; jaw_rotation (B, 3, 3) the
    warm start."""

    jaw_pose: torch.Tensor
    expression: torch.Tensor
    residual_m: torch.Tensor
    head_rotation: torch.Tensor
    jaw_rotation: torch.Tensor


class FaceRig:
    """The 51 face landmarks as a function of jaw rotation and expression (module docstring).

    Read from the body model's own output (so any SMPL-X file works): one batched call at rest with
    each expression unit vector and with the jaw turned 90 degrees about x, y and z; p(I, e_k) - p(I, 0)
    gives A, and (R - I)(b + B e_k) = p(R, e_k) - p(I, e_k) for the three turns gives b and B by
    least squares (exact for the linear blend skinning of the embedded model; a least-squares fit of
    SMPL-X's small jaw pose correctives). a, b: (51, 3) metres; A, B: (51, 3, NE) metres per unit.
    """

    def __init__(self, body_model):
        ne = int(body_model.num_expression)
        expressions = torch.cat([torch.zeros(1, ne), torch.eye(ne)])  # (1 + NE, NE)
        turns = torch.cat([torch.zeros(1, 3), 0.5 * np.pi * torch.eye(3)])  # (4, 3): none, x, y, z
        expr = expressions.repeat_interleave(len(turns), 0)
        jaw = turns.repeat(len(expressions), 1)
        with torch.no_grad():
            out = body_model(jaw_pose=jaw.to(body_model.dtype), expression=expr.to(body_model.dtype),
                             betas=torch.zeros(len(jaw), body_model.num_betas, dtype=body_model.dtype))
        faces = out.joints[:, FIRST_SMPLX_FACE_JOINT:FIRST_SMPLX_FACE_JOINT + NUM_SMPLX_FACE].to(torch.float64)
        faces = faces.reshape(1 + ne, len(turns), NUM_SMPLX_FACE, 3)
        rest = faces[:, 0]  # (1 + NE, 51, 3)
        lhs = (axis_angle_to_matrix(turns[1:]).to(torch.float64) - torch.eye(3, dtype=torch.float64)).reshape(9, 3)
        moved = (faces[:, 1:] - rest[:, None]).permute(0, 2, 1, 3).reshape(1 + ne, NUM_SMPLX_FACE, 9, 1)
        lever = (torch.linalg.pinv(lhs) @ moved)[..., 0]  # (1 + NE, 51, 3): b + B e_k
        self.a = rest[0].to(torch.float32)
        self.A = (rest[1:] - rest[:1]).permute(1, 2, 0).to(torch.float32).contiguous()
        self.b = lever[0].to(torch.float32)
        self.B = (lever[1:] - lever[:1]).permute(1, 2, 0).to(torch.float32).contiguous()
        self.num_expression = ne

    def points(self, jaw_rotation: torch.Tensor, expression: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """jaw_rotation (B, 3, 3), expression (B, NE) -> landmarks (B, 51, 3) metres (body model frame,
        body at rest) and the jaw lever b + B e (B, 51, 3)."""
        base = self.a + (expression @ self.A.reshape(-1, self.num_expression).T).reshape(-1, NUM_SMPLX_FACE, 3)
        lever = self.b + (expression @ self.B.reshape(-1, self.num_expression).T).reshape(-1, NUM_SMPLX_FACE, 3)
        moved = (jaw_rotation[:, None] @ lever[..., None])[..., 0] - lever
        return base + moved, lever


def similarity_align(source: torch.Tensor, target: torch.Tensor, weight: torch.Tensor
                     ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Weighted Umeyama: s, R, t with s R source + t ~ target. source, target (B, N, 3), weight (B, N).
    Returns scale (B,), rotation (B, 3, 3) (proper), translation (B, 3)."""
    w = weight[..., None] / weight.sum(1).clamp_min(1e-9)[:, None, None]
    mu_s, mu_t = (w * source).sum(1, keepdim=True), (w * target).sum(1, keepdim=True)
    xs, xt = source - mu_s, target - mu_t
    cov = (w * xt).transpose(1, 2) @ xs
    rot, sv, d = kabsch_rotation(cov)
    var = (w * xs * xs).sum((1, 2)).clamp_min(1e-18)
    scale = (sv * d).sum(-1) / var
    trans = mu_t[:, 0] - scale[:, None] * (rot @ mu_s.transpose(1, 2))[..., 0]
    return scale, rot, trans


class FaceFitter:
    """Batched fit of jaw pose and expression to MediaPipe face-mesh points (module docstring).

    landmark_noise_m: the typical error of an aligned observed landmark on the neutral face, which
    scales the priors. initial_damping: the solver's starting damping, whose unit floor (solver.py)
    must sit below this fit's normal equations: its residuals are metres on the neutral face, so their
    entries are ~1e-4 per expression unit squared and ~1e-1 per jaw radian squared, and at 1e-3 the
    floor held every step to a small fraction of the Gauss-Newton step (8 iterations to converge).
    At 1e-6 a cold fit of synthetic faces converges in 2 iterations and a warm one in 1; the
    defaults (3 and 2) keep one in hand for real face meshes.
    """

    def __init__(self, body_model, iterations: int = 3, warm_iterations: int = 2, landmark_noise_m: float = 0.004,
                 initial_damping: float = 1e-6):
        self.rig = FaceRig(body_model)
        self.iterations = iterations
        self.warm_iterations = warm_iterations
        self.initial_damping = initial_damping
        ne = self.rig.num_expression
        self._jaw_prior = torch.as_tensor(landmark_noise_m / JAW_SIGMA)
        self._expr_prior = landmark_noise_m / EXPRESSION_SIGMA
        self._lo, self._hi = torch.as_tensor(JAW_LIMITS[:, 0]), torch.as_tensor(JAW_LIMITS[:, 1])
        self._unknowns = 3 + ne

    def _align(self, state, observed: torch.Tensor, weight: torch.Tensor):
        jaw, expression = state
        points, lever = self.rig.points(jaw, expression)
        scale, rot, trans = similarity_align(observed, points, weight)
        aligned = scale[:, None, None] * (observed @ rot.transpose(1, 2)) + trans[:, None]
        return points, lever, aligned, rot

    def _evaluate(self, state, observed: torch.Tensor, weight: torch.Tensor, jacobian: bool):
        """Residuals (B, 159 + NE), their Jacobian (B, 159 + NE, 3 + NE) or None, and the alignment's
        rotation (B, 3, 3)."""
        jaw, expression = state
        batch, ne = expression.shape
        points, lever, aligned, rot = self._align(state, observed, weight)
        sw = weight.sqrt()[..., None]
        theta = rotation_log(jaw)
        limits = torch.relu(theta - self._hi) - torch.relu(self._lo - theta)
        residuals = torch.cat([(sw * (points - aligned)).reshape(batch, -1), self._jaw_prior * theta, limits,
                               self._expr_prior * expression], 1)
        if not jacobian:
            return residuals, None, (rot,)
        n = 3 * NUM_SMPLX_FACE
        jac = torch.zeros(batch, residuals.shape[1], self._unknowns)
        d_jaw = -(jaw[:, None] @ skew(lever))  # (B, 51, 3, 3)
        d_expr = self.rig.A + (jaw[:, None] - EYE3) @ self.rig.B  # (B, 51, 3, NE)
        jac[:, :n, :3] = (sw[..., None] * d_jaw).reshape(batch, n, 3)
        jac[:, :n, 3:] = (sw[..., None] * d_expr).reshape(batch, n, ne)
        basis = self._similarity_basis(aligned, sw)  # (B, n, 7) orthonormal
        jac[:, :n] = jac[:, :n] - basis @ (basis.transpose(1, 2) @ jac[:, :n])
        inv_jr = inverse_right_jacobian(theta)
        jac[:, n:n + 3, :3] = self._jaw_prior[:, None] * inv_jr
        active = ((theta > self._hi) | (theta < self._lo)).to(theta.dtype)
        jac[:, n + 3:n + 6, :3] = active[..., None] * inv_jr
        jac[:, n + 6:, 3:] = self._expr_prior * torch.eye(ne)
        return residuals, jac, (rot,)

    @staticmethod
    def _similarity_basis(aligned: torch.Tensor, sw: torch.Tensor) -> torch.Tensor:
        """(B, 3 x 51, 7) orthonormal basis of the weighted residual changes a similarity transform
        of the aligned points (B, 51, 3) makes: 3 shifts, 3 turns, 1 scaling. The alignment is
        re-solved every step, so the step must not spend itself on these (variable projection)."""
        centred = aligned - aligned.mean(1, keepdim=True)
        eye = EYE3.expand(aligned.shape[0], aligned.shape[1], 3, 3)
        turns = -skew(centred)  # column k: e_k x p
        dirs = torch.cat([eye, turns, centred[..., None]], -1) * sw[..., None]  # (B, 51, 3, 7)
        q, _ = torch.linalg.qr(dirs.reshape(aligned.shape[0], -1, 7))
        return q

    @staticmethod
    def _apply(state, step: torch.Tensor):
        jaw, expression = state
        return jaw @ axis_angle_to_matrix(step[:, :3]), expression + step[:, 3:]

    def fit(self, mesh_points: torch.Tensor, weight: Optional[torch.Tensor] = None,
            init: Optional[Tuple[torch.Tensor, torch.Tensor]] = None) -> FaceFit:
        """mesh_points (B, 51, 3): the face-mesh points at MEDIAPIPE_OF_SMPLX_FACE in the camera axes
        (x right, y down, z forward; pixels or any scale). weight (B, 51) per-point weights (None: 1).
        init: (jaw rotation (B, 3, 3), expression (B, NE)) warm start, or None to start neutral."""
        if mesh_points.dim() != 3 or mesh_points.shape[1:] != (NUM_SMPLX_FACE, 3):
            raise ValueError(f"FaceFitter.fit: mesh_points of shape {tuple(mesh_points.shape)}, expected (B, 51, 3)")
        observed = mesh_points.to(torch.float32)
        batch = observed.shape[0]
        weight = torch.ones(batch, NUM_SMPLX_FACE) if weight is None else weight.to(torch.float32)
        iterations = self.iterations if init is None else self.warm_iterations
        if init is None:
            init = (torch.eye(3).expand(batch, 3, 3).clone(), torch.zeros(batch, self.rig.num_expression))
        (jaw, expression), residuals, (rot,) = levenberg_marquardt(
            init, lambda s, jacobian: self._evaluate(s, observed, weight, jacobian), self._apply, iterations,
            self.initial_damping)
        point_res = residuals[:, :3 * NUM_SMPLX_FACE].reshape(batch, NUM_SMPLX_FACE, 3)
        point_res = point_res / weight.sqrt().clamp_min(1e-9)[..., None]
        rms = ((point_res.pow(2).sum(-1) * weight).sum(1) / weight.sum(1).clamp_min(1e-9)).sqrt()
        return FaceFit(jaw_pose=rotation_log(jaw), expression=expression, residual_m=rms,
                       head_rotation=rot.transpose(1, 2), jaw_rotation=jaw)
