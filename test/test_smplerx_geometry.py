"""SMPLer-X tensor helpers against independent references (loops, Rodrigues, known peaks)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from muc_ros.encoder.smplerx.geometry import restore_box, roi_align, sample_joint_features, soft_argmax_2d, soft_argmax_3d
from muc_ros.geometry.rotations import matrix_to_axis_angle as rotmat_to_axis_angle
from muc_ros.geometry.rotations import rot6d_to_axis_angle
from muc_ros.geometry.rotations import rot6d_to_matrix as rot6d_to_rotmat


def rodrigues(aa: torch.Tensor) -> torch.Tensor:
    """(N, 3) axis-angle -> (N, 3, 3), the textbook formula in float64."""
    aa = aa.double()
    theta = aa.norm(dim=1, keepdim=True).clamp_min(1e-12)
    k = aa / theta
    kx = torch.zeros(aa.shape[0], 3, 3, dtype=torch.float64)
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx = kx - kx.transpose(1, 2)
    t = theta[:, :, None]
    return torch.eye(3, dtype=torch.float64) + torch.sin(t) * kx + (1 - torch.cos(t)) * kx @ kx


def test_rot6d_gives_rotations_whose_first_columns_follow_the_6d_layout():
    x = torch.randn(64, 6, generator=torch.Generator().manual_seed(0))
    r = rot6d_to_rotmat(x)
    eye = torch.eye(3).expand(64, 3, 3)
    assert torch.allclose(r.transpose(1, 2) @ r, eye, atol=1e-5)
    assert torch.allclose(torch.det(r), torch.ones(64), atol=1e-5)
    a1 = x.reshape(-1, 3, 2)[:, :, 0]  # interleaved layout: a1 = x[0::2]
    assert torch.allclose(r[:, :, 0], a1 / a1.norm(dim=1, keepdim=True), atol=1e-6)


@pytest.mark.parametrize("angle", [0.0, 1e-4, 0.5, 2.0, math.pi - 1e-3, math.pi])
def test_rotmat_to_axis_angle_inverts_rodrigues(angle):
    g = torch.Generator().manual_seed(1)
    axes = torch.nn.functional.normalize(torch.randn(32, 3, generator=g), dim=1)
    aa = axes * angle
    back = rotmat_to_axis_angle(rodrigues(aa).float())
    assert torch.allclose(rodrigues(back), rodrigues(aa), atol=2e-5)
    assert torch.all(back.norm(dim=1) <= math.pi + 1e-5)
    if 0 < angle < 3.0:
        assert torch.allclose(back, aa, atol=2e-5)


def test_rot6d_to_axis_angle_round_trip_through_matrix():
    x = torch.randn(100, 6, generator=torch.Generator().manual_seed(2))
    assert torch.allclose(rodrigues(rot6d_to_axis_angle(x)).float(), rot6d_to_rotmat(x), atol=3e-5)


def test_soft_argmax_finds_sharp_peaks():
    hm2 = torch.full((1, 2, 8, 6), -50.0)
    hm2[0, 0, 5, 1] = 50.0
    hm2[0, 1, 2, 4] = 50.0
    assert torch.allclose(soft_argmax_2d(hm2), torch.tensor([[[1.0, 5.0], [4.0, 2.0]]]), atol=1e-4)
    hm3 = torch.full((1, 1, 4, 8, 6), -50.0)
    hm3[0, 0, 3, 6, 2] = 50.0
    assert torch.allclose(soft_argmax_3d(hm3), torch.tensor([[[2.0, 6.0, 3.0]]]), atol=1e-4)
    flat = soft_argmax_2d(torch.zeros(1, 1, 5, 3))  # uniform -> centre
    assert torch.allclose(flat, torch.tensor([[[1.0, 2.0]]]))


def test_sample_joint_features_reads_cells_and_interpolates():
    feat = torch.arange(2 * 4 * 5, dtype=torch.float32).reshape(1, 2, 4, 5)
    pts = torch.tensor([[[0.0, 0.0], [4.0, 3.0], [1.5, 2.0]]])
    out = sample_joint_features(feat, pts)
    assert out.shape == (1, 3, 2)
    assert out[0, 0].tolist() == [0.0, 20.0]
    assert out[0, 1].tolist() == [19.0, 39.0]
    assert out[0, 2, 0].item() == pytest.approx((feat[0, 0, 2, 1] + feat[0, 0, 2, 2]).item() / 2)


def test_restore_box_makes_square_extended_boxes_in_pixels():
    # centre (6, 8) cells of a 16 x 12 grid over 256 x 192 pixels -> (96, 128) px; size 2 x 1 cells -> 32 x 16 px
    box = restore_box(torch.tensor([[6.0, 8.0]]), torch.tensor([[2.0, 1.0]]), 1.0, 2.0, (16, 12), (256, 192))
    assert torch.allclose(box, torch.tensor([[96 - 32.0, 128 - 32.0, 96 + 32.0, 128 + 32.0]]))


def roi_align_reference(feat: np.ndarray, box, out_hw) -> np.ndarray:
    """mmcv roi_align (avg, sampling_ratio 0, aligned False, spatial_scale 1) written as its C loops."""
    c, h, w = feat.shape
    oh, ow = out_hw
    x1, y1, x2, y2 = box
    rw, rh = max(x2 - x1, 1.0), max(y2 - y1, 1.0)
    bw, bh = rw / ow, rh / oh
    gw, gh = int(math.ceil(rw / ow)), int(math.ceil(rh / oh))

    def bilinear(y, x):
        if y < -1.0 or y > h or x < -1.0 or x > w:
            return np.zeros(c)
        y, x = max(y, 0.0), max(x, 0.0)
        yl, xl = int(y), int(x)
        if yl >= h - 1:
            yh = yl = h - 1
            y = float(yl)
        else:
            yh = yl + 1
        if xl >= w - 1:
            xh = xl = w - 1
            x = float(xl)
        else:
            xh = xl + 1
        ly, lx = y - yl, x - xl
        return ((1 - ly) * (1 - lx) * feat[:, yl, xl] + (1 - ly) * lx * feat[:, yl, xh]
                + ly * (1 - lx) * feat[:, yh, xl] + ly * lx * feat[:, yh, xh])

    out = np.zeros((c, oh, ow))
    for ph in range(oh):
        for pw in range(ow):
            acc = np.zeros(c)
            for iy in range(gh):
                yy = y1 + ph * bh + (iy + 0.5) * bh / gh
                for ix in range(gw):
                    xx = x1 + pw * bw + (ix + 0.5) * bw / gw
                    acc += bilinear(yy, xx)
            out[:, ph, pw] = acc / (gh * gw)
    return out


@pytest.mark.parametrize(
    "box",
    [(3.2, 5.1, 20.7, 30.3), (-4.0, -3.0, 10.0, 12.0), (40.0, 50.0, 60.0, 70.0), (10.0, 10.0, 10.2, 10.4), (0.0, 0.0, 47.0, 63.0)],
)
def test_roi_align_matches_mmcv_loops(box):
    g = torch.Generator().manual_seed(3)
    feat = torch.randn(1, 3, 64, 48, generator=g)
    got = roi_align(feat, torch.tensor([box]), (8, 8))[0].numpy()
    ref = roi_align_reference(feat[0].double().numpy(), box, (8, 8))
    np.testing.assert_allclose(got, ref, atol=1e-5)


def test_roi_align_boxes_of_a_batch_are_independent():
    g = torch.Generator().manual_seed(4)
    feat = torch.randn(2, 2, 16, 12, generator=g)
    boxes = torch.tensor([[1.0, 1.0, 9.0, 13.0], [0.5, 2.0, 3.0, 4.0]])
    both = roi_align(feat, boxes, (4, 4))
    for i in range(2):
        assert torch.allclose(both[i], roi_align(feat[i : i + 1], boxes[i : i + 1], (4, 4))[0], atol=1e-6)
