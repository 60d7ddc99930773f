"""Options that several `muc-ros` sub-commands share."""

from __future__ import annotations

import argparse

THREADS_HELP = ("torch threads (default: %(default)s; on a 2-core machine 1 is faster and steadier than 2 "
                "when anything else runs, because each parallel op waits for its slowest thread)")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"got '{text}', expected an integer >= 1")
    return value


def add_threads_option(parser: argparse.ArgumentParser, default: int = 1) -> None:
    """--threads N (torch intra-op threads), validated; apply it with set_threads(args)."""
    parser.add_argument("--threads", type=positive_int, default=default, metavar="N", help=THREADS_HELP)


def set_threads(args: argparse.Namespace) -> None:
    """torch.set_num_threads(args.threads)."""
    import torch

    torch.set_num_threads(args.threads)
