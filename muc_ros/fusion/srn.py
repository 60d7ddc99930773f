"""SRN, the surface reweighting network (MUC, AAAI 2025), sized for real time.

Input per view: UV vertex-normal maps of the body made from the JRN-fused pose with that view's
own betas and expression (surface.py): the body map and the face crop, stacked as 6 channels of
S x S (32 x 32 by default). A conditional U-Net -- 2 down blocks, 2 up blocks with skip
connections, cross-attention at the bottleneck whose queries are the UV features and whose keys /
values are the view's camera estimate (plus the encoder's camera and shape tokens) -- predicts a
2-channel weight map per view. Two MLPs turn the maps into 10-d logits for betas and for
expression; a masked softmax over views makes the weights, and the fused betas / expression are
the convex combination sum_c w_ck x_ck per dimension k (never a constant 1/V: the weights depend on
the maps and the camera).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import torch
from torch import nn

from muc_ros.fusion.jrn import CAMERA_TOKEN, camera_features
from muc_ros.fusion.mixing import mix_vectors, normalise_scores
from muc_ros.fusion.precision import network_autocast

SHAPE_TOKEN = 0
MAP_CHANNELS = 6
#: views per U-Net call: its activations stay in cache (~15% faster per view than 128 at once)
UNET_CHUNK = 32


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.GroupNorm(8, cout), nn.SiLU(),
                         nn.Conv2d(cout, cout, 3, padding=1), nn.GroupNorm(8, cout), nn.SiLU())


class CrossAttention(nn.Module):
    """Queries: feature-map cells (N, C, h, w); keys / values: condition tokens (N, K, C). Residual."""

    def __init__(self, channels: int, heads: int = 4):
        super().__init__()
        self.norm = nn.GroupNorm(8, channels)
        self.attn = nn.MultiheadAttention(channels, heads, batch_first=True)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        n, c, h, w = x.shape
        q = self.norm(x).flatten(2).transpose(1, 2)  # (N, h*w, C)
        out, _ = self.attn(q, cond, cond, need_weights=False)
        return x + out.transpose(1, 2).reshape(n, c, h, w)


class ConditionalUNet(nn.Module):
    """(N, 6, S, S) maps + (N, K, C3) condition -> (N, 2, S, S) weight maps. S divisible by 4."""

    def __init__(self, channels: Tuple[int, int, int] = (16, 32, 64)):
        super().__init__()
        c1, c2, c3 = channels
        self.enc1 = _block(MAP_CHANNELS, c1)
        self.down1 = nn.Sequential(nn.Conv2d(c1, c2, 3, stride=2, padding=1), nn.SiLU(), _block(c2, c2))
        self.down2 = nn.Sequential(nn.Conv2d(c2, c3, 3, stride=2, padding=1), nn.SiLU(), _block(c3, c3))
        self.attn = CrossAttention(c3)
        self.up1 = nn.ConvTranspose2d(c3, c2, 2, stride=2)
        self.dec1 = _block(2 * c2, c2)
        self.up2 = nn.ConvTranspose2d(c2, c1, 2, stride=2)
        self.dec2 = _block(2 * c1, c1)
        self.head = nn.Conv2d(c1, 2, 1)

    def forward(self, maps: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        # channels-last: the CPU convolutions of these few channels run ~1.3x faster, same sums to rounding
        e1 = self.enc1(maps.contiguous(memory_format=torch.channels_last))
        e2 = self.down1(e1)
        bottleneck = self.attn(self.down2(e2), cond)
        d1 = self.dec1(torch.cat([self.up1(bottleneck), e2], 1))
        d2 = self.dec2(torch.cat([self.up2(d1), e1], 1))
        return self.head(d2)


@dataclass
class SrnOutput:
    """betas_weights (B, V, NB), expression_weights (B, V, NE) over views; fused betas (B, NB), expression (B, NE)."""

    betas_weights: torch.Tensor
    expression_weights: torch.Tensor
    betas: torch.Tensor
    expression: torch.Tensor


class SurfaceReweighting(nn.Module):
    """Weights for betas and expression per view from UV normal maps and the camera (module docstring)."""

    def __init__(self, task_tokens: Tuple[int, int], map_size: int = 32, num_betas: int = 10, num_expression: int = 10,
                 channels: Tuple[int, int, int] = (16, 32, 64), hidden: int = 512):
        super().__init__()
        if map_size % 4:
            raise ValueError(f"SRN: map_size must be divisible by 4, got {map_size}")
        dim = task_tokens[1]
        c3 = channels[2]
        self.map_size = map_size
        self.num_betas, self.num_expression = num_betas, num_expression
        self.cond_camera = nn.Linear(3, c3)
        self.cond_tokens = nn.Linear(dim, c3)
        self.cond_type = nn.Parameter(torch.randn(3, c3) * 0.1)
        self.unet = ConditionalUNet(channels)
        cells = map_size * map_size
        self.mlp_betas = nn.Sequential(nn.Linear(cells, hidden), nn.SiLU(), nn.Linear(hidden, num_betas))
        self.mlp_expression = nn.Sequential(nn.Linear(cells, hidden), nn.SiLU(), nn.Linear(hidden, num_expression))

    def condition(self, task_tokens: torch.Tensor, camera: torch.Tensor) -> torch.Tensor:
        """(N, 3, C3) key/value tokens: the camera estimate, the encoder's camera token, its shape token."""
        cam = self.cond_camera(camera_features(camera))
        toks = self.cond_tokens(task_tokens[:, [CAMERA_TOKEN, SHAPE_TOKEN]])
        return torch.cat([cam[:, None], toks], 1) + self.cond_type

    def logits(self, maps: torch.Tensor, task_tokens: torch.Tensor, camera: torch.Tensor,
               mask: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Each view's own betas (B, V, NB) and expression (B, V, NE) logits, 0 where masked: a view's
        depend on its maps and camera alone, the softmax over views (forward) mixes them.
        maps (B, V, 6, S, S); task_tokens (B, V, T, D); camera (B, V, 3); mask (B, V) bool."""
        b, v = mask.shape
        s = self.map_size
        if maps.shape != (b, v, MAP_CHANNELS, s, s):
            raise ValueError(f"SRN: got maps {tuple(maps.shape)}, expected {(b, v, MAP_CHANNELS, s, s)}")
        idx = mask.reshape(-1).nonzero().squeeze(1)  # the valid views: masked ones (padding) are not run
        flat = lambda x: x.reshape((b * v,) + x.shape[2:])[idx]  # noqa: E731
        with network_autocast(self):
            cond = self.condition(flat(task_tokens), flat(camera))
            weight_maps = torch.cat([self.unet(m, c) for m, c in
                                     zip(flat(maps).split(UNET_CHUNK), cond.split(UNET_CHUNK))])  # (n, 2, S, S)

        def logits(mlp: nn.Module, channel: int) -> torch.Tensor:  # (B, V, K), 0 where masked
            with network_autocast(self):
                out = mlp(weight_maps[:, channel].flatten(1)).float()
            return out.new_zeros(b * v, out.shape[1]).index_copy(0, idx, out).reshape(b, v, -1)

        return logits(self.mlp_betas, 0), logits(self.mlp_expression, 1)

    def mix(self, logits_betas: torch.Tensor, logits_expression: torch.Tensor, betas: torch.Tensor,
            expression: torch.Tensor, mask: torch.Tensor) -> SrnOutput:
        """Weights (masked softmax over views of the logits) and the fused betas / expression.
        logits_* and betas (B, V, NB), expression (B, V, NE); mask (B, V) bool."""
        if betas.shape[-1] != self.num_betas or expression.shape[-1] != self.num_expression:
            raise ValueError(f"SRN: got {betas.shape[-1]} betas and {expression.shape[-1]} expression coefficients, "
                             f"expected {self.num_betas} and {self.num_expression}")
        wb, we = normalise_scores(logits_betas, mask), normalise_scores(logits_expression, mask)
        return SrnOutput(betas_weights=wb, expression_weights=we, betas=mix_vectors(betas, wb),
                         expression=mix_vectors(expression, we))

    def forward(self, maps: torch.Tensor, task_tokens: torch.Tensor, camera: torch.Tensor, betas: torch.Tensor,
                expression: torch.Tensor, mask: torch.Tensor) -> SrnOutput:
        """maps (B, V, 6, S, S); task_tokens (B, V, T, D); camera (B, V, 3); betas (B, V, NB);
        expression (B, V, NE); mask (B, V) bool."""
        return self.mix(*self.logits(maps, task_tokens, camera, mask), betas, expression, mask)
