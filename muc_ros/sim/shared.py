"""The error every view of a moment shares: a bias that depends on the pose, the shape, the face.

Single-view encoders are trained on the same data with the same priors, so where one misreads a
pose, another camera's copy misreads it too; no weighting across views removes that part. Here it is
a fixed smooth random function of the true parameters (the "encoder's prior", seeded by
SHARED_BIAS_SEED), the same for every camera:

    pose:       shrink toward the rest pose by shared_shrink, then R(b(theta)),
                b(theta) = shared_pose_sigma * tanh(A theta + c)   (52 x 3 axis-angle, radians)
    betas:      + shared_shape_sigma * tanh(A_b betas + c_b)
    expression: + shared_expression_sigma * tanh(A_e expression + c_e)

theta is the (52, 3) fused pose flattened; A (156, 156), A_b, A_e and c are fixed Gaussian
matrices. Smooth in the pose, so a moving person's shared error drifts slowly, as real ones do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muc_ros.sim.noise import NoiseModel

SHARED_BIAS_SEED = 20250302
_GAIN = 3.0  # pose: tanh argument ~ _GAIN x the rotation (radians), nonlinear at typical poses


@dataclass
class SharedBias:
    """pose (52, 3) axis-angle bias (radians), pose_scale: the shared shrink factor (1 - shared_shrink),
    betas (NB,) and expression (NE,) offsets."""

    pose: np.ndarray
    pose_scale: float
    betas: np.ndarray
    expression: np.ndarray


class SharedPrior:
    """The fixed random functions of the module docstring (same for every run)."""

    def __init__(self, num_betas: int, num_expression: int, seed: int = SHARED_BIAS_SEED):
        rng = np.random.default_rng(seed)
        n = 52 * 3
        self.a_pose = rng.normal(0.0, _GAIN / np.sqrt(n), (n, n))
        self.c_pose = rng.normal(0.0, 0.5, n)
        self.a_betas = rng.normal(0.0, 1.0 / np.sqrt(num_betas), (num_betas, num_betas))
        self.c_betas = rng.normal(0.0, 0.5, num_betas)
        self.a_expression = rng.normal(0.0, 1.0 / np.sqrt(num_expression), (num_expression, num_expression))
        self.c_expression = rng.normal(0.0, 0.5, num_expression)

    def bias(self, pose: np.ndarray, betas: np.ndarray, expression: np.ndarray, model: NoiseModel) -> SharedBias:
        """The shared bias for true pose (52, 3) rad, betas (NB,) and expression (NE,)."""
        b_pose = np.tanh(self.a_pose @ np.asarray(pose, np.float64).reshape(-1) + self.c_pose).reshape(52, 3)
        return SharedBias(
            pose=b_pose * model.shared_pose_sigma()[:, None],
            pose_scale=1.0 - model.shared_shrink,
            betas=model.shared_shape_sigma * np.tanh(self.a_betas @ np.asarray(betas, np.float64) + self.c_betas),
            expression=model.shared_expression_sigma * np.tanh(self.a_expression @ np.asarray(expression, np.float64)
                                                               + self.c_expression),
        )
