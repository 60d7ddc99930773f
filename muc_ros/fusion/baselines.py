"""Fusion without learning: the baselines every claimed gain of the networks is measured against.

    average            the paper's plain mean of the views' axis-angle vectors (mixing "so3": their
                       chordal mean); mean betas and expression
    chordal_mean       per joint the chordal L2 mean on SO(3) of the views; mean betas, expression
    median             per joint the chordal L1 median (Weiszfeld, robust.py); per-coefficient
                       median of betas and expression. Cue-free and robust to one gross view.
    confidence         per joint the chordal mean weighted by the encoder's own per-joint confidence
                       (ViewEstimate.joint_confidence; 1 where an encoder publishes none); betas
                       weighted by the view's mean body-joint confidence, expression by its jaw's
    confidence_median  the chordal L1 median with those confidence weights; weighted medians of
                       betas and expression

Inputs are the stacked tensors of fusion.data (keys pose (B,V,52,3) rad, betas (B,V,NB),
expression (B,V,NE), mask (B,V), and for the confidence baselines confidence (B,V,52) in [0, 1]).
Where one view is valid every baseline returns that view's values exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional, Tuple

import torch

from muc_ros.fusion.mixing import mix_rotations, mix_vectors
from muc_ros.fusion.robust import chordal_mean, chordal_median, weighted_median
from muc_ros.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle

BASELINES = ("average", "chordal_mean", "median", "confidence", "confidence_median")
NUM_BODY = 21
JAW = 51
# Confidence floor: a joint every view calls invisible still gets a (uniform) estimate.
_MIN_CONFIDENCE = 1e-3


@dataclass
class BatchFusion:
    """Fused parameters of a batch (tensors): pose (B,52,3) rad, betas (B,NB), expression (B,NE) and
    the weights joint (B,V,52), betas (B,V,NB), expression (B,V,NE), normalised over the views; where
    the SRN ran on some rows only (fusion.pipeline.SrnReuse), its logits there, (R,V,NB) and (R,V,NE);
    flipped (B,V) views mirrored back and outlier (B,V) views left out by the JRN's consensus check
    (None: no such check ran)."""

    pose: torch.Tensor
    betas: torch.Tensor
    expression: torch.Tensor
    joint_weights: torch.Tensor
    betas_weights: torch.Tensor
    expression_weights: torch.Tensor
    srn_logits: Optional[Tuple[torch.Tensor, torch.Tensor]] = None
    flipped: Optional[torch.Tensor] = None
    outlier: Optional[torch.Tensor] = None


def uniform_weights(mask: torch.Tensor, k: int) -> torch.Tensor:
    """(B, V, k) equal weights over the valid views of mask (B, V)."""
    return (mask.float() / mask.sum(1, keepdim=True).clamp_min(1))[..., None].expand(-1, -1, k)


def confidence_weights(confidence: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, V, 52) weights proportional to the per-joint confidence (floored), 0 on masked views."""
    w = (confidence.clamp(0.0, 1.0) + _MIN_CONFIDENCE) * mask[..., None]
    return w / w.sum(1, keepdim=True).clamp_min(1e-12)


def _single_view_exact(pose: torch.Tensor, fused: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Where a set has one valid view, that view's pose bit for bit (SVD round trips are not exact)."""
    first = pose.gather(1, mask.float().argmax(1)[:, None, None, None].expand(-1, 1, *pose.shape[2:])).squeeze(1)
    return torch.where((mask.sum(1) == 1)[:, None, None], first, fused)


def _vector_weights(joint: torch.Tensor, mask: torch.Tensor, k_betas: int, k_expression: int):
    """Per-view weights of betas (mean body-joint weight) and expression (jaw weight), normalised."""
    def norm(w):
        w = w * mask
        return (w / w.sum(1, keepdim=True).clamp_min(1e-12))

    return (norm(joint[..., :NUM_BODY].mean(-1))[..., None].expand(-1, -1, k_betas),
            norm(joint[..., JAW])[..., None].expand(-1, -1, k_expression))


def fuse_with_weights(data: Dict[str, torch.Tensor], joint: torch.Tensor, betas: torch.Tensor,
                      expression: torch.Tensor, robust: bool = False) -> BatchFusion:
    """Fuse stacked views with given weights (joint (B,V,52), betas (B,V,NB), expression (B,V,NE),
    normalised over the views): the weighted chordal mean of each joint and weighted means of the
    coefficients, or (robust) the weighted chordal L1 median and weighted medians."""
    mask, pose = data["mask"], data["pose"]
    rotations = axis_angle_to_matrix(pose)
    if robust:
        median = chordal_median(rotations, joint)
        fused, jw = median.rotation, median.weights
        fused_betas, fused_expression = weighted_median(data["betas"], betas), weighted_median(data["expression"], expression)
    else:
        fused, jw = chordal_mean(rotations, joint), joint
        fused_betas, fused_expression = mix_vectors(data["betas"], betas), mix_vectors(data["expression"], expression)
    return BatchFusion(_single_view_exact(pose, matrix_to_axis_angle(fused), mask), fused_betas, fused_expression,
                       jw, betas, expression)


def baseline_fusion(name: str, data: Dict[str, torch.Tensor], mixing: str = "axis_angle") -> BatchFusion:
    """Fuse stacked views with the baseline `name` (one of BASELINES; see the module docstring).
    mixing applies to "average" only (the others define their own rotation statistic)."""
    if name not in BASELINES:
        raise ValueError(f"unknown baseline '{name}' (allowed: {', '.join(BASELINES)})")
    mask, pose, betas, expression = data["mask"], data["pose"], data["betas"], data["expression"]
    nb, ne = betas.shape[-1], expression.shape[-1]
    if name.startswith("confidence"):
        if "confidence" not in data:
            raise ValueError(f"baseline '{name}': the data has no per-joint confidence")
        weights = confidence_weights(data["confidence"], mask)
        bw, ew = _vector_weights(weights, mask, nb, ne)
    else:
        weights = uniform_weights(mask, pose.shape[2])
        bw, ew = uniform_weights(mask, nb), uniform_weights(mask, ne)
    if name == "average":
        return BatchFusion(mix_rotations(pose, weights, mixing), mix_vectors(betas, bw), mix_vectors(expression, ew),
                           weights, bw, ew)
    return fuse_with_weights(data, weights, bw, ew, robust=name.endswith("median"))
