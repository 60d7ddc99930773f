"""Shared pieces of the landmark fits: Kabsch rotations and one batched Levenberg-Marquardt loop (the
SO(3) maps they use live in muc_ros.geometry.rotations).

The body (fitting.py), hand (hands.py) and face (face.py) fits all minimise a sum of squared
residuals over a batch of independent samples with a fixed number of damped Gauss-Newton steps:
every sample's normal equations are solved in one batched call, and a step is kept only where it
lowers that sample's cost (per-sample damping). A fixed iteration count makes every fit cost the
same each frame and deterministic for the same input. The last candidate is evaluated without its
Jacobian (nothing solves with it), so n iterations cost n Jacobians and n + 1 residual evaluations.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence, Tuple

import torch

#: residuals (B, R), Jacobian (B, R, N) or None when not asked for, and extra per-sample tensors
#: (batch first) worth keeping
Evaluation = Tuple[torch.Tensor, Optional[torch.Tensor], Tuple[torch.Tensor, ...]]
EYE3 = torch.eye(3)


def det3(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (...,) determinants as the triple product of the rows (an LU costs far more
    at this size)."""
    return (torch.linalg.cross(m[..., 0, :], m[..., 1, :]) * m[..., 2, :]).sum(-1)


def kabsch_rotation(cov: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The proper rotation R maximising trace(R^T cov), cov (..., 3, 3) = sum_i w_i target_i source_i^T
    (Kabsch / Umeyama): R (..., 3, 3), the singular values of cov (..., 3) and the signs d (..., 3),
    (1, 1, det(U V^T)), with R = U diag(d) V^T."""
    u, sv, vh = torch.linalg.svd(cov)
    sign = torch.sign(det3(u) * det3(vh))
    ones = torch.ones_like(sign)
    d = torch.stack([ones, ones, sign], -1)
    return (u * d[..., None, :]) @ vh, sv, d


def set_diagonal_blocks(out: torch.Tensor, blocks: torch.Tensor) -> None:
    """Write blocks (B, n, 3, 3) on the block diagonal of out (B, 3n, 3n), in place (out may be a
    view into a Jacobian; what lies off the diagonal blocks is left as it is)."""
    n = blocks.shape[1]
    idx = torch.arange(n)
    out.unflatten(1, (n, 3)).unflatten(3, (n, 3))[:, idx, :, idx, :] = blocks.transpose(0, 1)


def pick(better: torch.Tensor, new: torch.Tensor, old: torch.Tensor) -> torch.Tensor:
    """Per sample: `new` where better (B,) is true, else `old` (any batch-first shape)."""
    return torch.where(better.reshape((-1,) + (1,) * (new.dim() - 1)), new, old)


def levenberg_marquardt(
    state: Sequence[torch.Tensor],
    evaluate: Callable[[Sequence[torch.Tensor], bool], Evaluation],
    apply: Callable[[Sequence[torch.Tensor], torch.Tensor], Sequence[torch.Tensor]],
    iterations: int,
    initial_damping: float = 1e-3,
) -> Tuple[Tuple[torch.Tensor, ...], torch.Tensor, Tuple[torch.Tensor, ...]]:
    """Batched LM from `state` (tensors, batch first): evaluate(state, jacobian) -> (residuals,
    Jacobian or None when jacobian is False, extras), apply(state, step (B, N)) -> state. Returns
    the final state, its residuals (B, R) and extras."""
    state = tuple(state)
    residuals, jac, extras = evaluate(state, iterations > 0)
    cost = (residuals * residuals).sum(1)
    damping = torch.full((residuals.shape[0], 1, 1), initial_damping)
    for it in range(iterations):
        jt = jac.transpose(1, 2)
        hessian = jt @ jac
        # Marquardt's scaling plus a unit floor: H + damping (diag(H) + I)
        hessian.diagonal(dim1=1, dim2=2).mul_(1.0 + damping[..., 0]).add_(damping[..., 0])
        step = torch.linalg.solve(hessian, -(jt @ residuals[..., None]))[..., 0]
        candidate = tuple(apply(state, step))
        last = it == iterations - 1
        cand_res, cand_jac, cand_extras = evaluate(candidate, not last)
        cand_cost = (cand_res * cand_res).sum(1)
        better = cand_cost < cost
        state = tuple(pick(better, new, old) for new, old in zip(candidate, state))
        residuals, cost = pick(better, cand_res, residuals), pick(better, cand_cost, cost)
        extras = tuple(pick(better, new, old) for new, old in zip(cand_extras, extras))
        if not last:
            jac = pick(better, cand_jac, jac)
            damping = torch.where(better[:, None, None], damping * 0.3, damping * 10.0).clamp(1e-7, 1e4)
    return state, residuals, extras
