"""Cue-free robust statistics of per-view rotations: chordal mean, chordal L1 median, consensus.

All functions take rotation matrices (B, V, J, 3, 3) (B sets, V view slots, J joints) and per-view,
per-joint weights (B, V, J) >= 0 that are 0 on masked view slots (any positive scale; they are
normalised here).

- chordal_mean: the chordal L2 mean argmin_R sum_c w_c ||R - R_c||_F^2 over SO(3) (Hartley et al.,
  "Rotation averaging", IJCV 2013). It is the rotation of the dominant eigenvector of
  sum_c w_c q_c q_c^T over the views' unit quaternions (Markley et al. 2007), found by power
  iteration from the sign-aligned weighted quaternion average (no SVD or eigh: batched elementwise
  work only, fast on many small problems).
- chordal_median: the chordal L1 median argmin_R sum_c w_c ||R - R_c||_F by Weiszfeld's iteration:
  each step is the chordal mean with weights w_c / ||R_t - R_c||_F, a majorise-minimise step that
  never increases the cost. ||R(p) - R(q)||_F = 2 sqrt(2) sqrt(1 - (p.q)^2), so the whole iteration
  runs on quaternions. A view far from the others gets a weight that falls with its distance, so one
  gross view moves the result much less than it moves the mean.
- leave_one_out_consensus: for every view, the chordal L1 median of the *other* valid views and the
  view's geodesic distance to it, per joint. Relative joint rotations need no calibration, so this
  distance is a frame-free cue of how much a view disagrees with the rest.

Nothing here reads tokens, confidences or the simulator's noise levels. Everything is differentiable
almost everywhere, but the callers use it under torch.no_grad() as baselines and network inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from muc_ros.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix, rotation_angle

MEDIAN_ITERATIONS = 20
MEAN_POWER_STEPS = 8
# Floor of the chordal distance in Weiszfeld's weights (a view at the estimate would get 1/0);
# ||R - R'||_F ~ sqrt(2) x angle, so this is ~0.04 degrees.
_MIN_DISTANCE = 1e-3


def _check(rotations: torch.Tensor, weights: torch.Tensor) -> None:
    if rotations.dim() != 5 or rotations.shape[-2:] != (3, 3) or weights.shape != rotations.shape[:3]:
        raise ValueError(f"robust fusion: got rotations {tuple(rotations.shape)} and weights {tuple(weights.shape)}, "
                         "expected (B, V, J, 3, 3) and (B, V, J)")


def _normalised(weights: torch.Tensor) -> torch.Tensor:
    return weights / weights.sum(1, keepdim=True).clamp_min(1e-12)


def _unit(q: torch.Tensor) -> torch.Tensor:
    return q * (q * q).sum(-1, keepdim=True).clamp_min(1e-24).rsqrt()


def _power_steps(q: torch.Tensor, weights: torch.Tensor, estimate: torch.Tensor, steps: int) -> torch.Tensor:
    """`steps` power iterations of M = sum_c w_c q_c q_c^T from estimate (B, J, 4); q (B, V, J, 4)."""
    wq = weights[..., None] * q
    for _ in range(steps):
        estimate = _unit((wq * (q * estimate[:, None]).sum(-1, keepdim=True)).sum(1))
    return estimate


def _quaternion_mean(q: torch.Tensor, weights: torch.Tensor, steps: int = MEAN_POWER_STEPS) -> torch.Tensor:
    """(B, J, 4) chordal mean of quaternions q (B, V, J, 4) with normalised weights (B, V, J)."""
    anchor = torch.gather(q, 1, weights.argmax(1)[:, None, :, None].expand(-1, 1, -1, 4))
    aligned = torch.where((q * anchor).sum(-1, keepdim=True) < 0, -q, q)
    return _power_steps(q, weights, _unit((weights[..., None] * aligned).sum(1)), steps)


def chordal_mean(rotations: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Weighted chordal L2 mean over views: rotations (B, V, J, 3, 3), weights (B, V, J) -> (B, J, 3, 3)."""
    _check(rotations, weights)
    return quaternion_to_matrix(_quaternion_mean(matrix_to_quaternion(rotations), _normalised(weights)))


@dataclass
class MedianResult:
    """rotation (B, J, 3, 3): the chordal L1 median; weights (B, V, J): Weiszfeld's last weights,
    normalised over the views (how much each view counts at the median; 0 on masked slots)."""

    rotation: torch.Tensor
    weights: torch.Tensor


def chordal_median(rotations: torch.Tensor, weights: torch.Tensor,
                   iterations: int = MEDIAN_ITERATIONS) -> MedianResult:
    """Weighted chordal L1 median over views (Weiszfeld), started from the chordal mean.

    rotations (B, V, J, 3, 3); weights (B, V, J) >= 0, 0 on masked slots. With one valid view the
    result is that view; with two it is their mean (every point between two is a median).
    """
    _check(rotations, weights)
    q = matrix_to_quaternion(rotations)
    weights = _normalised(weights)
    estimate = _quaternion_mean(q, weights)
    step = weights
    floor = (_MIN_DISTANCE / (2.0 * 2.0 ** 0.5)) ** 2
    for _ in range(iterations):
        dot = (q * estimate[:, None]).sum(-1)
        # ||R_t - R_c||_F = 2 sqrt(2) sqrt(1 - dot^2); the constant cancels in the normalised weights
        step = _normalised(weights * (1.0 - dot * dot).clamp_min(floor).rsqrt())
        estimate = _power_steps(q, step, estimate, 2)
    return MedianResult(rotation=quaternion_to_matrix(estimate), weights=step)


@dataclass
class Consensus:
    """Per view, what the other views say.

    rotation (B, V, J, 3, 3): chordal L1 median of the other valid views (identity where none);
    distance (B, V, J): geodesic angle (radians) of the view to it (0 where not valid);
    valid (B, V) bool: the view is valid and at least one other valid view exists.
    """

    rotation: torch.Tensor
    distance: torch.Tensor
    valid: torch.Tensor


def leave_one_out_consensus(rotations: torch.Tensor, mask: torch.Tensor,
                            iterations: int = MEDIAN_ITERATIONS) -> Consensus:
    """For every view v, the chordal L1 median of the valid views other than v, per joint.

    rotations (B, V, J, 3, 3); mask (B, V) bool, True = valid view. All B x V medians run as one batch.
    """
    b, v, j = rotations.shape[:3]
    if mask.shape != (b, v):
        raise ValueError(f"leave_one_out_consensus: mask {tuple(mask.shape)}, expected {(b, v)}")
    others = mask[:, None, :] & ~torch.eye(v, dtype=torch.bool, device=mask.device)[None]  # (B, V, V): row v = others
    weights = others.to(rotations.dtype)[..., None].expand(b, v, v, j)
    has_others = others.any(-1)
    weights = torch.where(has_others[..., None, None], weights, torch.ones_like(weights))  # no others: any result
    stacked = rotations[:, None].expand(b, v, v, j, 3, 3).reshape(b * v, v, j, 3, 3)
    median = chordal_median(stacked, weights.reshape(b * v, v, j), iterations).rotation.reshape(b, v, j, 3, 3)
    valid = mask & has_others
    eye = torch.eye(3, dtype=rotations.dtype, device=rotations.device).expand_as(median)
    median = torch.where(valid[..., None, None, None], median, eye)
    distance = torch.where(valid[..., None], rotation_angle(rotations, median), torch.zeros(b, v, j, dtype=rotations.dtype))
    return Consensus(rotation=median, distance=distance, valid=valid)


def weighted_median(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Per-coefficient weighted median over views: values (B, V, K), weights (B, V, K) >= 0 -> (B, K).

    Where the cumulative weight meets half the total exactly (e.g. an even number of equal
    weights) the two middle values are averaged, as numpy.median does.
    """
    if values.shape != weights.shape or values.dim() != 3:
        raise ValueError(f"weighted_median: got values {tuple(values.shape)} and weights {tuple(weights.shape)}, "
                         "expected (B, V, K) each")
    order = values.argsort(1)
    v, w = values.gather(1, order), weights.gather(1, order)
    cum = w.cumsum(1)
    half = 0.5 * cum[:, -1:]
    last = v.shape[1] - 1
    lower = (cum < half).sum(1, keepdim=True).clamp(max=last)
    upper = (cum <= half).sum(1, keepdim=True).clamp(max=last)
    return 0.5 * (v.gather(1, lower) + v.gather(1, upper)).squeeze(1)
