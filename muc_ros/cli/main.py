"""The `muc-ros` command: one entry point, one sub-command per job.

Each sub-command is a module with `add_parser(subparsers) -> None` that registers itself and sets
`func(args) -> int`: here in cli/, or in ros/ (check, run) and bench/ where they need those floors.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Callable, Sequence

from muc_ros import __version__

# Modules that register sub-commands, in the order `muc-ros --help` lists them.
COMMAND_MODULES = [
    "muc_ros.cli.demo",
    "muc_ros.ros.check",
    "muc_ros.ros.bringup",
    "muc_ros.bench.cli",
    "muc_ros.cli.sim",
    "muc_ros.cli.replay",
    "muc_ros.cli.bag",
    "muc_ros.cli.train",
    "muc_ros.cli.eval",
    "muc_ros.cli.smplerx_check",
    "muc_ros.cli.body",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="muc-ros",
        description="Expressive 3D body (SMPL-X) from several uncalibrated cameras, on ROS 2.",
        epilog="Run 'muc-ros <command> --help' for the options of one command.",
    )
    parser.add_argument("--version", action="version", version=f"muc_ros {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
