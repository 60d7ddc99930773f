"""Left/right mirroring of fused poses (52 joints, FusedBody.joint_weights order).

The body's mirror plane is x = 0 of the model frame (x is the subject's left). Mirroring a body
maps each joint's local rotation R to S R S with S = diag(-1, 1, 1), i.e. axis-angle (x, y, z) ->
(x, -y, -z), and swaps every left joint with its right partner. mirror_pose(pose) is the pose of
the mirror-image body: what a single-view estimator produces when it reads a person as facing the
other way (the body reflected in depth). mirror_pose(pose, limbs_only=True) mirrors and swaps only
the paired limb and hand joints and leaves spine, neck, head and jaw as they are: a left/right
limb swap with a correctly read torso. Both are their own inverse.
"""

from __future__ import annotations

import torch

from muc_ros.body.skeleton import JOINT_NAMES
from muc_ros.fusion.data import FUSED_JOINTS


def _partner(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


_NAMES = [JOINT_NAMES[j] for j in FUSED_JOINTS]
MIRROR_INDEX = [_NAMES.index(_partner(n)) for n in _NAMES]  # fused index of each joint's partner
LIMB_JOINTS = [k for k, p in enumerate(MIRROR_INDEX) if p != k]  # fused joints that have a partner
_SIGN = torch.tensor([1.0, -1.0, -1.0])


def mirror_pose(pose: torch.Tensor, limbs_only: bool = False) -> torch.Tensor:
    """(..., 52, 3) axis-angle, radians -> the mirrored pose, same shape (module docstring)."""
    if pose.shape[-2:] != (len(FUSED_JOINTS), 3):
        raise ValueError(f"mirror_pose: got {tuple(pose.shape)}, expected (..., {len(FUSED_JOINTS)}, 3)")
    mirrored = pose[..., MIRROR_INDEX, :] * _SIGN.to(pose)
    if not limbs_only:
        return mirrored
    out = pose.clone()
    out[..., LIMB_JOINTS, :] = mirrored[..., LIMB_JOINTS, :]
    return out
