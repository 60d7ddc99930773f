"""geometry.rotations: one quaternion order (w, x, y, z), conversions that invert each other, numpy
variants equal to the torch functions; geometry.cameras: one look-at and its inverse."""

from __future__ import annotations

import math

import numpy as np
import torch

from muc_ros.geometry.cameras import MODEL_UP, inverse_pose, look_at
from muc_ros.geometry.rotations import (
    axis_angle_to_matrix,
    axis_angle_to_matrix_np,
    axis_angle_to_quaternion,
    matrix_to_axis_angle_np,
    matrix_to_quaternion,
    matrix_to_quaternion_np,
    quaternion_to_matrix,
    quaternion_to_matrix_np,
)


def _rotations(n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    axes = torch.nn.functional.normalize(torch.randn(n, 3, generator=g, dtype=torch.float64), dim=-1)
    return axes * torch.rand(n, 1, generator=g, dtype=torch.float64) * (math.pi - 1e-3)


def test_quaternions_are_scalar_first_and_match_the_matrices():
    aa = _rotations(200)
    q = axis_angle_to_quaternion(aa)
    assert torch.allclose(q[:, 0], torch.cos(aa.norm(dim=-1) / 2), atol=1e-12)  # w first
    m = axis_angle_to_matrix(aa)
    assert torch.allclose(quaternion_to_matrix(q), m, atol=1e-12)
    back = matrix_to_quaternion(m)
    assert bool((back[:, 0] >= 0).all()) and torch.allclose(back, q, atol=1e-9)
    # a quarter turn about z: (w, x, y, z) = (cos 45, 0, 0, sin 45)
    quarter = matrix_to_quaternion_np(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    assert np.allclose(quarter, [math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)])


def test_numpy_variants_run_the_torch_maths_in_float64():
    aa = _rotations(50, seed=1)
    m = axis_angle_to_matrix_np(aa.numpy().astype(np.float32))
    assert m.dtype == np.float64 and np.allclose(m, axis_angle_to_matrix(aa).numpy(), atol=1e-6)
    assert np.allclose(matrix_to_axis_angle_np(axis_angle_to_matrix(aa).numpy()), aa.numpy(), atol=1e-9)
    q = matrix_to_quaternion_np(m)
    assert np.allclose(quaternion_to_matrix_np(q), m, atol=1e-12)
    assert np.allclose(quaternion_to_matrix_np(-q * 3.0), m, atol=1e-12)  # any sign and norm


def test_look_at_points_the_optical_axis_at_the_target_with_image_down_along_minus_up():
    position, target = np.array([5.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0])
    pose = look_at(position, target)
    assert np.allclose(pose[:3, 2], [-1.0, 0.0, 0.0]) and np.allclose(pose[:3, 1], [0.0, 0.0, -1.0])
    assert np.allclose(inverse_pose(pose) @ pose, np.eye(4))
    # the same in the SMPL-X model frame (y up)
    pose = look_at(np.array([0.0, 0.0, 3.0]), np.zeros(3), up=MODEL_UP)
    assert np.allclose(pose[:3, 2], [0.0, 0.0, -1.0]) and np.allclose(pose[:3, 1], [0.0, -1.0, 0.0])
    assert np.isclose(np.linalg.det(pose[:3, :3]), 1.0)
