"""Mixing per-joint rotations of several views with per-view, per-joint weights.

Two modes:
- "axis_angle": the paper's weighted mean of the axis-angle vectors (cheap; exact for one view;
  biased when views disagree by large angles or straddle the pi wrap-around).
- "so3": a rotation-correct weighted mean, the chordal L2 mean on SO(3) (Markley et al. 2007): the
  dominant eigenvector of sum_c w_c q_c q_c^T over unit quaternions, computed by a few power
  iterations started from the sign-aligned weighted quaternion average (differentiable, no eigh).

Weights come normalised over views (each joint's column sums to 1 over the valid views, 0 for
masked ones). Where one view holds all the weight the result is that view's rotation exactly.
"""

from __future__ import annotations

import torch

from muc_ros.geometry.rotations import axis_angle_to_quaternion, quaternion_to_axis_angle

MIXING_MODES = ("axis_angle", "so3")

_POWER_ITERATIONS = 3


def normalise_scores(log_scores: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Softmax over views with a mask.

    log_scores (B, V, K) unnormalised log-weights; mask (B, V) bool, True = valid view.
    Returns (B, V, K) weights >= 0, summing to 1 over the valid views, exactly 0 on masked ones.
    """
    if log_scores.dim() != 3 or mask.shape != log_scores.shape[:2]:
        raise ValueError(f"normalise_scores: got scores {tuple(log_scores.shape)} and mask {tuple(mask.shape)}, "
                         "expected (B, V, K) and (B, V)")
    masked = log_scores.masked_fill(~mask[..., None], float("-inf"))
    weights = torch.softmax(masked, dim=1)
    return torch.nan_to_num(weights, nan=0.0)


def mix_rotations(rotations: torch.Tensor, weights: torch.Tensor, mode: str = "axis_angle") -> torch.Tensor:
    """Weighted mean of per-view rotations.

    rotations (B, V, K, 3) axis-angle, radians; weights (B, V, K), summing to 1 over V.
    Returns (B, K, 3) axis-angle, radians.
    """
    if rotations.dim() != 4 or rotations.shape[-1] != 3 or weights.shape != rotations.shape[:3]:
        raise ValueError(f"mix_rotations: got rotations {tuple(rotations.shape)} and weights {tuple(weights.shape)}, "
                         "expected (B, V, K, 3) and (B, V, K)")
    if mode == "axis_angle":
        mixed = (weights[..., None] * rotations).sum(1)
    elif mode == "so3":
        mixed = _chordal_mean(rotations, weights)
    else:
        raise ValueError(f"unknown mixing mode '{mode}' (allowed: {', '.join(MIXING_MODES)})")
    # a single view holding all the weight: return its rotation bit for bit
    top_w, top_idx = weights.max(1)  # (B, K)
    picked = torch.gather(rotations, 1, top_idx[:, None, :, None].expand(-1, 1, -1, 3)).squeeze(1)
    return torch.where((top_w == 1.0)[..., None], picked, mixed)


def _chordal_mean(rotations: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    q = axis_angle_to_quaternion(rotations)  # (B, V, K, 4)
    top_idx = weights.argmax(1)  # anchor: the most trusted view of each joint
    anchor = torch.gather(q, 1, top_idx[:, None, :, None].expand(-1, 1, -1, 4))
    sign = torch.where((q * anchor).sum(-1, keepdim=True) < 0, -1.0, 1.0)
    q = q * sign
    wq = weights[..., None] * q
    mean = wq.sum(1)  # (B, K, 4): the sign-aligned average, start of the power iteration
    for _ in range(_POWER_ITERATIONS):
        # M @ mean with M = sum_c w_c q_c q_c^T, without forming M
        mean = (wq * (q * mean[:, None]).sum(-1, keepdim=True)).sum(1)
        mean = mean / mean.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return quaternion_to_axis_angle(mean)


def mix_vectors(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Per-dimension convex combination: values (B, V, K), weights (B, V, K) summing to 1 over V -> (B, K)."""
    if values.shape != weights.shape:
        raise ValueError(f"mix_vectors: got values {tuple(values.shape)} and weights {tuple(weights.shape)}")
    return (weights * values).sum(1)
