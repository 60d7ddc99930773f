"""Metrics: Procrustes removes exactly a similarity transform; MPJPE is root-relative; regions."""

import math

import torch

from muc_ros.eval.metrics import mpjpe, pa_mpjpe, pa_mpvpe, procrustes_align
from muc_ros.geometry.rotations import axis_angle_to_matrix


def _similar(points, seed=0):
    g = torch.Generator().manual_seed(seed)
    rot = axis_angle_to_matrix(torch.randn(points.shape[0], 3, generator=g, dtype=points.dtype))
    scale = 0.5 + torch.rand(points.shape[0], 1, 1, generator=g, dtype=points.dtype)
    shift = torch.randn(points.shape[0], 1, 3, generator=g, dtype=points.dtype)
    return scale * points @ rot.transpose(1, 2) + shift


def test_procrustes_undoes_a_similarity_transform():
    pts = torch.randn(5, 40, 3, dtype=torch.float64)
    assert torch.allclose(procrustes_align(_similar(pts), pts), pts, atol=1e-9)
    mirrored = pts * torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)
    # a reflection is not a rotation: it must not be aligned away
    assert (procrustes_align(mirrored, pts) - pts).norm(dim=-1).mean() > 0.1


def test_joint_errors_in_millimetres():
    true = torch.randn(3, 55, 3)
    pred = true.clone()
    pred[:, 1:22] += torch.tensor([0.0, 0.01, 0.0])  # every body joint 1 cm off, pelvis exact
    assert torch.allclose(mpjpe(pred, true), torch.full((3,), 10.0 * 21 / 22), atol=1e-3)
    assert torch.allclose(mpjpe(true + 5.0, true), torch.zeros(3), atol=1e-3)  # root-relative
    assert torch.allclose(pa_mpjpe(_similar(true), true), torch.zeros(3), atol=1e-3)
    assert float(pa_mpjpe(pred, true).min()) > 0


def test_pa_mpvpe_aligns_each_region_alone():
    verts = torch.randn(2, 100, 3)
    region = torch.tensor([0] * 40 + [1] * 20 + [2] * 20 + [3] * 20)
    pred = verts.clone()
    angle = math.radians(30)
    rot = torch.tensor([[math.cos(angle), -math.sin(angle), 0.0], [math.sin(angle), math.cos(angle), 0.0], [0.0, 0.0, 1.0]])
    pred[:, 40:60] = verts[:, 40:60] @ rot.T + 1.0  # the left hand alone is rotated and moved
    out = pa_mpvpe(pred, verts, region)
    assert torch.allclose(out["hands"], torch.zeros(2), atol=1e-2)
    assert torch.allclose(out["face"], torch.zeros(2), atol=1e-2)
    assert float(out["all"].min()) > 1.0
