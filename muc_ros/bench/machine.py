"""What a benchmark figure was measured on: CPU model, its vector extensions, the kernels torch uses
there, the environment variables that change them, and the load of the machine.

Speed ratios depend on the CPU (the body layer's product kernels, bf16 units, memory bandwidth),
so every row of bench/RESULTS.md carries `cpu_tag()` and the load when its area ran.
"""

from __future__ import annotations

import os
import platform
from functools import lru_cache
from typing import List, Tuple

#: CPU flags (as /proc/cpuinfo names them) that change which kernels run, widest last
VECTOR_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx_vnni", "avx512f", "avx512bw", "avx512_vnni", "avx512_bf16",
                "amx_tile", "amx_bf16", "amx_int8")
#: environment variables that imitate another CPU's kernels or pin ours (recorded when set)
KERNEL_ENV = ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA", "ATEN_CPU_CAPABILITY", "MKL_ENABLE_INSTRUCTIONS",
              "MUC_ROS_BODY_KERNEL", "OMP_NUM_THREADS")


@lru_cache(maxsize=1)
def _cpuinfo() -> Tuple[str, Tuple[str, ...]]:
    model, flags = platform.processor() or platform.machine(), ()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and model == (platform.processor() or platform.machine()):
                    model = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = tuple(value.split())
    except OSError:
        pass
    return model, flags


def cpu_model() -> str:
    """'AMD EPYC', 'Intel(R) Xeon(R) Platinum 8480+', ... (the platform's processor string off Linux)."""
    return _cpuinfo()[0]


def vector_extensions() -> List[str]:
    """The VECTOR_FLAGS this CPU has, in VECTOR_FLAGS order ([] where /proc/cpuinfo is missing)."""
    flags = set(_cpuinfo()[1])
    return [f for f in VECTOR_FLAGS if f in flags]


def torch_capability() -> str:
    """The ATen kernel level torch picked ('AVX2', 'AVX512', 'DEFAULT', ...)."""
    import torch

    try:
        return str(torch.backends.cpu.get_cpu_capability())
    except AttributeError:
        return "unknown"


def kernel_env() -> List[str]:
    """'NAME=value' for each KERNEL_ENV variable that is set."""
    return [f"{name}={os.environ[name]}" for name in KERNEL_ENV if os.environ.get(name)]


def cpu_tag() -> str:
    """One short cell: model, widest extensions, torch's level and any kernel overrides,
    e.g. 'AMD EPYC; avx2 fma; aten AVX2'."""
    ext = [f for f in vector_extensions() if f not in ("sse4_2", "avx")]
    return "; ".join([cpu_model(), " ".join(ext) or "no AVX2", f"aten {torch_capability()}", *kernel_env()])


def load_note() -> str:
    """'load 3.2 / 2 cores' (1-minute load average), '' where the OS does not say."""
    try:
        return f"load {os.getloadavg()[0]:.1f} / {os.cpu_count()} cores"
    except (AttributeError, OSError):
        return ""
