"""Forward kinematics of the 55 SMPL-X joints alone (no mesh): cheap enough for the training loop.

Given rest-pose joints J (B, 55, 3) (the body layer's skinned joints at zero pose and zero
translation, which depend on betas only) and a full pose, the posed joints are the translations of
G_j = G_parent(j) [R_j | J_j - J_parent(j)], G_root = [R_root | J_root]; the same joints the body
layer's skinning produces.
"""

from __future__ import annotations

from typing import List

import torch

from muc_ros.body.skeleton import PARENTS, kinematic_levels
from muc_ros.geometry.rotations import axis_angle_to_matrix

_LEVELS: List[List[int]] = kinematic_levels(PARENTS)


def forward_kinematics(rest_joints: torch.Tensor, full_pose: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
    """Posed joints (B, 55, 3) metres.

    rest_joints (B, 55, 3) metres; full_pose (B, 55, 3) axis-angle radians in SMPL-X joint order;
    transl (B, 3) metres.
    """
    if rest_joints.shape[1:] != (55, 3) or full_pose.shape != rest_joints.shape or transl.shape != rest_joints.shape[:1] + (3,):
        raise ValueError(f"forward_kinematics: got rest_joints {tuple(rest_joints.shape)}, full_pose "
                         f"{tuple(full_pose.shape)}, transl {tuple(transl.shape)}; expected (B,55,3), (B,55,3), (B,3)")
    rot = axis_angle_to_matrix(full_pose)  # (B, 55, 3, 3)
    parents = torch.tensor(PARENTS)
    offsets = rest_joints - torch.where(parents[None, :, None] >= 0, rest_joints[:, parents.clamp_min(0)], torch.zeros_like(rest_joints))
    global_rot = [None] * 55
    global_pos = [None] * 55
    for level in _LEVELS:
        idx = torch.tensor(level)
        if PARENTS[level[0]] < 0:
            g_rot, g_pos = rot[:, idx], rest_joints[:, idx]
        else:
            par = [PARENTS[j] for j in level]
            p_rot = torch.stack([global_rot[p] for p in par], 1)
            p_pos = torch.stack([global_pos[p] for p in par], 1)
            g_rot = p_rot @ rot[:, idx]
            g_pos = p_pos + (p_rot @ offsets[:, idx, :, None]).squeeze(-1)
        for k, j in enumerate(level):
            global_rot[j], global_pos[j] = g_rot[:, k], g_pos[:, k]
    return torch.stack(global_pos, 1) + transl[:, None]
