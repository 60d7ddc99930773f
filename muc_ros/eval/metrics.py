"""Error metrics of human mesh recovery, batched, in millimetres.

MPJPE: mean joint distance after aligning the pelvis (root-relative). PA-MPJPE / PA-MPVPE: mean
distance after Procrustes alignment (rotation, translation and scale, Umeyama 1991) of each
sample's point set to the truth. Hands and face are aligned on their own vertices, as in the
SMPLer-X / AGORA protocol. Body geodesic error: mean angle (degrees) between the estimated and true
local rotations of the 21 body joints, which no alignment touches.
"""

from __future__ import annotations

from typing import Dict

import torch

from muc_ros.body.skeleton import NUM_BODY_JOINTS, REGION_FACE, REGION_LEFT_HAND, REGION_RIGHT_HAND
from muc_ros.geometry.rotations import geodesic_angle

BODY_JOINTS = slice(0, 22)  # pelvis + 21 body joints of the 55 skinned joints


def procrustes_align(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """pred (B, N, 3) aligned to target (B, N, 3) by the best similarity transform (least squares)."""
    mu_p, mu_t = pred.mean(1, keepdim=True), target.mean(1, keepdim=True)
    p, t = pred - mu_p, target - mu_t
    var_p = (p * p).sum((1, 2))
    cov = t.transpose(1, 2) @ p  # (B, 3, 3)
    u, s, vh = torch.linalg.svd(cov)
    d = torch.sign(torch.det(u @ vh))
    fix = torch.ones_like(s)
    fix[:, -1] = d
    rot = u @ torch.diag_embed(fix) @ vh
    scale = (s * fix).sum(1) / var_p.clamp_min(1e-12)
    return scale[:, None, None] * p @ rot.transpose(1, 2) + mu_t


def mean_distance_mm(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(B,) mean Euclidean distance in mm between (B, N, 3) point sets in metres."""
    return (pred - target).norm(dim=-1).mean(1) * 1000.0


def mpjpe(pred_joints: torch.Tensor, true_joints: torch.Tensor) -> torch.Tensor:
    """(B,) pelvis-aligned MPJPE (mm) over the 22 body joints of (B, 55, 3) skinned joints."""
    p = pred_joints[:, BODY_JOINTS] - pred_joints[:, :1]
    t = true_joints[:, BODY_JOINTS] - true_joints[:, :1]
    return mean_distance_mm(p, t)


def pa_mpjpe(pred_joints: torch.Tensor, true_joints: torch.Tensor) -> torch.Tensor:
    """(B,) PA-MPJPE (mm) over the 22 body joints."""
    t = true_joints[:, BODY_JOINTS]
    return mean_distance_mm(procrustes_align(pred_joints[:, BODY_JOINTS], t), t)


def pa_mpvpe(pred_vertices: torch.Tensor, true_vertices: torch.Tensor, region: torch.Tensor) -> Dict[str, torch.Tensor]:
    """(B,) PA-MPVPE (mm) for 'all' vertices, 'hands' (each hand aligned alone, then averaged) and 'face'.

    pred_vertices, true_vertices (B, V, 3) metres; region (V,) long REGION_* labels.
    """
    out = {"all": mean_distance_mm(procrustes_align(pred_vertices, true_vertices), true_vertices)}
    hands = []
    for label in (REGION_LEFT_HAND, REGION_RIGHT_HAND):
        idx = (region == label).nonzero().squeeze(1)
        t = true_vertices[:, idx]
        hands.append(mean_distance_mm(procrustes_align(pred_vertices[:, idx], t), t))
    out["hands"] = 0.5 * (hands[0] + hands[1])
    idx = (region == REGION_FACE).nonzero().squeeze(1)
    t = true_vertices[:, idx]
    out["face"] = mean_distance_mm(procrustes_align(pred_vertices[:, idx], t), t)
    return out


def body_geodesic_deg(pose: torch.Tensor, true_pose: torch.Tensor) -> torch.Tensor:
    """(B,) mean geodesic error (degrees) of the 21 body joints; pose, true_pose (B, >=21, 3) local
    axis-angle, body joints first (FusedBody order or SMPL-X body_pose)."""
    angle = geodesic_angle(pose[:, :NUM_BODY_JOINTS].double(), true_pose[:, :NUM_BODY_JOINTS].double())
    return torch.rad2deg(angle).mean(1).to(pose.dtype)
