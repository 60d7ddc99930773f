"""Numeric precision of the fusion networks (JRN MLPs, SRN U-Net and MLPs) on the CPU.

"bfloat16" runs their linear, convolution and attention products through oneDNN's bf16 kernels
(torch.autocast on CPU: AMX tiles or AVX-512 BF16 where the CPU has them), with float32 inputs and
float32 outputs: scores, softmax over views, rotation mixing and the body layer stay float32. On a
CPU without native bf16 the same code runs emulated and slower than float32, so "auto" picks
bfloat16 only where the CPU has AMX-BF16 or AVX-512 BF16.
"""

from __future__ import annotations

import contextlib
from typing import ContextManager

import torch

PRECISIONS = ("auto", "float32", "bfloat16")
_CPU_FLAGS = ("amx_bf16", "avx512_bf16")


def native_bf16() -> bool:
    """Whether this CPU computes bf16 products natively (AMX-BF16 or AVX-512 BF16)."""
    try:
        return bool(torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported())
    except AttributeError:  # a torch without these probes: read the kernel's CPU flags
        try:
            with open("/proc/cpuinfo", encoding="utf-8") as f:
                flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
        except OSError:
            return False
        return any(flag in flags for flag in _CPU_FLAGS)


def resolve_precision(precision: str) -> str:
    """'auto' -> 'bfloat16' where native_bf16(), else 'float32'; the others as given."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision: got {precision!r}, allowed: {', '.join(PRECISIONS)}")
    if precision == "auto":
        return "bfloat16" if native_bf16() else "float32"
    return precision


def network_autocast(module: torch.nn.Module) -> ContextManager:
    """The context a network's products run in: CPU bf16 autocast when module.precision is 'bfloat16'
    (set by MucFusion.set_precision), else nothing. Cast its outputs back with .float()."""
    if getattr(module, "precision", "float32") == "bfloat16":
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()
