"""Robust fusion without learning: chordal mean and L1 median on SO(3), leave-one-out consensus,
weighted medians, the baselines built on them, and left/right mirroring."""

import numpy as np
import pytest
import torch

from muc_ros.fusion.baselines import BASELINES, baseline_fusion, confidence_weights
from muc_ros.fusion.robust import chordal_mean, chordal_median, leave_one_out_consensus, weighted_median
from muc_ros.fusion.symmetry import LIMB_JOINTS, MIRROR_INDEX, mirror_pose
from muc_ros.geometry.rotations import (
    axis_angle_to_matrix,
    axis_angle_to_quaternion,
    geodesic_angle,
    quaternion_to_matrix,
    rotation_angle,
)


def _views(b=16, v=4, j=5, spread=0.05, seed=0):
    g = torch.Generator().manual_seed(seed)
    truth = torch.randn(b, 1, j, 3, generator=g, dtype=torch.float64) * 0.6
    aa = truth + torch.randn(b, v, j, 3, generator=g, dtype=torch.float64) * spread
    return truth[:, 0], aa


def _svd_mean(rotations, weights):
    m = (weights[..., None, None] * rotations).sum(1)
    u, _, vh = torch.linalg.svd(m)
    fix = torch.ones(m.shape[:-1], dtype=m.dtype)
    fix[..., -1] = torch.det(u @ vh)
    return (u * fix[..., None, :]) @ vh


def test_chordal_mean_is_the_projection_of_the_weighted_matrix_mean():
    _, aa = _views()
    rotations = axis_angle_to_matrix(aa)
    weights = torch.rand(aa.shape[:3], dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    weights = weights / weights.sum(1, keepdim=True)
    mean = chordal_mean(rotations, weights)
    assert torch.rad2deg(rotation_angle(mean, _svd_mean(rotations, weights))).max() < 1e-3
    assert torch.allclose(mean @ mean.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand_as(mean), atol=1e-9)


def test_the_median_resists_a_gross_view_the_mean_does_not():
    truth, aa = _views()
    aa[:, 0] = torch.randn(aa[:, 0].shape, generator=torch.Generator().manual_seed(2), dtype=torch.float64) * 2.0
    rotations, weights = axis_angle_to_matrix(aa), torch.ones(aa.shape[:3], dtype=torch.float64)
    true = axis_angle_to_matrix(truth)
    median = chordal_median(rotations, weights)
    mean_err = rotation_angle(chordal_mean(rotations, weights), true).mean()
    median_err = rotation_angle(median.rotation, true).mean()
    assert median_err < 0.4 * mean_err
    assert (median.weights[:, 0] < median.weights[:, 1:].min(1).values).float().mean() > 0.9  # the outlier counts least

    def cost(r):  # the chordal L1 cost it minimises: no worse than the mean's, near a long run's
        return (rotations - r[:, None]).flatten(-2).norm(dim=-1).sum(1)

    longer = chordal_median(rotations, weights, iterations=200).rotation
    assert bool((cost(median.rotation) <= cost(chordal_mean(rotations, weights)) + 1e-9).all())
    assert float(((cost(median.rotation) - cost(longer)) / cost(longer)).max()) < 5e-3  # 20 iterations: within 0.5 %


def test_one_and_two_views_and_masked_slots():
    truth, aa = _views(v=3)
    rotations = axis_angle_to_matrix(aa)
    one = torch.zeros(aa.shape[:3], dtype=torch.float64)
    one[:, 1] = 1.0
    assert torch.allclose(chordal_median(rotations, one).rotation, rotations[:, 1], atol=1e-9)
    two = one.clone()
    two[:, 2] = 1.0  # two views: the median is their mean
    assert torch.allclose(chordal_median(rotations, two).rotation, chordal_mean(rotations, two), atol=1e-6)
    scrambled = rotations.clone()
    scrambled[:, 0] = axis_angle_to_matrix(torch.full_like(aa[:, 0], 2.0))  # masked slot: any content
    assert torch.allclose(chordal_median(scrambled, two).rotation, chordal_median(rotations, two).rotation, atol=1e-9)
    with pytest.raises(ValueError, match=r"\(B, V, J, 3, 3\)"):
        chordal_mean(rotations[0], one[0])


def test_leave_one_out_consensus_names_the_view_that_disagrees():
    _, aa = _views(b=2, v=4, j=3)
    aa[0, 2] += 1.0  # view 2 of set 0 disagrees on every joint
    mask = torch.tensor([[True, True, True, True], [True, True, False, False]])
    c = leave_one_out_consensus(axis_angle_to_matrix(aa), mask)
    assert c.rotation.shape == (2, 4, 3, 3, 3) and c.distance.shape == (2, 4, 3)
    assert c.valid.tolist() == [[True] * 4, [True, True, False, False]]
    assert bool((c.distance[0, 2] > 0.5).all()) and float(c.distance[0, [0, 1, 3]].max()) < 0.3
    # two valid views: each one's consensus is the other view
    rot = axis_angle_to_matrix(aa)
    assert torch.allclose(c.rotation[1, 0], rot[1, 1], atol=1e-6)
    assert torch.allclose(c.distance[1, 0], rotation_angle(rot[1, 0], rot[1, 1]), atol=1e-6)
    assert float(c.distance[1, 2:].abs().max()) == 0.0  # masked: no distance, not valid
    alone = leave_one_out_consensus(rot[:1], torch.tensor([[True, False, False, False]]))
    assert not bool(alone.valid.any())


def test_quaternions_and_matrices_give_the_same_statistics():
    _, aa = _views(b=3, v=4, j=6)
    mask = torch.tensor([[True] * 4, [True, True, True, False], [True, False, True, False]])
    by_matrix = leave_one_out_consensus(axis_angle_to_matrix(aa), mask)
    by_quaternion = leave_one_out_consensus(axis_angle_to_quaternion(aa), mask)
    assert torch.allclose(by_matrix.distance, by_quaternion.distance, atol=1e-9)
    assert torch.allclose(by_matrix.rotation, by_quaternion.rotation, atol=1e-9)
    weights = mask[..., None].expand(-1, -1, 6).double()
    median = chordal_median(axis_angle_to_quaternion(aa), weights).rotation
    assert median.shape == (3, 6, 4)
    assert torch.allclose(quaternion_to_matrix(median), chordal_median(axis_angle_to_matrix(aa), weights).rotation,
                          atol=1e-9)


def test_weighted_median_matches_numpy():
    rng = np.random.default_rng(3)
    values = rng.normal(size=(5, 4, 6))
    for n in (1, 2, 3, 4):
        mask = np.arange(4) < n
        got = weighted_median(torch.as_tensor(values), torch.as_tensor(np.broadcast_to(mask[None, :, None], values.shape)
                                                                       .astype(float)))
        assert np.allclose(got.numpy(), np.median(values[:, :n], axis=1))
    weights = torch.tensor([[[1.0], [1.0], [5.0]]])  # a heavy view carries the median
    assert float(weighted_median(torch.tensor([[[0.0], [1.0], [9.0]]]), weights)) == 9.0


def _stacked(b=6, v=4, seed=4):
    g = torch.Generator().manual_seed(seed)
    return {"mask": torch.ones(b, v, dtype=torch.bool), "pose": torch.randn(b, v, 52, 3, generator=g) * 0.3,
            "betas": torch.randn(b, v, 10, generator=g), "expression": torch.randn(b, v, 10, generator=g),
            "confidence": torch.rand(b, v, 52, generator=g)}


def test_every_baseline_returns_a_single_view_exactly_and_weights_that_sum_to_one():
    data = _stacked()
    data["mask"][:, 1:] = False
    for name in BASELINES:
        fused = baseline_fusion(name, data)
        assert torch.equal(fused.pose, data["pose"][:, 0]), name
        assert torch.allclose(fused.betas, data["betas"][:, 0]), name
        assert torch.allclose(fused.joint_weights.sum(1), torch.ones(6, 52)), name
    with pytest.raises(ValueError, match="allowed"):
        baseline_fusion("mode", data)


def test_confidence_weights_follow_the_encoder_and_ignore_masked_views():
    data = _stacked()
    data["confidence"][:, 0] = 1.0
    data["confidence"][:, 1:] = 0.0  # the encoder trusts only view 0
    data["mask"][:, 3] = False
    w = confidence_weights(data["confidence"], data["mask"])
    assert float(w[:, 3].abs().max()) == 0.0 and float(w[:, 0].min()) > 0.99
    fused = baseline_fusion("confidence", data)
    assert float(geodesic_angle(fused.pose, data["pose"][:, 0]).max()) < 0.01
    plain = baseline_fusion("chordal_mean", data)
    assert float(geodesic_angle(plain.pose, data["pose"][:, 0]).mean()) > 0.05
    del data["confidence"]
    with pytest.raises(ValueError, match="confidence"):
        baseline_fusion("confidence_median", data)


def test_mirroring_swaps_partners_and_is_its_own_inverse():
    pose = torch.randn(3, 52, 3)
    assert torch.equal(mirror_pose(mirror_pose(pose)), pose)
    assert torch.equal(mirror_pose(mirror_pose(pose, limbs_only=True), limbs_only=True), pose)
    left_hip, right_hip, spine1 = 0, 1, 2
    assert MIRROR_INDEX[left_hip] == right_hip and spine1 not in LIMB_JOINTS
    m = mirror_pose(pose)
    assert torch.equal(m[:, left_hip], pose[:, right_hip] * torch.tensor([1.0, -1.0, -1.0]))
    assert torch.equal(mirror_pose(pose, limbs_only=True)[:, spine1], pose[:, spine1])
    assert torch.equal(m[:, spine1], pose[:, spine1] * torch.tensor([1.0, -1.0, -1.0]))
    # mirroring is the reflection S R S, S = diag(-1, 1, 1), joint by joint
    s = torch.diag(torch.tensor([-1.0, 1.0, 1.0]))
    assert torch.allclose(axis_angle_to_matrix(m[:, spine1]), s @ axis_angle_to_matrix(pose[:, spine1]) @ s, atol=1e-6)
    with pytest.raises(ValueError, match="52"):
        mirror_pose(pose[:, :21])
