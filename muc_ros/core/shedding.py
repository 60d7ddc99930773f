"""Load shedding for the live node: a short queue of work on one thread that drops the oldest when full.

The live fusion node receives views on its executor thread and fuses completed sets here, so a slow
or stalled fusion never holds up the reception (the DDS queues drain at decoding speed) and a burst
never leaves a backlog behind it: at most `depth` sets wait, and when another set completes the
oldest waiting one is dropped (counted by the caller's on_drop), as a KEEP_LAST queue does.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any, Callable, Deque, List


class SheddingWorker:
    """handle(item) for every put(item), in order, on one daemon thread; at most `depth` items wait.

    put() on a full queue hands the oldest waiting item to on_drop(item) (on the caller's thread).
    `lock` is held while handle() runs: hold it to change what handle() reads (e.g. reset state).
    handle() must not raise (exceptions are the caller's to count); one that does is re-raised by close().
    """

    def __init__(self, handle: Callable[[Any], None], on_drop: Callable[[Any], None], depth: int,
                 name: str = "shedding-worker"):
        if depth < 1:
            raise ValueError(f"depth: got {depth}, expected >= 1")
        self.depth = depth
        self.lock = threading.Lock()
        self._handle, self._on_drop = handle, on_drop
        self._items: Deque[Any] = deque()
        self._ready = threading.Condition()
        self._busy = False
        self._stopped = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, item: Any) -> None:
        with self._ready:
            dropped = self._items.popleft() if len(self._items) >= self.depth else None
            self._items.append(item)
            self._ready.notify()
        if dropped is not None:
            self._on_drop(dropped)

    def clear(self) -> List[Any]:
        """Take every waiting item out (returned, not handled)."""
        with self._ready:
            items, self._items = list(self._items), deque()
        return items

    def waiting(self) -> int:
        with self._ready:
            return len(self._items)

    def drain(self, timeout_s: float = 10.0) -> bool:
        """Wait until nothing waits and nothing runs; False on timeout."""
        with self._ready:
            return self._ready.wait_for(lambda: not self._items and not self._busy, timeout_s)

    def close(self) -> None:
        """Handle what waits, then stop the thread; re-raises an exception handle() let through."""
        with self._ready:
            self._stopped = True
            self._ready.notify_all()
        self._thread.join()
        if self._error is not None:
            raise self._error

    def _run(self) -> None:
        while True:
            with self._ready:
                self._ready.wait_for(lambda: self._items or self._stopped)
                if not self._items:
                    return
                item = self._items.popleft()
                self._busy = True
            try:
                with self.lock:
                    self._handle(item)
            except BaseException as exc:  # noqa: BLE001 -- kept for close(); the worker goes on
                self._error = self._error or exc
            finally:
                with self._ready:
                    self._busy = False
                    self._ready.notify_all()
