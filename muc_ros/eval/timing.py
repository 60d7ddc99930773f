"""Timing helpers and the row type of `muc-ros bench`: a measured number beside its baseline."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np


@dataclass
class BenchRow:
    """One measured number, with the baseline measured alongside it in the same run.

    ratio = baseline / value for times (higher is better for us), so "2.0x" means twice as fast.
    """

    group: str
    case: str
    value: float
    unit: str
    baseline: Optional[float] = None
    baseline_name: str = ""
    target: str = ""
    note: str = ""
    cpu: str = ""   # what it ran on (muc_ros.bench.machine.cpu_tag), filled in by `muc-ros bench`
    load: str = ""  # the machine's load average while it ran, filled in by `muc-ros bench`

    @property
    def ratio(self) -> Optional[float]:
        if self.baseline is None or self.value == 0:
            return None
        return self.baseline / self.value


def time_ms(fn: Callable[[], object], repeats: int, warmup: int = 2,
            clock: Callable[[], float] = time.perf_counter) -> float:
    """Median time of fn() in milliseconds over `repeats` runs after `warmup` runs, on `clock`
    (wall time by default; time.process_time for the CPU time of this process)."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        samples.append((clock() - t0) * 1e3)
    return float(np.median(samples))
