"""Products with a constant matrix of the model (blend shapes, skinning weights) on the fastest kernel.

At small batches, torch.matmul on CPU (MKL) streams a wide matrix well below the memory bandwidth:
(4 x 506) @ (506 x 31,425) float32, the SMPL-X blend shapes with pose correctives, takes ~5 ms on
one thread, where oneDNN with the matrix prepacked once takes ~2 ms (reading the matrix once: ~1.3 ms).
So the model keeps each matrix dense (any device and dtype, and gradients) and, where oneDNN applies
(CPU, float32), a prepacked copy for the forward product. Results are float32 sums like matmul's.
"""

from __future__ import annotations

from typing import Optional

import torch

# The batch size oneDNN chooses its blocking for; hints 4..64 time alike at batches 1..16.
_BATCH_HINT = 16


def _packed_linear(x: torch.Tensor, packed: torch.Tensor, bias: Optional[torch.Tensor]) -> torch.Tensor:
    return torch.ops.mkldnn._linear_pointwise(x, packed, bias, "none", [], "")


def pack(weight: torch.Tensor) -> Optional[torch.Tensor]:
    """A oneDNN-prepacked copy of weight (K, N) for fixed_product, or None where that kernel does not
    apply: not a non-empty CPU float32 matrix, oneDNN missing or switched off
    (torch.backends.mkldnn.enabled), or a probe product that differs from torch.matmul."""
    if (weight.device.type != "cpu" or weight.dtype != torch.float32 or weight.numel() == 0
            or not torch.backends.mkldnn.is_available() or not torch.backends.mkldnn.enabled):
        return None
    weight = weight.detach()
    try:
        packed = torch.ops.mkldnn._reorder_linear_weight(weight.T, _BATCH_HINT)
        probe = torch.linspace(-1.0, 1.0, 3 * weight.shape[0], dtype=weight.dtype).reshape(3, -1)
        got, want = _packed_linear(probe, packed, None), probe @ weight
    except (AttributeError, RuntimeError):  # a torch build without these oneDNN ops
        return None
    return packed if torch.allclose(got, want, rtol=1e-4, atol=1e-5 * float(want.abs().max())) else None


class _PackedProduct(torch.autograd.Function):
    """x @ weight + bias through the packed copy; the gradient w.r.t. x through the dense weight."""

    @staticmethod
    def forward(x: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor],
                packed: torch.Tensor) -> torch.Tensor:
        return _packed_linear(x, packed, bias)

    @staticmethod
    def setup_context(ctx, inputs: tuple, output: torch.Tensor) -> None:  # separate: torch.func works
        ctx.save_for_backward(inputs[1])

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        (weight,) = ctx.saved_tensors
        return grad @ weight.T, None, None, None


def fixed_product(x: torch.Tensor, weight: torch.Tensor, packed: Optional[torch.Tensor],
                  bias: Optional[torch.Tensor] = None) -> torch.Tensor:
    """x (M, K) @ weight (K, N) + bias (N,) -> (M, N), differentiable w.r.t. x (weight and bias are
    constants). packed: pack(weight), or None for torch.addmm / matmul."""
    if packed is None or x.device.type != "cpu" or x.dtype != torch.float32:
        return x @ weight if bias is None else torch.addmm(bias, x, weight)
    return _PackedProduct.apply(x.contiguous(), weight, bias, packed)
