"""Agreement between views: flips (mirror image, limb swap) undone, outliers masked, JRN cues."""

import math

import torch

from muc_ros.fusion.consensus import NUM_CUES, analyse_views
from muc_ros.fusion.symmetry import mirror_pose
from muc_ros.geometry.rotations import axis_angle_to_matrix, geodesic_angle


def _random_pose(b, g, scale=0.4):
    return torch.randn(b, 52, 3, generator=g) * scale


def _views(truth, v, g, sigma=0.05):
    """(B, V, 52, 3): truth (B, 52, 3) seen by v views with small independent errors."""
    noise = torch.randn(truth.shape[0], v, 52, 3, generator=g) * sigma
    rot = axis_angle_to_matrix(truth[:, None]) @ axis_angle_to_matrix(noise)
    from muc_ros.geometry.rotations import matrix_to_axis_angle

    return matrix_to_axis_angle(rot)


def test_mirrored_pose_poses_the_mirror_image_body():
    """The embedded model is symmetric about x = 0: the mirrored pose gives the reflected joints."""
    from muc_ros.body import load_body_model
    from muc_ros.body.skeleton import JOINT_NAMES

    body = load_body_model()
    g = torch.Generator().manual_seed(1)
    pose = _random_pose(2, g, 0.3)

    def joints(p):
        return body(body_pose=p[:, :21].flatten(1), left_hand_pose=p[:, 21:36].flatten(1),
                    right_hand_pose=p[:, 36:51].flatten(1), jaw_pose=p[:, 51]).skinned_joints

    a, b = joints(pose), joints(mirror_pose(pose))
    swap = [JOINT_NAMES.index(n.replace("left", "#").replace("right", "left").replace("#", "right")) for n in JOINT_NAMES]
    reflected = b[:, swap] * torch.tensor([-1.0, 1.0, 1.0])
    assert float((reflected - a).norm(dim=-1).max()) < 2e-3  # metres


def test_a_view_with_its_limbs_swapped_is_swapped_back():
    g = torch.Generator().manual_seed(11)
    truth = _random_pose(3, g)
    views = _views(truth, 4, g)
    views[:, 0] = mirror_pose(views[:, 0], limbs_only=True)
    out = analyse_views(views, torch.ones(3, 4, dtype=torch.bool))
    assert out.flipped[:, 0].all() and not out.flipped[:, 1:].any()
    assert float(geodesic_angle(out.pose[:, 0], truth).mean()) < 0.15


def test_a_flipped_view_is_mirrored_back_and_nothing_else_changes():
    g = torch.Generator().manual_seed(4)
    truth = _random_pose(3, g)
    views = _views(truth, 4, g)
    views[:, 2] = mirror_pose(views[:, 2])
    out = analyse_views(views, torch.ones(3, 4, dtype=torch.bool))
    assert out.flipped[:, 2].all() and not out.flipped[:, [0, 1, 3]].any()
    assert not out.outlier.any() and out.mask.all()
    assert torch.equal(out.pose[:, [0, 1, 3]], views[:, [0, 1, 3]])
    assert float(geodesic_angle(out.pose[:, 2], truth).mean()) < 0.15
    assert out.cues.shape == (3, 4, 52, NUM_CUES) and torch.all(out.cues[:, 2, :, 6] == 1)


def test_a_view_whose_every_joint_disagrees_is_an_outlier_a_noisy_one_is_not():
    g = torch.Generator().manual_seed(5)
    truth = _random_pose(2, g)
    views = _views(truth, 4, g)
    views[:, 1] = _views(truth, 1, g, sigma=0.25)[:, 0]  # a poor view, not a wrong one
    views[:, 3] = _random_pose(2, g, 1.5)  # another person / a wrong fit
    out = analyse_views(views, torch.ones(2, 4, dtype=torch.bool))
    assert out.outlier[:, 3].all() and not out.outlier[:, :3].any()
    assert torch.equal(out.mask, ~out.outlier)
    assert torch.all(out.disagreement[:, 3, :21] > out.disagreement[:, 0, :21])


def test_with_one_or_two_views_nothing_is_flipped_or_masked_and_the_cues_say_so():
    g = torch.Generator().manual_seed(6)
    truth = _random_pose(2, g)
    views = _views(truth, 3, g)
    views[:, 1] = _random_pose(2, g, 1.5)
    for mask in (torch.tensor([[True, True, False], [True, False, False]]),):
        out = analyse_views(views, mask)
        assert not out.flipped.any() and not out.outlier.any()
        assert torch.equal(out.mask, mask) and torch.all(out.cues == 0)
        assert torch.equal(out.pose, views)


def test_never_more_outliers_than_a_minority():
    g = torch.Generator().manual_seed(7)
    views = _random_pose(1, g, 1.5)[:, None].repeat(1, 4, 1, 1) + torch.randn(1, 4, 52, 3, generator=g) * 1.5
    out = analyse_views(views, torch.ones(1, 4, dtype=torch.bool))  # four views that all disagree
    assert int(out.outlier.sum()) <= 1 and int(out.mask.sum()) >= 3


def test_cues_of_a_view_do_not_depend_on_masked_views_or_order():
    g = torch.Generator().manual_seed(8)
    truth = _random_pose(1, g)
    views = _views(truth, 5, g, sigma=0.1)
    mask = torch.tensor([[True, True, True, True, False]])
    a = analyse_views(views, mask)
    views2 = views.clone()
    views2[0, 4] = _random_pose(1, g, 2.0)[0]
    b = analyse_views(views2, mask)
    assert torch.allclose(a.cues, b.cues, atol=1e-5)
    perm = torch.tensor([3, 0, 2, 1, 4])
    c = analyse_views(views[:, perm], mask)
    assert torch.allclose(c.disagreement, a.disagreement[:, perm], atol=1e-3)
    assert torch.allclose(c.cues, a.cues[:, perm], atol=2e-2)  # log(d + 0.02) magnifies rounding near d = 0
    assert math.isfinite(float(a.cues.sum()))


