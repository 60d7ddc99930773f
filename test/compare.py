"""Comparing results that are computed along different paths (batch sizes, processes, CPUs): strings,
integers and shapes exactly, floats to a tolerance, never byte for byte.

torch and numpy pick kernels by CPU (AVX2, AVX-512, ...) and by batch size, so the same sum can be
rounded differently; 1e-5 is far above that rounding (~1e-7 relative in float32) and far below any
change that matters (0.01 mm, 1e-5 rad).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

ATOL = 1e-5
#: fused bodies compared across batch sizes or processes: the consensus-aware fusion's iterative robust
#: steps (Weiszfeld medians, reweighting around the fused rotation) carry last-bit rounding on by
#: ~10x (measured 1.04e-5 rad between batch sizes with ATEN_CPU_CAPABILITY=default); 1e-4 rad
#: (0.006 degrees) is still far below any change that matters
FUSED_ATOL = 1e-4


def assert_close(a: Any, b: Any, where: str = "", atol: float = ATOL) -> None:
    """a and b equal field by field (dataclasses, dicts, sequences); float arrays to `atol`."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), f"{where}: {type(a).__name__} vs {type(b).__name__}"
        for f in dataclasses.fields(a):
            assert_close(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}", atol)
    elif isinstance(a, dict):
        assert sorted(a) == sorted(b), f"{where}: keys {sorted(a)} vs {sorted(b)}"
        for k in a:
            assert_close(a[k], b[k], f"{where}[{k!r}]", atol)
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape and a.dtype == b.dtype, f"{where}: {a.shape} {a.dtype} vs {b.shape} {b.dtype}"
        if np.issubdtype(a.dtype, np.floating):
            np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=where)
        else:
            np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, float):
        assert abs(a - b) <= atol, f"{where}: {a} vs {b}"
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"{where}: {len(a)} vs {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_close(x, y, f"{where}[{i}]", atol)
    else:
        assert a == b, f"{where}: {a!r} vs {b!r}"
