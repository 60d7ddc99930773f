"""Outputs never replace inputs: the check every command that writes runs before it writes anything.

`check_output(out, inputs)` refuses an output path that is an input, contains one (an output
directory around an input file) or lies inside one (an output inside an input bag directory),
compared after resolving symlinks and by inode, so a link, a bind mount or `a/../a` changes nothing.
A bag directory counts with its files (bag.mcap may itself be a link). `--force` never lifts this:
it replaces an old output, never an input.

`check_replaceable(out)` is what `--force` may replace: an MCAP file, or a directory that holds
nothing but a rosbag2 bag (metadata.yaml, .mcap / .db3 files), so `--out . --force` cannot delete
a working directory.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Iterator, List, Optional, Tuple

#: files a rosbag2 bag directory may hold (what `--force` is allowed to delete with it)
BAG_DIRECTORY_FILES = ("metadata.yaml",)
BAG_FILE_SUFFIXES = (".mcap", ".db3", ".db3-shm", ".db3-wal", ".zstd")


class OutputOverlapError(ValueError):
    """An output that would replace or write into an input, or --force on something that is no bag."""


def _identity(path: Path) -> Optional[Tuple[int, int]]:
    """(device, inode) of an existing path, else None."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _input_paths(path: Path) -> Iterator[Path]:
    """An input and, for a directory (a bag), the files directly in it, each resolved."""
    yield path.resolve()
    if path.is_dir():
        try:
            children = list(path.iterdir())
        except OSError:
            return
        for child in children:
            yield child.resolve()


def _ancestors(path: Path) -> List[Path]:
    """path and every directory above it, nearest first."""
    return [path, *path.parents]


def check_output(output: os.PathLike | str, inputs: Iterable[Optional[os.PathLike | str]],
                 option: str = "--out") -> None:
    """Raise OutputOverlapError when `output` is, contains or lies inside one of `inputs`.

    inputs: files or directories the command reads (None entries are skipped). option: how the
    output is named on the command line, for the message.
    """
    out = Path(output).resolve()
    out_ids = {_identity(p) for p in _ancestors(out)} - {None}  # out and the directories it would be in
    out_id = _identity(out)
    for given in inputs:
        if given is None:
            continue
        for source in _input_paths(Path(given)):
            source_chain = _ancestors(source)
            source_id = _identity(source)
            if out == source or (out_id is not None and out_id == source_id):
                relation = "is"
            elif out in source_chain[1:] or (out_id is not None and out_id in {_identity(p) for p in source_chain[1:]}):
                relation = "contains"
            elif source in _ancestors(out)[1:] or (source_id is not None and source.is_dir() and source_id in out_ids):
                relation = "is inside"
            else:
                continue
            raise OutputOverlapError(
                f"{option} {output} {relation} the input {given}"
                + (f" ({source})" if str(source) != str(Path(given)) else "")
                + ": outputs never replace or write into inputs, with or without --force; choose another output")


def check_replaceable(output: os.PathLike | str, option: str = "--out") -> None:
    """Raise OutputOverlapError unless `output` is absent, an MCAP file, or a directory holding only a bag."""
    path = Path(output)
    if not os.path.lexists(path):
        return
    if path.is_dir() and not path.is_symlink():
        foreign = sorted(p.name for p in path.iterdir()
                         if not (p.is_file() and (p.name in BAG_DIRECTORY_FILES or p.suffix in BAG_FILE_SUFFIXES)))
        if foreign:
            shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            raise OutputOverlapError(f"{option} {output}: --force replaces only a bag, and this directory holds "
                                     f"other things ({shown}); remove it yourself or choose another output")
        return
    if path.is_file() and path.suffix == ".mcap" and not path.is_symlink():
        return
    raise OutputOverlapError(f"{option} {output}: --force replaces only a bag (a .mcap file or a bag directory), "
                             f"not {'a link' if path.is_symlink() else 'this file'}; choose another output")
