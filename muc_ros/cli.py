"""The `muc-ros` command: one entry point, one sub-command per job."""

from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

from muc_ros import __version__


def _cmd_check(args: argparse.Namespace) -> int:
    """Import every layer and report what is available."""
    import rclpy  # noqa: F401  (the check is that these import)
    import muc_msgs.msg  # noqa: F401
    import torch

    print(f"muc_ros {__version__}: rclpy and muc_msgs import; torch {torch.__version__}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="muc-ros",
        description="Expressive 3D body (SMPL-X) from several uncalibrated cameras, on ROS 2.",
        epilog="Run 'muc-ros <command> --help' for the options of one command.",
    )
    parser.add_argument("--version", action="version", version=f"muc_ros {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    check = sub.add_parser("check", help="verify the installation (imports, messages, models)")
    check.set_defaults(func=_cmd_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    return func(args)


if __name__ == "__main__":
    sys.exit(main())
