"""Shared pieces of the landmark fits: SO(3) helpers and one batched Levenberg-Marquardt loop.

The body (fitting.py), hand (hands.py) and face (face.py) fits all minimise a sum of squared
residuals over a batch of independent samples with a fixed number of damped Gauss-Newton steps:
every sample's normal equations are solved in one batched call, and a step is kept only where it
lowers that sample's cost (per-sample damping). A fixed iteration count makes every fit cost the
same each frame and deterministic for the same input.
"""

from __future__ import annotations

from typing import Callable, Sequence, Tuple

import torch

from muc_ros.fusion.rotations import axis_angle_to_matrix

#: residuals (B, R), Jacobian (B, R, N), and extra per-sample tensors (batch first) worth keeping
Evaluation = Tuple[torch.Tensor, torch.Tensor, Tuple[torch.Tensor, ...]]


def skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(v.shape[:-1] + (3, 3))


def swing(current: torch.Tensor, wanted: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) smallest rotations turning direction `current` (..., 3) onto `wanted` (..., 3)."""
    a = current / current.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    b = wanted / wanted.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    cross = torch.cross(a, b, dim=-1)
    angle = torch.atan2(cross.norm(dim=-1, keepdim=True), (a * b).sum(-1, keepdim=True))
    axis = cross / cross.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    return axis_angle_to_matrix(axis * angle)


def inverse_right_jacobian(theta: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3): d log(R exp(d)) / dd at d = 0."""
    angle_sq = (theta * theta).sum(-1, keepdim=True)[..., None]
    angle = angle_sq.clamp_min(1e-12).sqrt()
    small = angle_sq < 1e-6
    safe = torch.where(small, torch.ones_like(angle), angle)
    coeff = torch.where(small, torch.full_like(angle, 1.0 / 12.0),
                        1.0 / safe**2 - (1.0 + torch.cos(safe)) / (2.0 * safe * torch.sin(safe)))
    k = skew(theta)
    return torch.eye(3) + 0.5 * k + coeff * (k @ k)


def block_diag(blocks: torch.Tensor) -> torch.Tensor:
    """(B, n, 3, 3) -> (B, 3n, 3n) block-diagonal."""
    batch, n = blocks.shape[:2]
    out = torch.zeros(batch, n, 3, n, 3)
    idx = torch.arange(n)
    out[:, idx, :, idx, :] = blocks.permute(1, 0, 2, 3)
    return out.reshape(batch, 3 * n, 3 * n)


def pick(better: torch.Tensor, new: torch.Tensor, old: torch.Tensor) -> torch.Tensor:
    """Per sample: `new` where better (B,) is true, else `old` (any batch-first shape)."""
    return torch.where(better.reshape((-1,) + (1,) * (new.dim() - 1)), new, old)


def levenberg_marquardt(
    state: Sequence[torch.Tensor],
    evaluate: Callable[[Sequence[torch.Tensor]], Evaluation],
    apply: Callable[[Sequence[torch.Tensor], torch.Tensor], Sequence[torch.Tensor]],
    iterations: int,
    initial_damping: float = 1e-3,
) -> Tuple[Tuple[torch.Tensor, ...], torch.Tensor, Tuple[torch.Tensor, ...]]:
    """Batched LM from `state` (tensors, batch first): evaluate(state) -> (residuals, Jacobian, extras),
    apply(state, step (B, N)) -> state. Returns the final state, its residuals (B, R) and extras."""
    state = tuple(state)
    residuals, jac, extras = evaluate(state)
    cost = (residuals * residuals).sum(1)
    damping = torch.full((residuals.shape[0], 1), initial_damping)
    eye = torch.eye(jac.shape[2])
    for _ in range(iterations):
        jt = jac.transpose(1, 2)
        hessian = jt @ jac
        diag = torch.diagonal(hessian, dim1=1, dim2=2)
        hessian = hessian + damping[..., None] * (torch.diag_embed(diag) + eye)
        step = torch.linalg.solve(hessian, -(jt @ residuals[..., None]))[..., 0]
        candidate = tuple(apply(state, step))
        cand_res, cand_jac, cand_extras = evaluate(candidate)
        cand_cost = (cand_res * cand_res).sum(1)
        better = cand_cost < cost
        state = tuple(pick(better, new, old) for new, old in zip(candidate, state))
        residuals, jac = pick(better, cand_res, residuals), pick(better, cand_jac, jac)
        cost = pick(better, cand_cost, cost)
        extras = tuple(pick(better, new, old) for new, old in zip(cand_extras, extras))
        damping = torch.where(better[:, None], damping * 0.3, damping * 10.0).clamp(1e-7, 1e4)
    return state, residuals, extras
