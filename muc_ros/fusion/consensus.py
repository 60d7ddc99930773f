"""Agreement between views: left/right flips undone, outlier views masked, per-joint cues for the JRN.

A joint's rotation relative to its parent does not depend on the camera, so the views' estimates of
it can be compared without any calibration. For every view, the other valid views' chordal L1
median per joint (robust.leave_one_out_consensus) is the consensus it is measured against.
analyse_views works on fused-order poses (B, V, 52, 3) axis-angle (21 body joints, 15 left hand,
15 right hand, jaw) with a view mask (B, V):

1. Flips. Single-view estimators read a person as facing the other way (the mirror-image body:
   every joint mirrored, symmetry.mirror_pose) or swap the left and right limbs under a correctly
   read torso (mirror_pose(limbs_only=True)). Each view is compared with the consensus of the others
   as given and under both mirrorings; a mirroring that agrees clearly better (median angle over
   the body joints below FLIP_RATIO x the view's own and FLIP_MARGIN less) is undone before the
   view is weighted.
2. Disagreement: every joint's angle to the consensus of the others, on the corrected poses.
3. Outliers. A view with at least OUTLIER_FRACTION of its body joints beyond OUTLIER_ANGLE is left
   out (masked), as long as the views kept outnumber it: at most (n - 1) // 2 per set, worst first.
4. Cues for the JRN (consensus_cues), all 0 for a view without two other valid views.

Steps 1 and 3 need a consensus: at least MIN_VIEWS_FOR_CONSENSUS valid views (two others per view).
With one or two views nothing is flipped or masked and the cues say "no consensus", so the JRN
falls back to the tokens.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from muc_ros.fusion.robust import leave_one_out_consensus, quaternion_angle
from muc_ros.fusion.symmetry import mirror_pose
from muc_ros.geometry.rotations import axis_angle_to_quaternion

NUM_BODY = 21
NUM_FUSED = 52
MIN_VIEWS_FOR_CONSENSUS = 3
#: cues per view and joint (see consensus_cues)
NUM_CUES = 7
#: a view is flipped when its mirrored body disagrees with the others by less than this fraction of
#: its own disagreement (median over the body joints) ...
FLIP_RATIO = 0.7
#: ... and by at least this much less, radians (a near-symmetric pose is its own mirror image)
FLIP_MARGIN = 0.08
#: a view is an outlier when at least OUTLIER_FRACTION of its body joints are farther than
#: OUTLIER_ANGLE (radians, 40 degrees) from the consensus of the other views
OUTLIER_ANGLE = 0.7
OUTLIER_FRACTION = 0.9
#: the part of each fused joint: 0 body, 1 left hand, 2 right hand, 3 jaw
PART_OF_JOINT = [0] * NUM_BODY + [1] * 15 + [2] * 15 + [3]


@dataclass
class ViewAnalysis:
    """What agreement between the views says (B samples, V view slots).

    pose (B, V, 52, 3): the views' poses with flipped views mirrored back; flipped (B, V) bool;
    outlier (B, V) bool; mask (B, V) the input mask without the outliers; disagreement (B, V, 52)
    radians, each joint's angle to the consensus of the other views (0 without consensus);
    cues (B, V, 52, NUM_CUES) the JRN's inputs (consensus_cues)."""

    pose: torch.Tensor
    flipped: torch.Tensor
    outlier: torch.Tensor
    mask: torch.Tensor
    disagreement: torch.Tensor
    cues: torch.Tensor


def _part_mean(values: torch.Tensor) -> torch.Tensor:
    """(B, V, 52) -> (B, V, 52): each joint gets the mean of its part (body, left hand, right hand, jaw)."""
    part = torch.tensor(PART_OF_JOINT, device=values.device)
    sums = values.new_zeros(values.shape[:2] + (4,)).index_add_(2, part, values)
    counts = torch.bincount(part, minlength=4).to(values.dtype)
    return (sums / counts)[..., part]


def consensus_cues(disagreement: torch.Tensor, mask: torch.Tensor, flipped: torch.Tensor) -> torch.Tensor:
    """(B, V, 52, NUM_CUES) per view and joint, all 0 for a view without two other valid views:
    [0] the joint's angle d to the consensus of the others, radians; [1] log(d + 0.02);
    [2] log((d + 0.02) / (median of d over the valid views + 0.02)); [3] mean d of the joint's part
    (body, each hand, jaw); [4] mean d of the 21 body joints; [5] 1 (a consensus exists); [6] 1 if
    the view was mirrored back."""
    has = (mask & (mask.sum(1, keepdim=True) >= MIN_VIEWS_FOR_CONSENSUS)).to(disagreement.dtype)  # (B, V)
    d = disagreement * has[..., None]
    big = torch.where(has[..., None] > 0, d, torch.full_like(d, float("nan")))
    typical = big.nanmedian(1, keepdim=True).values.nan_to_num(0.0)  # (B, 1, 52)
    body = d[..., :NUM_BODY].mean(-1, keepdim=True).expand_as(d)
    cues = torch.stack([d, torch.log(d + 0.02), torch.log((d + 0.02) / (typical + 0.02)), _part_mean(d), body,
                        torch.ones_like(d), flipped.to(d.dtype)[..., None].expand_as(d)], -1)
    return cues * has[..., None, None]


def analyse_views(pose: torch.Tensor, mask: torch.Tensor) -> ViewAnalysis:
    """Flips, outliers and JRN cues of stacked views (module docstring): pose (B, V, 52, 3)
    axis-angle, radians; mask (B, V) bool. The corrected pose keeps its gradient; nothing else
    carries one."""
    if pose.dim() != 4 or pose.shape[2:] != (NUM_FUSED, 3) or mask.shape != pose.shape[:2]:
        raise ValueError(f"analyse_views: got pose {tuple(pose.shape)} and mask {tuple(mask.shape)}, "
                         f"expected (B, V, {NUM_FUSED}, 3) and (B, V)")
    mask = mask.bool()
    with torch.no_grad():
        enough = mask.sum(1, keepdim=True) >= MIN_VIEWS_FOR_CONSENSUS  # (B, 1)
        consensus = leave_one_out_consensus(axis_angle_to_quaternion(pose.detach()), mask)
        own = consensus.distance[..., :NUM_BODY].median(-1).values  # (B, V)
        candidates = [mirror_pose(pose.detach()), mirror_pose(pose.detach(), limbs_only=True)]
        others = consensus.quaternion[:, :, :NUM_BODY]
        costs = torch.stack([quaternion_angle(axis_angle_to_quaternion(c[:, :, :NUM_BODY]), others).median(-1).values
                             for c in candidates])  # (2, B, V)
        best_cost, best = costs.min(0)
        flipped = mask & enough & (best_cost < FLIP_RATIO * own) & (best_cost < own - FLIP_MARGIN)
        disagreement = consensus.distance
    if bool(flipped.any()):  # undo the flips, then measure again
        mirrored = torch.where(best[..., None, None] == 0, mirror_pose(pose), mirror_pose(pose, limbs_only=True))
        pose = torch.where(flipped[..., None, None], mirrored, pose)
        with torch.no_grad():
            disagreement = leave_one_out_consensus(axis_angle_to_quaternion(pose.detach()), mask).distance
    with torch.no_grad():
        disagreement = disagreement * mask[..., None]
        far = (disagreement[..., :NUM_BODY] > OUTLIER_ANGLE).float().mean(-1)  # (B, V)
        candidate = mask & enough & (far >= OUTLIER_FRACTION)
        # keep a majority: at most (n - 1) // 2 outliers per sample, the farthest first
        score = torch.where(candidate, disagreement[..., :NUM_BODY].mean(-1), torch.full_like(far, -1.0))
        rank = score.argsort(1, descending=True).argsort(1)
        allowed = (mask.sum(1, keepdim=True) - 1) // 2
        outlier = candidate & (rank < allowed)
        keep = mask & ~outlier
        cues = consensus_cues(disagreement, keep, flipped)
    return ViewAnalysis(pose=pose, flipped=flipped, outlier=outlier, mask=keep, disagreement=disagreement, cues=cues)
