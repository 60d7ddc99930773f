"""JRN: weights over any number of views with a mask; one view exact; L_JRN's per-view target."""

import torch

from muc_ros.fusion.jrn import JointReweighting
from muc_ros.fusion.mixing import mix_rotations
from muc_ros.train.losses import jrn_loss, jrn_target

TASK, HAND = (31, 32), (2, 32)


def _inputs(b=3, v=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, v, *TASK, generator=g), torch.randn(b, v, *HAND, generator=g),
            torch.rand(b, v, 3, generator=g) * torch.tensor([0.2, 0.2, 40.0]) + torch.tensor([0.0, 0.0, 5.0]),
            torch.randn(b, v, 52, 3, generator=g) * 0.4)


def test_weights_normalised_over_valid_views_and_masked_views_ignored():
    torch.manual_seed(0)
    jrn = JointReweighting(TASK, HAND)
    task, hand, cam, pose = _inputs()
    mask = torch.tensor([[True, True, True, False], [True, False, True, True], [True, True, True, True]])
    out = jrn(task, hand, cam, pose, mask)
    assert out.weights.shape == (3, 4, 52) and out.pose.shape == (3, 52, 3)
    assert torch.allclose(out.weights.sum(1), torch.ones(3, 52), atol=1e-6)
    assert torch.all(out.weights[~mask] == 0)
    pose2 = pose.clone()
    pose2[0, 3] += 5.0  # a masked view's pose must not matter
    task2 = task.clone()
    task2[0, 3] += 5.0
    out2 = jrn(task2, hand, cam, pose2, mask)
    assert torch.allclose(out2.pose[0], out.pose[0])


def test_one_view_returns_that_view_exactly():
    torch.manual_seed(1)
    jrn = JointReweighting(TASK, HAND)
    task, hand, cam, pose = _inputs(b=2, v=3)
    mask = torch.tensor([[False, False, True], [True, False, False]])
    for mixing in ("axis_angle", "so3"):
        out = jrn(task, hand, cam, pose, mask, mixing)
        assert torch.equal(out.pose[0], pose[0, 2]) and torch.equal(out.pose[1], pose[1, 0])
    single = jrn(task[:, :1], hand[:, :1], cam[:, :1], pose[:, :1], torch.ones(2, 1, dtype=torch.bool))
    assert torch.equal(single.pose, pose[:, 0])


def test_fusion_does_not_depend_on_view_order():
    torch.manual_seed(2)
    jrn = JointReweighting(TASK, HAND)
    task, hand, cam, pose = _inputs(b=2, v=4)
    mask = torch.ones(2, 4, dtype=torch.bool)
    perm = torch.tensor([2, 0, 3, 1])
    a = jrn(task, hand, cam, pose, mask).pose
    b = jrn(task[:, perm], hand[:, perm], cam[:, perm], pose[:, perm], mask).pose
    assert torch.allclose(a, b, atol=1e-6)


def test_scores_depend_on_tokens():
    torch.manual_seed(3)
    jrn = JointReweighting(TASK, HAND)
    task, hand, cam, pose = _inputs(b=1, v=3)
    mask = torch.ones(1, 3, dtype=torch.bool)
    w1 = jrn(task, hand, cam, pose, mask).weights
    task[0, 0, 7:] += 1.0
    w2 = jrn(task, hand, cam, pose, mask).weights
    assert not torch.allclose(w1, w2)


def _joints_with_depths(depth):
    """(B, V, 55, 3) joints whose body joints 1..21 have the given depths (B, V, 21)."""
    b, v, _ = depth.shape
    j = torch.zeros(b, v, 55, 3)
    j[..., 1:22, 2] = depth
    return j


def test_jrn_target_is_per_sample_per_view_and_not_one_hot_with_an_outlier():
    g = torch.Generator().manual_seed(4)
    depth = 3.0 + torch.rand(2, 4, 21, generator=g)
    depth[1] += 2.0  # sample 1 is 2 m farther: must not change its own target
    depth_far = depth.clone()
    depth_far[0, 2, 5] = 1e6  # one absurd joint depth in one view of sample 0
    mask = torch.ones(2, 4, dtype=torch.bool)
    t = jrn_target(_joints_with_depths(depth_far), mask)
    assert torch.allclose(t.sum(1), torch.ones(2, 21), atol=1e-6)
    # other samples unaffected by the outlier; shifting a sample's depths changes nothing
    base = jrn_target(_joints_with_depths(depth), mask)
    assert torch.allclose(t[1], base[1], atol=1e-6)
    shifted = depth.clone()
    shifted[1] -= 2.0
    assert torch.allclose(jrn_target(_joints_with_depths(shifted), mask)[1], base[1], atol=1e-5)
    # the outlier's view squashes its own normalised depths, yet no joint's target becomes one-hot
    assert float(t.max()) < 0.75
    masked = torch.tensor([[True, True, False, True], [True, True, True, True]])
    tm = jrn_target(_joints_with_depths(depth_far), masked)
    assert torch.all(tm[0, 2] == 0) and torch.allclose(tm.sum(1), torch.ones(2, 21), atol=1e-6)


def test_jrn_loss_is_zero_at_the_target_and_positive_elsewhere():
    g = torch.Generator().manual_seed(5)
    joints = _joints_with_depths(3.0 + torch.rand(2, 3, 21, generator=g))
    mask = torch.ones(2, 3, dtype=torch.bool)
    target = jrn_target(joints, mask)
    weights = torch.cat([target, torch.full((2, 3, 31), 1 / 3)], -1)
    assert float(jrn_loss(weights, joints, mask)) < 1e-6
    assert float(jrn_loss(torch.full((2, 3, 52), 1 / 3), joints, mask)) > 1e-4


def test_consensus_jrn_keeps_the_mask_one_view_and_order_properties():
    torch.manual_seed(9)
    jrn = JointReweighting(TASK, HAND, consensus=True)
    task, hand, cam, pose = _inputs(b=2, v=5)
    mask = torch.tensor([[True, True, True, True, False], [True, False, False, False, False]])
    out = jrn(task, hand, cam, pose, mask)
    assert torch.allclose(out.weights.sum(1), torch.ones(2, 52), atol=1e-6) and torch.all(out.weights[~mask] == 0)
    assert torch.equal(out.pose[1], pose[1, 0])  # one view: exactly that view
    pose2, task2 = pose.clone(), task.clone()
    pose2[0, 4] += 3.0  # a masked view's pose and tokens must not matter, consensus included
    task2[0, 4] += 3.0
    assert torch.allclose(jrn(task2, hand, cam, pose2, mask).pose[0], out.pose[0], atol=1e-5)
    perm = torch.tensor([3, 1, 0, 2, 4])
    permuted = jrn(task[:, perm], hand[:, perm], cam[:, perm], pose[:, perm], mask[:, perm])
    assert torch.allclose(permuted.pose[0], out.pose[0], atol=1e-4)


def test_consensus_jrn_mirrors_a_flipped_view_back_and_drops_an_outlier():
    from muc_ros.fusion.symmetry import mirror_pose

    torch.manual_seed(10)
    jrn = JointReweighting(TASK, HAND, consensus=True)
    task, hand, cam, _ = _inputs(b=1, v=5)
    truth = torch.randn(1, 52, 3) * 0.4
    pose = truth[:, None].repeat(1, 5, 1, 1) + torch.randn(1, 5, 52, 3) * 0.03
    pose[0, 1] = mirror_pose(pose[0, 1])
    pose[0, 4] = torch.randn(52, 3) * 1.5
    with torch.no_grad():
        out = jrn(task, hand, cam, pose, torch.ones(1, 5, dtype=torch.bool))
    assert out.flipped.tolist() == [[False, True, False, False, False]]
    assert out.outlier.tolist() == [[False, False, False, False, True]]
    assert torch.all(out.weights[0, 4] == 0) and out.mask.tolist() == [[True, True, True, True, False]]
    from muc_ros.geometry.rotations import geodesic_angle

    assert float(geodesic_angle(out.pose, truth).mean()) < 0.1  # an untrained JRN still fuses the right views


def test_reweighting_pulls_weight_away_from_the_view_that_disagrees_and_keeps_one_view_exact():
    torch.manual_seed(11)
    jrn = JointReweighting(TASK, HAND, robust_iterations=3)
    truth = torch.randn(2, 1, 52, 3) * 0.3
    pose = truth.repeat(1, 3, 1, 1) + torch.randn(2, 3, 52, 3) * 0.02
    pose[:, 2] += 0.8  # one view off on every joint, same priors
    prior = torch.full((2, 3, 52), 1.0 / 3.0)
    weights, fused = jrn.reweight(pose, prior, mix_rotations(pose, prior), "axis_angle")
    assert torch.all(weights[:, 2] < 0.1) and torch.allclose(weights.sum(1), torch.ones(2, 52), atol=1e-5)
    from muc_ros.geometry.rotations import geodesic_angle

    assert float(geodesic_angle(fused, truth[:, 0]).mean()) < 0.1
    task, hand, cam, p = _inputs(b=1, v=3)
    one = jrn(task, hand, cam, p, torch.tensor([[False, True, False]]))
    assert torch.equal(one.pose[0], p[0, 1]) and torch.all(one.weights[0, [0, 2]] == 0)
