"""MCAP chunks compressed at the zstd level rosbag2 writes, not at the mcap Python library's.

rosbag2's MCAP storage writes through the MCAP C++ library, whose Default compression level is
zstd level 1. The mcap Python Writer (1.6.0) calls `zstandard.compress(chunk)`, i.e. level 3, and
has no option for the level; level 3 costs about 1.5x the CPU of level 1 for ~7 % smaller
replay outputs (measured on `muc-ros replay` outputs, whose markers dominate).

install() puts a stand-in for the zstandard module into mcap.writer. Its compress() uses the level
of the calling thread's innermost `compression_level(n)` block, and zstandard's own default outside
one, so every other mcap Writer in the process compresses as before.
"""

from __future__ import annotations

import contextlib
import threading
from types import ModuleType
from typing import Any, Iterator

import mcap.writer
import zstandard

#: the MCAP C++ writer's CompressionLevel::Default for zstd (what rosbag2 records with)
ROSBAG2_ZSTD_LEVEL = 1

_local = threading.local()


class _LevelledZstandard:
    """zstandard as mcap.writer sees it: compress() at the calling thread's level, all else forwarded."""

    def __init__(self, module: ModuleType):
        self._module = module

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)

    def compress(self, data: bytes) -> bytes:
        level = getattr(_local, "level", None)
        if level is None:
            return self._module.compress(data)
        return self._module.ZstdCompressor(level=level).compress(data)


def install() -> None:
    """Route mcap.writer's chunk compression through compression_level (idempotent)."""
    if not isinstance(mcap.writer.zstandard, _LevelledZstandard):
        mcap.writer.zstandard = _LevelledZstandard(zstandard)


@contextlib.contextmanager
def compression_level(level: int) -> Iterator[None]:
    """zstd chunks that mcap Writers finish on this thread inside the block use `level`."""
    install()
    previous = getattr(_local, "level", None)
    _local.level = level
    try:
        yield
    finally:
        _local.level = previous
