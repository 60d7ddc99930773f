"""JRN, the joint reweighting network (MUC, AAAI 2025).

Per view c and fused joint j a score s_cj comes from the view's own tokens and camera estimate:
    body + jaw joints: MLP_body([task token of j, camera token, camera features, joint embedding])
    hand joints:       MLP_hand([hand token of j's hand (or of j), camera token, camera features, embedding])
The scores are normalised over the valid views (weights w_cj = s_cj / sum_c s_cj with
s = exp(MLP output), i.e. a masked softmax), and the views' rotations are mixed with those
weights (mixing.py). One valid view: weight 1, the output is that view's pose exactly.

Token layout (SMPLer-X): task token 1 is the camera token, 3 the jaw token, 6 + k the k-th body
token (k = 0 pelvis, 1..21 the body joints). Hand tokens: 2 (one per hand) or 30 (one per joint).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import torch
from torch import nn

from muc_ros.fusion.mixing import mix_rotations, normalise_scores
from muc_ros.fusion.precision import network_autocast

NUM_BODY = 21
NUM_HAND = 15
CAMERA_TOKEN = 1
JAW_TOKEN = 3
FIRST_BODY_TOKEN = 7  # token of body joint 1 (left_hip); token 6 is the pelvis


def camera_features(camera: torch.Tensor) -> torch.Tensor:
    """(..., 3) camera estimate (tx, ty, tz) metres -> (..., 3) features (tx/tz, ty/tz, log tz)."""
    tz = camera[..., 2:3].clamp_min(1e-3)
    return torch.cat([camera[..., :2] / tz, torch.log(tz)], -1)


def _mlp(inp: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, out))


@dataclass
class JrnOutput:
    """weights (B, V, 52) normalised over views; log_scores (B, V, 52); pose (B, 52, 3) rad."""

    weights: torch.Tensor
    log_scores: torch.Tensor
    pose: torch.Tensor


class JointReweighting(nn.Module):
    """Scores and mixes the 52 fused joints across views (see module docstring)."""

    def __init__(self, task_tokens: Tuple[int, int], hand_tokens: Tuple[int, int], hidden: int = 128, embed: int = 16):
        super().__init__()
        num_task, dim = task_tokens
        num_hand, dim_hand = hand_tokens
        if num_task < FIRST_BODY_TOKEN + NUM_BODY:
            raise ValueError(f"JRN: needs at least {FIRST_BODY_TOKEN + NUM_BODY} task tokens, got {num_task}")
        if num_hand not in (2, 2 * NUM_HAND):
            raise ValueError(f"JRN: hand tokens must number 2 or {2 * NUM_HAND}, got {num_hand}")
        self.body_embed = nn.Parameter(torch.randn(NUM_BODY + 1, embed) * 0.1)
        self.hand_embed = nn.Parameter(torch.randn(2 * NUM_HAND, embed) * 0.1)
        self.mlp_body = _mlp(2 * dim + 3 + embed, hidden, 1)
        self.mlp_hand = _mlp(dim_hand + dim + 3 + embed, hidden, 1)
        body_idx = list(range(FIRST_BODY_TOKEN, FIRST_BODY_TOKEN + NUM_BODY)) + [JAW_TOKEN]
        self.register_buffer("body_token_index", torch.tensor(body_idx), persistent=False)
        hand_idx = [j // NUM_HAND for j in range(2 * NUM_HAND)] if num_hand == 2 else list(range(2 * NUM_HAND))
        self.register_buffer("hand_token_index", torch.tensor(hand_idx), persistent=False)

    def scores(self, task_tokens: torch.Tensor, hand_tokens: torch.Tensor, camera: torch.Tensor) -> torch.Tensor:
        """(B, V, 52) log-scores from task_tokens (B,V,T,D), hand_tokens (B,V,H,Dh), camera (B,V,3)."""
        b, v = task_tokens.shape[:2]
        cam_token = task_tokens[:, :, CAMERA_TOKEN]  # (B, V, D)
        cam = torch.cat([cam_token, camera_features(camera)], -1)  # (B, V, D + 3)
        body_tok = task_tokens[:, :, self.body_token_index]  # (B, V, 22, D)
        body_in = torch.cat([body_tok, cam[:, :, None].expand(-1, -1, body_tok.shape[2], -1),
                             self.body_embed.expand(b, v, -1, -1)], -1)
        hand_tok = hand_tokens[:, :, self.hand_token_index]  # (B, V, 30, Dh)
        hand_in = torch.cat([hand_tok, cam[:, :, None].expand(-1, -1, hand_tok.shape[2], -1),
                             self.hand_embed.expand(b, v, -1, -1)], -1)
        with network_autocast(self):
            body = self.mlp_body(body_in).squeeze(-1).float()  # (B, V, 22): 21 body joints then jaw
            hand = self.mlp_hand(hand_in).squeeze(-1).float()  # (B, V, 30)
        return torch.cat([body[..., :NUM_BODY], hand, body[..., NUM_BODY:]], -1)

    def forward(self, task_tokens: torch.Tensor, hand_tokens: torch.Tensor, camera: torch.Tensor, pose: torch.Tensor,
                mask: torch.Tensor, mixing: str = "axis_angle") -> JrnOutput:
        """Fuse pose (B, V, 52, 3) rad over the views where mask (B, V) is True."""
        log_scores = self.scores(task_tokens, hand_tokens, camera)
        weights = normalise_scores(log_scores, mask)
        return JrnOutput(weights=weights, log_scores=log_scores, pose=mix_rotations(pose, weights, mixing))
