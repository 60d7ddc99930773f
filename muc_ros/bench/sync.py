"""Synchroniser throughput: muc_ros.sync against the Python message_filters algorithm, same streams.

The baseline is a faithful re-implementation of message_filters' Python ApproximateTimeSynchronizer
(per-input dict stamp -> message capped at queue_size; on each arrival, for every other input the
stamps within slop; the first combination in product order whose spread is within slop fires) -
the package itself is not available as a wheel. Both see N cameras at 30 Hz, stamps jittered by
+-3 ms, slop 10 ms, queue size 10.
"""

from __future__ import annotations

import itertools
import random
import time
from typing import Dict, List, Tuple

from muc_ros.eval.timing import BenchRow
from muc_ros.sync import ApproximateTimeSynchronizer

MS = 1_000_000
SLOP_NS = 10 * MS
QUEUE = 10


def camera_stream(num: int, frames: int, seed: int = 0) -> List[Tuple[int, int, int]]:
    """(arrival ns, camera, stamp ns) in arrival order: 30 Hz, +-3 ms jitter, 0.5..8 ms delivery delay."""
    rng = random.Random(seed)
    events = []
    for k in range(frames):
        for c in range(num):
            stamp = 10**9 + k * 33_333_333 + int(rng.uniform(-3, 3) * MS)
            events.append((stamp + int(rng.uniform(0.5, 8) * MS), c, stamp))
    return sorted(events)


class MessageFiltersPython:
    """message_filters.ApproximateTimeSynchronizer's algorithm (Python version), on integer stamps."""

    def __init__(self, num: int, slop_ns: int, queue_size: int, callback):
        self.queues: List[Dict[int, object]] = [{} for _ in range(num)]
        self.slop_ns, self.queue_size, self.callback = slop_ns, queue_size, callback

    def add(self, i: int, stamp: int, msg: object) -> None:
        q = self.queues[i]
        q[stamp] = msg
        while len(q) > self.queue_size:
            del q[min(q)]
        others = [j for j in range(len(self.queues)) if j != i]
        candidates = [[t for t in self.queues[j] if abs(t - stamp) <= self.slop_ns] for j in others]
        for combo in itertools.product(*candidates):
            stamps = (stamp,) + combo
            if max(stamps) - min(stamps) <= self.slop_ns:
                msgs = [msg] + [self.queues[j][t] for j, t in zip(others, combo)]
                del q[stamp]
                for j, t in zip(others, combo):
                    del self.queues[j][t]
                self.callback(msgs)
                return


def _rate(run, events) -> Tuple[float, int]:
    t0 = time.perf_counter()
    sets = run(events)
    return len(events) / (time.perf_counter() - t0), sets


def run(quick: bool) -> List[BenchRow]:
    rows = []
    frames = 300 if quick else 3000
    for num in (4, 8):
        events = camera_stream(num, frames)

        def ours(evts, num=num):
            out = []
            sync = ApproximateTimeSynchronizer([f"c{i}" for i in range(num)], SLOP_NS, QUEUE, num, None, out.append,
                                               inter_message_lower_bound_ns=25 * MS)
            for arrival, c, stamp in evts:
                sync.add(f"c{c}", stamp, None, arrival)
            return len(out)

        def baseline(evts, num=num):
            out = []
            sync = MessageFiltersPython(num, SLOP_NS, QUEUE, out.append)
            for _, c, stamp in evts:
                sync.add(c, stamp, None)
            return len(out)

        ours(events[:400])  # warm-up
        baseline(events[:400])
        ours_rate, ours_sets = _rate(ours, events)
        base_rate, base_sets = _rate(baseline, events)
        rows.append(BenchRow(
            "sync", f"{num} cameras at 30 Hz, jitter 3 ms: time per message", 1e6 / ours_rate, "us",
            baseline=1e6 / base_rate, baseline_name="message_filters Python algorithm",
            target=f"<< {1e6 / (30 * num):.0f} us (real time)",
            note=f"{ours_rate / 1e3:.0f} k msg/s; sets {ours_sets} (baseline {base_sets}) of {frames} frames; "
                 f"ours also proves optimality, keeps order and emits partial sets; one thread, no torch"))
    return rows
