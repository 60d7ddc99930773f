"""The bag time of a playback at any wall time (`muc-ros bag play --clock`), without rclpy.

Message i of a pass that began at wall time w0 with bag time b0 goes out at w0 + (t_i - b0) / rate;
between messages the clock runs on at the same rate, so /clock published at a fixed frequency is
smooth (rosbag2's TimeControllerClock). Before the first pass it reads the bag's start time.
"""

from __future__ import annotations

import threading
from typing import Optional

NS_PER_S = 1_000_000_000


class PlaybackClock:
    """Thread-safe: the play loop calls start_pass(), a publisher thread reads now_ns()."""

    def __init__(self, start_ns: int, rate: float):
        if not rate > 0:
            raise ValueError(f"rate: got {rate}, expected > 0")
        self.rate = rate
        self._lock = threading.Lock()
        self._bag0 = int(start_ns)
        self._wall0: Optional[float] = None

    def start_pass(self, bag_ns: int, wall_s: float) -> None:
        """A pass (the first, or a loop's next) begins at bag time bag_ns, now (wall_s, monotonic seconds)."""
        with self._lock:
            self._bag0, self._wall0 = int(bag_ns), wall_s

    def due_wall_s(self, bag_ns: int) -> float:
        """The wall time (monotonic seconds) at which bag time bag_ns comes in this pass."""
        with self._lock:
            if self._wall0 is None:
                raise RuntimeError("due_wall_s before start_pass")
            return self._wall0 + (bag_ns - self._bag0) / NS_PER_S / self.rate

    def now_ns(self, wall_s: float) -> int:
        """The bag time at wall time wall_s (the pass's start before it has begun)."""
        with self._lock:
            if self._wall0 is None or wall_s <= self._wall0:
                return self._bag0
            return self._bag0 + int(round((wall_s - self._wall0) * self.rate * NS_PER_S))
