"""The SMPLer-X backbone: a ViTPose-style ViT with 31 learned task tokens.

State-dict names follow the official backbone (patch_embed.proj, pos_embed, task_tokens,
blocks.N.{norm1,attn.qkv,attn.proj,norm2,mlp.fc1,mlp.fc2}, last_norm). Inference only: drop path
and dropout are identities at test time, so they are not modelled.
"""

from __future__ import annotations

from typing import Tuple

import torch
import torch.nn as nn
import torch.nn.functional as F

from muc_ros.encoder.smplerx import config as C


class PatchEmbed(nn.Module):
    """(B, 3, 256, 192) -> (B, 192, D) patch tokens and the (16, 12) grid (kernel 16, stride 16, padding 2)."""

    def __init__(self, embed_dim: int):
        super().__init__()
        self.proj = nn.Conv2d(3, embed_dim, kernel_size=C.PATCH_SIZE, stride=C.PATCH_SIZE, padding=C.PATCH_PADDING)

    def forward(self, x: torch.Tensor) -> Tuple[torch.Tensor, Tuple[int, int]]:
        x = self.proj(x)
        grid = (x.shape[2], x.shape[3])
        return x.flatten(2).transpose(1, 2), grid


class Attention(nn.Module):
    """Multi-head self-attention with one fused qkv projection (bias on)."""

    def __init__(self, dim: int, num_heads: int):
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, dim * 3, bias=True)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        qkv = self.qkv(x).reshape(b, n, 3, self.num_heads, d // self.num_heads).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])  # scale = head_dim ** -0.5
        return self.proj(out.transpose(1, 2).reshape(b, n, d))


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    """Pre-norm transformer block: x + attn(norm1(x)), then x + mlp(norm2(x))."""

    def __init__(self, dim: int, num_heads: int, mlp_hidden: int):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=C.LAYERNORM_EPS)
        self.attn = Attention(dim, num_heads)
        self.norm2 = nn.LayerNorm(dim, eps=C.LAYERNORM_EPS)
        self.mlp = Mlp(dim, mlp_hidden)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class ViT(nn.Module):
    """Body crop (B, 3, 256, 192), RGB in [0, 1] -> image features (B, D, 16, 12) and task tokens (B, 31, D).

    The positional embedding has a class-token slot (193 entries); SMPLer-X adds that slot to every
    patch token and gives the task tokens no positional embedding at all.
    """

    def __init__(self, size: C.SmplerXSize):
        super().__init__()
        d = size.embed_dim
        self.task_tokens = nn.Parameter(torch.zeros(1, C.NUM_TASK_TOKENS, d))
        self.pos_embed = nn.Parameter(torch.zeros(1, C.NUM_PATCHES + 1, d))
        self.patch_embed = PatchEmbed(d)
        self.blocks = nn.ModuleList(Block(d, size.num_heads, size.mlp_hidden) for _ in range(size.depth))
        self.last_norm = nn.LayerNorm(d, eps=C.LAYERNORM_EPS)

    def forward(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        b = x.shape[0]
        x, (hp, wp) = self.patch_embed(x)
        x = x + self.pos_embed[:, 1:] + self.pos_embed[:, :1]
        x = torch.cat((self.task_tokens.expand(b, -1, -1), x), dim=1)
        for block in self.blocks:
            x = block(x)
        x = self.last_norm(x)
        tokens = x[:, : C.NUM_TASK_TOKENS]
        feat = x[:, C.NUM_TASK_TOKENS :].transpose(1, 2).reshape(b, -1, hp, wp)
        return feat, tokens
