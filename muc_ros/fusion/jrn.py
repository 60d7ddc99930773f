"""JRN, the joint reweighting network (MUC, AAAI 2025).

Per view c and fused joint j a score s_cj comes from the view's own tokens and camera estimate:
    body + jaw joints: MLP_body([task token of j, camera token, camera features, joint embedding])
    hand joints:       MLP_hand([hand token of j's hand (or of j), camera token, camera features, embedding])
The scores are normalised over the valid views (weights w_cj = s_cj / sum_c s_cj with
s = exp(MLP output), i.e. a masked softmax), and the views' rotations are mixed with those
weights (mixing.py). One valid view: weight 1, the output is that view's pose exactly.

With `consensus=True` (the shipped checkpoints) the views are first compared with each other
(consensus.py): a view whose mirror image agrees better with the others is mirrored back, a view
whose every body joint disagrees with the others is masked as an outlier, and each joint's
disagreement with the consensus of the other views (NUM_CUES cues, all 0 with fewer than three
views) joins the tokens in both MLPs' inputs. With `robust_iterations` > 0 the weights are then
refined by iterative reweighting (reweight): each view's weight is scaled down by how far it lies
from the fused rotation, with a residual scale per joint that is learnt.

Token layout (SMPLer-X): task token 1 is the camera token, 3 the jaw token, 6 + k the k-th body
token (k = 0 pelvis, 1..21 the body joints). Hand tokens: 2 (one per hand) or 30 (one per joint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import torch
from torch import nn

from muc_ros.fusion.consensus import NUM_CUES, NUM_FUSED, analyse_views
from muc_ros.fusion.mixing import mix_rotations, normalise_scores
from muc_ros.fusion.precision import network_autocast
from muc_ros.geometry.rotations import axis_angle_to_matrix

NUM_BODY = 21
NUM_HAND = 15
CAMERA_TOKEN = 1
JAW_TOKEN = 3
FIRST_BODY_TOKEN = 7  # token of body joint 1 (left_hip); token 6 is the pelvis
ROBUST_SCALE_INIT = 0.2  # radians: the residual scale of the reweighting before training


def camera_features(camera: torch.Tensor) -> torch.Tensor:
    """(..., 3) camera estimate (tx, ty, tz) metres -> (..., 3) features (tx/tz, ty/tz, log tz)."""
    tz = camera[..., 2:3].clamp_min(1e-3)
    return torch.cat([camera[..., :2] / tz, torch.log(tz)], -1)


def _mlp(inp: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, out))


@dataclass
class JrnOutput:
    """weights (B, V, 52) normalised over views; log_scores (B, V, 52); pose (B, 52, 3) rad;
    flipped (B, V) views mirrored back; outlier (B, V) views masked for disagreeing with the others;
    mask (B, V) the views that were weighted (input mask without the outliers)."""

    weights: torch.Tensor
    log_scores: torch.Tensor
    pose: torch.Tensor
    flipped: torch.Tensor
    outlier: torch.Tensor
    mask: torch.Tensor


class JointReweighting(nn.Module):
    """Scores and mixes the 52 fused joints across views (see module docstring)."""

    def __init__(self, task_tokens: Tuple[int, int], hand_tokens: Tuple[int, int], hidden: int = 128, embed: int = 16,
                 consensus: bool = False, robust_iterations: int = 0):
        super().__init__()
        num_task, dim = task_tokens
        num_hand, dim_hand = hand_tokens
        if num_task < FIRST_BODY_TOKEN + NUM_BODY:
            raise ValueError(f"JRN: needs at least {FIRST_BODY_TOKEN + NUM_BODY} task tokens, got {num_task}")
        if num_hand not in (2, 2 * NUM_HAND):
            raise ValueError(f"JRN: hand tokens must number 2 or {2 * NUM_HAND}, got {num_hand}")
        self.body_embed = nn.Parameter(torch.randn(NUM_BODY + 1, embed) * 0.1)
        self.hand_embed = nn.Parameter(torch.randn(2 * NUM_HAND, embed) * 0.1)
        self.consensus = bool(consensus)
        cues = NUM_CUES if self.consensus else 0
        self.mlp_body = _mlp(2 * dim + 3 + embed + cues, hidden, 1)
        self.mlp_hand = _mlp(dim_hand + dim + 3 + embed + cues, hidden, 1)
        if robust_iterations < 0:
            raise ValueError(f"JRN: robust_iterations must be >= 0, got {robust_iterations}")
        self.robust_iterations = int(robust_iterations)
        if self.robust_iterations:
            # per fused joint, the residual angle (radians) at which a view's weight halves
            self.log_residual_scale = nn.Parameter(torch.full((NUM_FUSED,), math.log(ROBUST_SCALE_INIT)))
        body_idx = list(range(FIRST_BODY_TOKEN, FIRST_BODY_TOKEN + NUM_BODY)) + [JAW_TOKEN]
        self.register_buffer("body_token_index", torch.tensor(body_idx), persistent=False)
        hand_idx = [j // NUM_HAND for j in range(2 * NUM_HAND)] if num_hand == 2 else list(range(2 * NUM_HAND))
        self.register_buffer("hand_token_index", torch.tensor(hand_idx), persistent=False)

    def scores(self, task_tokens: torch.Tensor, hand_tokens: torch.Tensor, camera: torch.Tensor,
               cues: Optional[torch.Tensor] = None, mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """(B, V, 52) log-scores from task_tokens (B,V,T,D), hand_tokens (B,V,H,Dh), camera (B,V,3) and,
        with consensus, cues (B,V,52,NUM_CUES) in fused-joint order (consensus.consensus_cues). With a
        mask (B, V) only the valid views are scored (the others get 0): the MLPs are most of the cost."""
        if mask is not None:
            idx = mask.reshape(-1).nonzero().squeeze(1)
            b, v = mask.shape
            flat = lambda x: x.reshape((b * v,) + x.shape[2:])[idx][:, None]  # noqa: E731  (n, 1, ...)
            out = self.scores(flat(task_tokens), flat(hand_tokens), flat(camera), None if cues is None else flat(cues))
            return out.new_zeros(b * v, out.shape[-1]).index_copy(0, idx, out[:, 0]).reshape(b, v, -1)
        b, v = task_tokens.shape[:2]
        cam_token = task_tokens[:, :, CAMERA_TOKEN]  # (B, V, D)
        cam = torch.cat([cam_token, camera_features(camera)], -1)  # (B, V, D + 3)
        body_tok = task_tokens[:, :, self.body_token_index]  # (B, V, 22, D)
        body_parts = [body_tok, cam[:, :, None].expand(-1, -1, body_tok.shape[2], -1), self.body_embed.expand(b, v, -1, -1)]
        hand_tok = hand_tokens[:, :, self.hand_token_index]  # (B, V, 30, Dh)
        hand_parts = [hand_tok, cam[:, :, None].expand(-1, -1, hand_tok.shape[2], -1), self.hand_embed.expand(b, v, -1, -1)]
        if self.consensus:
            if cues is None or cues.shape != (b, v, NUM_FUSED, NUM_CUES):
                raise ValueError(f"JRN: consensus cues {None if cues is None else tuple(cues.shape)}, "
                                 f"expected {(b, v, NUM_FUSED, NUM_CUES)}")
            body_parts.append(torch.cat([cues[:, :, :NUM_BODY], cues[:, :, -1:]], 2))  # 21 body joints, then jaw
            hand_parts.append(cues[:, :, NUM_BODY:NUM_BODY + 2 * NUM_HAND])
        body_in = torch.cat(body_parts, -1)
        hand_in = torch.cat(hand_parts, -1)
        with network_autocast(self):
            body = self.mlp_body(body_in).squeeze(-1).float()  # (B, V, 22): 21 body joints then jaw
            hand = self.mlp_hand(hand_in).squeeze(-1).float()  # (B, V, 30)
        return torch.cat([body[..., :NUM_BODY], hand, body[..., NUM_BODY:]], -1)

    def forward(self, task_tokens: torch.Tensor, hand_tokens: torch.Tensor, camera: torch.Tensor, pose: torch.Tensor,
                mask: torch.Tensor, mixing: str = "axis_angle") -> JrnOutput:
        """Fuse pose (B, V, 52, 3) rad over the views where mask (B, V) is True."""
        cues, flipped, outlier = None, torch.zeros_like(mask, dtype=torch.bool), torch.zeros_like(mask, dtype=torch.bool)
        if self.consensus:
            views = analyse_views(pose, mask)
            pose, mask, cues, flipped, outlier = views.pose, views.mask, views.cues, views.flipped, views.outlier
        log_scores = self.scores(task_tokens, hand_tokens, camera, cues, mask)
        weights = normalise_scores(log_scores, mask)
        fused = mix_rotations(pose, weights, mixing)
        if self.robust_iterations:
            weights, fused = self.reweight(pose, weights, fused, mixing)
        return JrnOutput(weights=weights, log_scores=log_scores, pose=fused, flipped=flipped, outlier=outlier, mask=mask)

    def reweight(self, pose: torch.Tensor, prior: torch.Tensor, fused: torch.Tensor, mixing: str
                 ) -> Tuple[torch.Tensor, torch.Tensor]:
        """Iteratively reweighted mixing: the network's weights `prior` (B, V, 52) times a Cauchy
        kernel 1 / (1 + r^2 / s_j^2) of each view's residual r to the fused rotation (r^2 from the
        chordal distance, ||R - R'||_F^2 / 2, smooth at 0), renormalised, robust_iterations times.
        A view the network trusts but the fused estimate disagrees with loses weight, as in an
        M-estimator whose per-joint scale s_j is learnt. Returns (weights, fused pose (B, 52, 3))."""
        rot = axis_angle_to_matrix(pose)
        inv_scale_sq = torch.exp(-2.0 * self.log_residual_scale)
        weights = prior
        for _ in range(self.robust_iterations):
            residual_sq = 0.5 * (rot - axis_angle_to_matrix(fused)[:, None]).flatten(-2).pow(2).sum(-1)  # (B, V, 52)
            weights = prior / (1.0 + residual_sq * inv_scale_sq)
            weights = weights / weights.sum(1, keepdim=True).clamp_min(1e-12)
            fused = mix_rotations(pose, weights, mixing)
        return weights, fused
