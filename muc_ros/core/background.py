"""Run calls in order on one worker thread, so the caller can go on computing.

`muc-ros replay` writes its output bag through it: marker building, CDR serialisation, zstd
compression and CRCs (numpy, zstd and zlib release the GIL) then overlap with the fusion of the
next sets on the other core.
"""

from __future__ import annotations

import queue
import threading
from typing import Any, Callable, Optional

_STOP = object()


class BackgroundCalls:
    """fn(*args) for every submit(fn, *args), in submission order, on one daemon thread.

    At most `max_pending` calls wait (submit blocks beyond that, bounding memory). The first
    exception stops further calls; submit and close raise it in the caller's thread.
    """

    def __init__(self, max_pending: int = 64, name: str = "background-calls"):
        if max_pending < 1:
            raise ValueError(f"max_pending: got {max_pending}, expected >= 1")
        self._queue: "queue.Queue[Any]" = queue.Queue(maxsize=max_pending)
        self._error: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._drain, name=name, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while True:
            call = self._queue.get()
            if call is _STOP:
                return
            if self._error is None:
                fn, args = call
                try:
                    fn(*args)
                except BaseException as exc:  # handed to the caller's thread by submit / close
                    self._error = exc

    def _raise_error(self) -> None:
        if self._error is not None:
            raise self._error

    def submit(self, fn: Callable[..., Any], *args: Any) -> None:
        """Queue fn(*args); raises the error of an earlier call, if any."""
        self._raise_error()
        self._queue.put((fn, args))

    def close(self) -> None:
        """Wait for every queued call; raises the first error, if any."""
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join()
        self._raise_error()
