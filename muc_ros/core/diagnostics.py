"""Counters, rates, latency percentiles and throttled warnings of a node, as plain data (no rclpy).

The node turns `NodeStats.report()` into diagnostic_msgs/DiagnosticArray (muc_ros.ros.convert).
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Callable, Deque, Dict, List, Optional

import numpy as np

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


@dataclass
class StatusReport:
    """One DiagnosticStatus: level OK/WARN/ERROR, message, key -> value strings."""

    name: str
    hardware_id: str
    level: int
    message: str
    values: Dict[str, str] = field(default_factory=dict)


class RateMeter:
    """Messages per second over the last `window_s` seconds of the clock (ns)."""

    def __init__(self, window_s: float = 2.0):
        self.window_ns = int(window_s * 1e9)
        self._times: Deque[int] = deque()

    def tick(self, now_ns: int) -> None:
        self._times.append(now_ns)
        self._trim(now_ns)

    def rate(self, now_ns: int) -> float:
        self._trim(now_ns)
        return len(self._times) * 1e9 / self.window_ns

    def _trim(self, now_ns: int) -> None:
        while self._times and self._times[0] <= now_ns - self.window_ns:
            self._times.popleft()


class NodeStats:
    """What a node reports: input rate per source, named counters, drops by reason, latency (ms).

    Thread-safe. latency percentiles are over the last `latency_window` samples.
    """

    def __init__(self, node_name: str, latency_window: int = 300):
        self.node_name = node_name
        self._lock = threading.Lock()
        self._rates: Dict[str, RateMeter] = {}
        self.counters: Counter = Counter()
        self.drops: Counter = Counter()
        self.notes: Dict[str, str] = {}
        self._latency: Deque[float] = deque(maxlen=latency_window)

    def expect(self, sources) -> None:
        """Sources to report from the start (a source that never sends shows rate 0, 'silent')."""
        with self._lock:
            for source in sources:
                self._rates.setdefault(source, RateMeter())

    def received(self, source: str, now_ns: int) -> None:
        with self._lock:
            self._rates.setdefault(source, RateMeter()).tick(now_ns)

    def count(self, name: str, n: int = 1) -> None:
        with self._lock:
            self.counters[name] += n

    def drop(self, reason: str, n: int = 1) -> None:
        with self._lock:
            self.drops[reason] += n

    def note(self, key: str, value: str) -> None:
        """A state worth reporting as it is (e.g. where the intrinsics come from), in the output status."""
        with self._lock:
            self.notes[key] = str(value)

    def latency(self, ms: float) -> None:
        with self._lock:
            self._latency.append(float(ms))

    def latency_percentiles(self) -> Optional[tuple]:
        """(p50, p95) in ms, or None before the first sample."""
        with self._lock:
            if not self._latency:
                return None
            p50, p95 = np.percentile(np.asarray(self._latency), [50, 95])
        return float(p50), float(p95)

    def rates(self, now_ns: int) -> Dict[str, float]:
        with self._lock:
            return {name: meter.rate(now_ns) for name, meter in sorted(self._rates.items())}

    def report(self, now_ns: int, extra_drops: Optional[Dict[str, int]] = None) -> List[StatusReport]:
        """Three statuses: inputs (rate per source), output (counters + latency), drops by reason.

        extra_drops: counters kept elsewhere (e.g. the synchroniser's), merged under their own names.
        """
        rates = self.rates(now_ns)
        with self._lock:
            counters = dict(self.counters)
            notes = dict(self.notes)
            drops = Counter(self.drops)
        drops.update(extra_drops or {})
        lat = self.latency_percentiles()
        silent = [name for name, r in rates.items() if r == 0.0]
        inputs = StatusReport(
            f"{self.node_name}: inputs", self.node_name, WARN if silent or not rates else OK,
            ("silent: " + ", ".join(silent)) if silent else ("no input yet" if not rates else "receiving"),
            {f"rate_hz.{name}": f"{r:.2f}" for name, r in rates.items()},
        )
        out_values = {name: str(v) for name, v in sorted(counters.items())}
        out_values.update(sorted(notes.items()))
        if lat is not None:
            out_values.update({"latency_ms.p50": f"{lat[0]:.2f}", "latency_ms.p95": f"{lat[1]:.2f}"})
        output = StatusReport(f"{self.node_name}: output", self.node_name, OK, "ok", out_values)
        total = sum(drops.values())
        dropped = StatusReport(f"{self.node_name}: drops", self.node_name, WARN if total else OK,
                               f"{total} dropped" if total else "none dropped",
                               {f"drops.{reason}": str(n) for reason, n in sorted(drops.items()) if n})
        return [inputs, output, dropped]


class ThrottledLog:
    """Calls log(message) at most once per `period_s` per key; counts what it held back."""

    def __init__(self, log: Callable[[str], None], period_s: float = 5.0,
                 clock_ns: Callable[[], int] = time.monotonic_ns):
        self.log = log
        self.period_ns = int(period_s * 1e9)
        self.clock_ns = clock_ns
        self._last: Dict[str, int] = {}
        self._held: Counter = Counter()
        self._lock = threading.Lock()

    def __call__(self, key: str, message: str) -> bool:
        now = self.clock_ns()
        with self._lock:
            last = self._last.get(key)
            if last is not None and now - last < self.period_ns:
                self._held[key] += 1
                return False
            held = self._held.pop(key, 0)
            self._last[key] = now
        self.log(message + (f" ({held} more like this not shown)" if held else ""))
        return True
