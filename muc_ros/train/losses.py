"""Training losses of the fusion (MUC): L_smplx, L_joint2D, L_JRN, L_surface.

All take FusionTensors-style tensors (see data.py for keys and shapes) and return scalars.
"""

from __future__ import annotations

from typing import Dict

import torch

from muc_ros.train.kinematics import forward_kinematics

_TARGET_FLOOR = 0.05  # keeps a joint that is the farthest in every view from a 0/0 target
BODY_JOINTS_IN_55 = slice(1, 22)


def full_pose(global_orient: torch.Tensor, pose52: torch.Tensor) -> torch.Tensor:
    """(N, 55, 3) SMPL-X full pose from global_orient (N, 3) and fused-order pose (N, 52, 3); eyes at rest."""
    eyes = torch.zeros(pose52.shape[0], 2, 3, dtype=pose52.dtype)
    return torch.cat([global_orient[:, None], pose52[:, :21], pose52[:, 51:52], eyes, pose52[:, 21:51]], 1)


def smplx_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L1 between parameter tensors of the same shape (axis-angle radians or coefficients)."""
    return (pred - target).abs().mean()


def joint2d_loss(pose: torch.Tensor, data: Dict[str, torch.Tensor]) -> torch.Tensor:
    """2D reprojection error of the joints posed with the fused articulation, in metres at the body's depth.

    pose (B, 52, 3) rad. In each valid view c the fused articulation is posed with the true root
    (gt_global_orient, gt_transl) and the true shape (rest_joints), projected (x/z, y/z) and
    compared with the true joints' projection, scaled by the true pelvis depth.
    """
    mask = data["mask"]
    b, v = mask.shape
    go = data["gt_global_orient"][mask]  # (M, 3)
    tr = data["gt_transl"][mask]
    rest = data["rest_joints"][:, None].expand(-1, v, -1, -1)[mask]
    fused = pose[:, None].expand(-1, v, -1, -1)[mask]
    joints = forward_kinematics(rest, full_pose(go, fused), tr)  # (M, 55, 3)
    truth = data["gt_joints"][mask]
    z = truth[..., 2:3].clamp_min(0.1)
    proj_pred = joints[..., :2] / joints[..., 2:3].clamp_min(0.1)
    proj_true = truth[..., :2] / z
    return ((proj_pred - proj_true).abs() * z[:, :1]).sum(-1).mean()


def jrn_target(gt_joints: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Depth target of L_JRN: (B, V, 21) over views, summing to 1 over valid views per joint.

    Per sample and per view the 21 body joints' depths are shifted by their own minimum and scaled
    to [0, 1] (the reference code's single global minimum over the batch is a bug: one far joint
    squashes every other depth to ~0); nearer joints get 1 - d, and each joint's values are
    normalised over the valid views.
    """
    depth = gt_joints[..., BODY_JOINTS_IN_55, 2]  # (B, V, 21)
    lo = depth.min(-1, keepdim=True).values
    hi = depth.max(-1, keepdim=True).values
    near = 1.0 - (depth - lo) / (hi - lo).clamp_min(1e-6) + _TARGET_FLOOR
    near = near * mask[..., None]
    return near / near.sum(1, keepdim=True).clamp_min(1e-12)


def jrn_loss(weights: torch.Tensor, gt_joints: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """KL(target || weights) over views for the 21 body joints, averaged over joints and samples.

    weights (B, V, 52) normalised over views (the first 21 are the body joints)."""
    target = jrn_target(gt_joints, mask)
    w = weights[..., :21].clamp_min(1e-8)
    kl = torch.where(target > 0, target * (torch.log(target.clamp_min(1e-12)) - torch.log(w)), torch.zeros_like(target))
    return kl.sum(1).mean()


def surface_loss(fused_maps: torch.Tensor, true_maps: torch.Tensor) -> torch.Tensor:
    """L1 between the fused body's UV normal maps and the true body's, (B, C, S, S) each."""
    return (fused_maps - true_maps).abs().mean()
