"""Products with a constant matrix of the model (blend shapes, skinning weights) on the kernel that is
fastest on this CPU at this batch size, chosen by measurement at first use.

Which kernel streams a wide matrix fastest at small batches depends on the CPU and its libraries:
(4 x 506) @ (506 x 31,425) float32, the SMPL-X blend shapes with pose correctives, runs ~1.7x faster
on the AMD EPYC (AVX2) of the development machine through oneDNN with the matrix prepacked than
through MKL's sgemm, about as fast at batch 1, and MKL is ~4x faster for the embedded model's 20-row
blend matrix; on an Intel Xeon (AVX-512) the always-oneDNN layer lost most of its lead over smplx.
So a FixedProduct keeps the matrix dense (any device and dtype, and gradients) and, on CPU float32,
times the candidates the first time it meets a batch size (sizes bucketed by powers of two):

    "onednn"  oneDNN's linear with a prepacked copy of the matrix (a second copy in memory)
    "mkl"     torch.addmm on the dense matrix (MKL in the torch wheels): the matrix is kept once

One warm-up call and five interleaved rounds of each, the best round counts; the fastest wins (the
one-copy kernel unless the packed one is 5 % faster). The choice is cached per process by (matrix
shape, batch bucket, torch threads), so every model of the same size shares it; the packed copy is
held only while some batch size uses it. Both kernels give float32 sums of the same products (they
differ at rounding: pin one with MUC_ROS_BODY_KERNEL=onednn|mkl for bit-identical results across
processes).
"""

from __future__ import annotations

import os
import threading
import time
from typing import Dict, Optional, Tuple

import torch

# The batch size oneDNN chooses its blocking for; hints 4..64 time alike at batches 1..16.
_BATCH_HINT = 16
KERNELS = ("onednn", "mkl")
#: environment variable that pins the kernel ('auto' or unset: measure)
KERNEL_ENV = "MUC_ROS_BODY_KERNEL"
#: timed rounds per candidate (after one warm-up call each); the best round counts
_ROUNDS = 5
#: the packed kernel must be this much faster to be worth its second copy of the matrix
_PACKED_MARGIN = 0.95

_lock = threading.Lock()
#: (K, N, has bias, batch bucket, torch threads) -> kernel name, for every FixedProduct of the process
_CHOSEN: Dict[Tuple[int, int, bool, int, int], str] = {}


def _packed_linear(x: torch.Tensor, packed: torch.Tensor, bias: Optional[torch.Tensor]) -> torch.Tensor:
    return torch.ops.mkldnn._linear_pointwise(x, packed, bias, "none", [], "")


def pack(weight: torch.Tensor) -> Optional[torch.Tensor]:
    """A oneDNN-prepacked copy of weight (K, N) for the "onednn" kernel, or None where that kernel does
    not apply: not a non-empty CPU float32 matrix, oneDNN missing or switched off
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


def batch_bucket(rows: int) -> int:
    """The power of two >= rows: batch sizes that share one kernel choice."""
    return 1 << max(0, rows - 1).bit_length()


def _pinned_kernel() -> Optional[str]:
    value = os.environ.get(KERNEL_ENV, "auto").strip().lower() or "auto"
    if value != "auto" and value not in KERNELS:
        raise ValueError(f"{KERNEL_ENV}: got {value!r}, allowed: auto, {', '.join(KERNELS)}")
    return None if value == "auto" else value


class FixedProduct:
    """x (M, K) @ weight (K, N) + bias (N,) -> (M, N), differentiable w.r.t. x (weight and bias are
    constants), on the kernel measured fastest for this CPU and M (see the module docstring).

    kernel: 'auto' (measure; MUC_ROS_BODY_KERNEL pins it), or 'onednn' / 'mkl' to force one (where
    'onednn' does not apply, 'mkl' runs). Off CPU float32, plain addmm / matmul.
    """

    def __init__(self, weight: torch.Tensor, bias: Optional[torch.Tensor] = None, kernel: str = "auto"):
        if kernel != "auto" and kernel not in KERNELS:
            raise ValueError(f"kernel: got {kernel!r}, allowed: auto, {', '.join(KERNELS)}")
        self.weight, self.bias = weight, bias
        self._kernel = kernel if kernel != "auto" else _pinned_kernel()
        self._fast = weight.device.type == "cpu" and weight.dtype == torch.float32 and weight.numel() > 0
        self._packed: Optional[torch.Tensor] = None
        self._can_pack = self._fast
        self._chosen: Dict[Tuple[int, int], str] = {}  # (batch bucket, torch threads) -> kernel

    @property
    def kernels(self) -> Dict[int, str]:
        """The kernel used per batch bucket so far at the current torch threads, e.g. {1: 'onednn', 8: 'mkl'}."""
        threads = torch.get_num_threads()
        return {bucket: k for (bucket, t), k in sorted(self._chosen.items()) if t == threads}

    @property
    def holds_packed_copy(self) -> bool:
        """Whether a second (oneDNN-packed) copy of the matrix is held now."""
        return self._packed is not None

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if not self._fast or x.device.type != "cpu" or x.dtype != torch.float32:
            return fixed_product(x, self.weight, None, self.bias)
        where = (batch_bucket(x.shape[0]), torch.get_num_threads())
        kernel = self._chosen.get(where) or self._choose(where, x)
        return fixed_product(x, self.weight, self._packed if kernel == "onednn" else None, self.bias)

    def _packed_copy(self) -> Optional[torch.Tensor]:
        if self._packed is None and self._can_pack:
            self._packed = pack(self.weight)
            self._can_pack = self._packed is not None
        return self._packed

    def _choose(self, where: Tuple[int, int], x: torch.Tensor) -> str:
        with _lock:
            key = (*self.weight.shape, self.bias is not None, *where)
            kernel = self._kernel or _CHOSEN.get(key)
            if kernel is None:
                kernel = self._measure(x.detach().contiguous())
                _CHOSEN[key] = kernel
            if kernel == "onednn" and self._packed_copy() is None:
                kernel = "mkl"
            self._chosen[where] = kernel
            if self._packed is not None and "onednn" not in self._chosen.values():
                self._packed = None  # one copy of the matrix is enough for what runs
            return kernel

    def _measure(self, x: torch.Tensor) -> str:
        """The fastest kernel for inputs like x, timed in interleaved rounds (best round each)."""
        packed = self._packed_copy()
        if packed is None:
            return "mkl"
        runs = {"onednn": lambda: _packed_linear(x, packed, self.bias),
                "mkl": lambda: fixed_product(x, self.weight, None, self.bias)}
        best = {name: float("inf") for name in runs}
        with torch.no_grad():
            for name, run in runs.items():
                run()  # warm-up: oneDNN creates its primitive, caches fill
            for _ in range(_ROUNDS):
                for name, run in runs.items():
                    t0 = time.perf_counter()
                    run()
                    best[name] = min(best[name], time.perf_counter() - t0)
        return "onednn" if best["onednn"] < _PACKED_MARGIN * best["mkl"] else "mkl"


def fixed_product(x: torch.Tensor, weight: torch.Tensor, packed: Optional[torch.Tensor],
                  bias: Optional[torch.Tensor] = None) -> torch.Tensor:
    """x (M, K) @ weight (K, N) + bias (N,) -> (M, N) through a given packed copy (pack(weight)), or
    torch.addmm / matmul when packed is None; differentiable w.r.t. x."""
    if packed is None or x.device.type != "cpu" or x.dtype != torch.float32:
        return x @ weight if bias is None else torch.addmm(bias, x, weight)
    return _PackedProduct.apply(x.contiguous(), weight, bias, packed)
