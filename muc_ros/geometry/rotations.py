"""Rotation conversions in torch, batched over any leading dimensions.

Axis-angle vectors are (..., 3) in radians (direction = axis, norm = angle); matrices (..., 3, 3);
unit quaternions (..., 4) as (w, x, y, z).
"""

from __future__ import annotations

import torch

_EPS = 1e-8


def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle, radians -> (..., 3, 3) rotation matrices (Rodrigues, stable at 0)."""
    angle_sq = (aa * aa).sum(-1, keepdim=True)
    angle = torch.sqrt(angle_sq + _EPS * _EPS)
    # sin(a)/a and (1-cos(a))/a^2 with Taylor fallbacks near zero
    small = angle_sq < 1e-6
    sinc = torch.where(small, 1.0 - angle_sq / 6.0, torch.sin(angle) / angle)
    cosc = torch.where(small, 0.5 - angle_sq / 24.0, (1.0 - torch.cos(angle)) / (angle * angle))
    x, y, z = aa.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(aa.shape[:-1] + (3, 3))
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand(k.shape)
    return eye + sinc[..., None] * k + cosc[..., None] * (k @ k)


def axis_angle_to_quaternion(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle, radians -> (..., 4) unit quaternion (w, x, y, z), w >= 0 for angle <= pi."""
    angle_sq = (aa * aa).sum(-1, keepdim=True)
    half = 0.5 * torch.sqrt(angle_sq + _EPS * _EPS)
    small = angle_sq < 1e-6
    # sin(angle/2)/angle
    scale = torch.where(small, 0.5 - angle_sq / 48.0, torch.sin(half) / (2.0 * half))
    return torch.cat([torch.cos(half), aa * scale], -1)


def quaternion_to_axis_angle(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternion (w, x, y, z), any norm > 0 -> (..., 3) axis-angle with angle in [0, pi]."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    q = torch.where(q[..., :1] < 0, -q, q)
    w, xyz = q[..., :1], q[..., 1:]
    sin_half = xyz.norm(dim=-1, keepdim=True)
    half = torch.atan2(sin_half, w)
    small = sin_half < 1e-6
    # angle / sin(angle/2) = 2 * half / sin(half), -> 2 near zero
    scale = torch.where(small, 2.0 + (half * half) / 3.0, 2.0 * half / sin_half.clamp_min(_EPS))
    return xyz * scale


def matrix_to_axis_angle(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 3) axis-angle, radians (via quaternions, Shepperd)."""
    return quaternion_to_axis_angle(matrix_to_quaternion(m))


def matrix_to_quaternion(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), numerically stable."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    candidates = torch.stack(
        [
            torch.stack([1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22, m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        -2,
    )  # (..., 4, 4): row i is 4 * q * q_i (before normalising), best conditioned where q_i is largest
    diag = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = diag.argmax(-1)
    q = torch.gather(candidates, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def geodesic_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(...,) angle in radians between the rotations given as axis-angle (..., 3)."""
    qa, qb = axis_angle_to_quaternion(a), axis_angle_to_quaternion(b)
    dot = (qa * qb).sum(-1).abs().clamp(max=1.0)
    return 2.0 * torch.acos(dot)
