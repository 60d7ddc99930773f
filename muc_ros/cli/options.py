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


def spec_option(specs, name: str):
    """argparse type for a value of the node parameter `name` of `specs` (muc_ros.core.params): the text
    read as a YAML scalar unless the parameter is a string, then checked by the parameter's own rules,
    so an option means what the parameter means and is refused the same way (exit status 2)."""
    spec = next(s for s in specs if s.name == name)

    def parse(text: str):
        import yaml

        from muc_ros.core.params import ParameterError

        try:
            value = text if spec.kind is str else yaml.safe_load(text)
            return spec.validate(value)
        except (ParameterError, yaml.YAMLError) as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name  # argparse names the type in some messages
    return parse


def add_threads_option(parser: argparse.ArgumentParser, default: int = 1) -> None:
    """--threads N (torch intra-op threads), validated; apply it with set_threads(args)."""
    parser.add_argument("--threads", type=positive_int, default=default, metavar="N", help=THREADS_HELP)


def set_threads(args: argparse.Namespace) -> None:
    """torch.set_num_threads(args.threads)."""
    import torch

    torch.set_num_threads(args.threads)
