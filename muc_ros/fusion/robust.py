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

# Weiszfeld converges slowly where the median sits near a view: 20 iterations of 2 power steps leave
# the cost within 0.01 % of a 300-iteration run on average (0.05 degrees; 1 degree at the 99th
# percentile); the consensus cue takes 10 of 1 (0.02 %, 0.2 degrees), half the work.
MEDIAN_ITERATIONS = 20
MEDIAN_POWER_STEPS = 2
CONSENSUS_ITERATIONS = 10
CONSENSUS_POWER_STEPS = 1
MEAN_POWER_STEPS = 8
# Floor of the chordal distance in Weiszfeld's weights (a view at the estimate would get 1/0);
# ||R - R'||_F ~ sqrt(2) x angle, so this is ~0.04 degrees.
_MIN_DISTANCE = 1e-3


def _quaternions(rotations: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """(B, V, J, 4) unit quaternions of rotations given as (B, V, J, 3, 3) matrices or (B, V, J, 4)."""
    matrices = rotations.dim() == 5 and rotations.shape[-2:] == (3, 3)
    if not (matrices or (rotations.dim() == 4 and rotations.shape[-1] == 4)) or weights.shape != rotations.shape[:3]:
        raise ValueError(f"robust fusion: got rotations {tuple(rotations.shape)} and weights {tuple(weights.shape)}, "
                         "expected (B, V, J, 3, 3) or (B, V, J, 4), and (B, V, J)")
    return matrix_to_quaternion(rotations) if matrices else _unit(rotations)


def _like(q: torch.Tensor, rotations: torch.Tensor) -> torch.Tensor:
    """Quaternions (..., 4) in the representation of the input `rotations` (matrices or quaternions)."""
    return quaternion_to_matrix(q) if rotations.shape[-1] == 3 else q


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
    """Weighted chordal L2 mean over views: rotations (B, V, J, 3, 3) or unit quaternions (B, V, J, 4),
    weights (B, V, J) -> (B, J, 3, 3) or (B, J, 4), as given."""
    return _like(_quaternion_mean(_quaternions(rotations, weights), _normalised(weights)), rotations)


@dataclass
class MedianResult:
    """rotation (B, J, 3, 3) or (B, J, 4) (as the input): the chordal L1 median; weights (B, V, J):
    Weiszfeld's last weights, normalised over the views (how much each view counts at the median;
    0 on masked slots)."""

    rotation: torch.Tensor
    weights: torch.Tensor


def _weiszfeld(q: torch.Tensor, weights: torch.Tensor, iterations: int, power_steps: int):
    """(median (B, J, 4), last weights (B, V, J)) of unit quaternions q (B, V, J, 4), weights normalised;
    started from a rough chordal mean (the iterations refine it)."""
    estimate = _quaternion_mean(q, weights, 2 * power_steps)
    step = weights
    floor = (_MIN_DISTANCE / (2.0 * 2.0 ** 0.5)) ** 2
    for _ in range(iterations):
        dot = (q * estimate[:, None]).sum(-1)
        # ||R_t - R_c||_F = 2 sqrt(2) sqrt(1 - dot^2); the constant cancels in the normalised weights
        step = _normalised(weights * (1.0 - dot * dot).clamp_min(floor).rsqrt())
        estimate = _power_steps(q, step, estimate, power_steps)
    return estimate, step


def chordal_median(rotations: torch.Tensor, weights: torch.Tensor, iterations: int = MEDIAN_ITERATIONS,
                   power_steps: int = MEDIAN_POWER_STEPS) -> MedianResult:
    """Weighted chordal L1 median over views (Weiszfeld), started from the chordal mean.

    rotations (B, V, J, 3, 3) or unit quaternions (B, V, J, 4); weights (B, V, J) >= 0, 0 on masked
    slots. With one valid view the result is that view; with two it is their mean (every point
    between two is a median). iterations x power_steps: the work (see MEDIAN_ITERATIONS).
    """
    median, step = _weiszfeld(_quaternions(rotations, weights), _normalised(weights), iterations, power_steps)
    return MedianResult(rotation=_like(median, rotations), weights=step)


@dataclass
class Consensus:
    """Per view, what the other views say.

    quaternion (B, V, J, 4): chordal L1 median of the other valid views (identity where none);
    distance (B, V, J): geodesic angle (radians) of the view to it (0 where not valid);
    valid (B, V) bool: the view is valid and at least one other valid view exists.
    rotation: the consensus as (B, V, J, 3, 3) matrices.
    """

    quaternion: torch.Tensor
    distance: torch.Tensor
    valid: torch.Tensor

    @property
    def rotation(self) -> torch.Tensor:
        return quaternion_to_matrix(self.quaternion)


def quaternion_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(...,) geodesic angle in radians between unit quaternions a and b (..., 4), accurate near 0:
    2 atan2(|vector part|, |scalar part|) of conj(a) b."""
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    w = (a * b).sum(-1)
    v = aw * bv - bw * av - torch.cross(av, bv, dim=-1)
    return 2.0 * torch.atan2(v.norm(dim=-1), w.abs())


def leave_one_out_consensus(rotations: torch.Tensor, mask: torch.Tensor, iterations: int = CONSENSUS_ITERATIONS,
                            power_steps: int = CONSENSUS_POWER_STEPS) -> Consensus:
    """For every view v, the chordal L1 median of the valid views other than v, per joint.

    rotations (B, V, J, 3, 3) or unit quaternions (B, V, J, 4); mask (B, V) bool, True = valid view.
    All B x V medians run as one batch (no gradient is needed: a network input).
    """
    b, v, j = rotations.shape[:3]
    if mask.shape != (b, v):
        raise ValueError(f"leave_one_out_consensus: mask {tuple(mask.shape)}, expected {(b, v)}")
    others = mask[:, None, :] & ~torch.eye(v, dtype=torch.bool, device=mask.device)[None]  # (B, V, V): row v = others
    has_others = others.any(-1)
    weights = (others | ~has_others[..., None]).to(torch.float32 if rotations.dtype != torch.float64 else torch.float64)
    q = _quaternions(rotations, weights[:, 0, :, None].expand(b, v, j))
    stacked = q[:, None].expand(b, v, v, j, 4).reshape(b * v, v, j, 4)
    median, _ = _weiszfeld(stacked, _normalised(weights.reshape(b * v, v, 1).expand(b * v, v, j)), iterations,
                           power_steps)
    median = median.reshape(b, v, j, 4)
    valid = mask & has_others
    identity = torch.zeros_like(median)
    identity[..., 0] = 1.0
    median = torch.where(valid[..., None, None], median, identity)
    distance = torch.where(valid[..., None], quaternion_angle(q, median), torch.zeros_like(median[..., 0]))
    return Consensus(quaternion=median, distance=distance, valid=valid)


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
