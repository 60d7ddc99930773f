"""Rotation mixing across views: axis-angle mean, SO(3) chordal mean, masks, one view exact."""

import math

import pytest
import torch

from muc_ros.fusion.mixing import mix_rotations, mix_vectors, normalise_scores
from muc_ros.geometry.rotations import (
    axis_angle_to_matrix,
    axis_angle_to_quaternion,
    geodesic_angle,
    matrix_to_axis_angle,
    quaternion_to_axis_angle,
)


def test_rotation_round_trips():
    g = torch.Generator().manual_seed(0)
    aa = torch.randn(200, 3, generator=g, dtype=torch.float64)
    aa = aa / aa.norm(dim=-1, keepdim=True) * torch.rand(200, 1, generator=g, dtype=torch.float64) * (math.pi - 1e-3)
    assert torch.allclose(matrix_to_axis_angle(axis_angle_to_matrix(aa)), aa, atol=1e-9)
    assert torch.allclose(quaternion_to_axis_angle(axis_angle_to_quaternion(aa)), aa, atol=1e-9)
    m = axis_angle_to_matrix(aa)
    assert torch.allclose(m @ m.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand_as(m), atol=1e-12)


def test_normalise_scores_masks_and_sums_to_one():
    scores = torch.randn(3, 4, 52)
    mask = torch.tensor([[True, True, False, True], [True, False, False, False], [True, True, True, True]])
    w = normalise_scores(scores, mask)
    assert torch.allclose(w.sum(1), torch.ones(3, 52))
    assert torch.all(w[~mask] == 0)
    assert torch.all(w[1, 0] == 1.0)


@pytest.mark.parametrize("mode", ["axis_angle", "so3"])
def test_one_view_is_returned_exactly(mode):
    rot = torch.randn(2, 3, 52, 3)
    mask = torch.tensor([[False, True, False], [True, False, False]])
    w = normalise_scores(torch.randn(2, 3, 52), mask)
    out = mix_rotations(rot, w, mode)
    assert torch.equal(out[0], rot[0, 1]) and torch.equal(out[1], rot[1, 0])


@pytest.mark.parametrize("mode", ["axis_angle", "so3"])
def test_same_axis_rotations_mix_to_the_weighted_angle(mode):
    axis = torch.tensor([0.0, 0.6, 0.8])
    rot = torch.stack([0.2 * axis, 1.0 * axis])[None, :, None, :]  # (1, 2, 1, 3)
    w = torch.tensor([[[0.25], [0.75]]])
    out = mix_rotations(rot, w, mode)[0, 0]
    # the chordal L2 mean is close to, not equal to, the geodesic (weighted-angle) mean
    assert torch.allclose(out, 0.8 * axis, atol=1e-4 if mode == "axis_angle" else 1e-2)
    assert torch.allclose(torch.cross(out, axis, dim=0), torch.zeros(3), atol=1e-6)


def test_so3_mean_handles_the_pi_wrap_where_axis_angle_fails():
    axis = torch.tensor([1.0, 0.0, 0.0])
    # 170 deg and -170 deg about x are 20 deg apart; their mean is the 180 deg rotation
    a, b = math.radians(170) * axis, -math.radians(170) * axis
    rot = torch.stack([a, b])[None, :, None, :]
    w = torch.full((1, 2, 1), 0.5)
    so3 = mix_rotations(rot, w, "so3")[0, 0]
    naive = mix_rotations(rot, w, "axis_angle")[0, 0]
    target = math.pi * axis
    assert float(geodesic_angle(so3, target)) < 1e-3
    assert float(geodesic_angle(naive, target)) > 3.0  # the naive mean is the identity, 180 deg off


def test_mix_vectors_is_a_convex_combination():
    vals = torch.randn(5, 3, 10)
    w = normalise_scores(torch.randn(5, 3, 10), torch.ones(5, 3, dtype=torch.bool))
    out = mix_vectors(vals, w)
    assert torch.all(out <= vals.max(1).values + 1e-6) and torch.all(out >= vals.min(1).values - 1e-6)


def test_bad_shapes_raise_value_error():
    with pytest.raises(ValueError, match="expected"):
        mix_rotations(torch.zeros(1, 2, 3), torch.zeros(1, 2))
    with pytest.raises(ValueError, match="unknown mixing"):
        mix_rotations(torch.zeros(1, 2, 1, 3), torch.full((1, 2, 1), 0.5), "euler")
