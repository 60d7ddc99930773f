"""`muc-ros check`: verify the installation imports and say which defaults are in use."""

from __future__ import annotations

import argparse


def run_check(args: argparse.Namespace) -> int:
    import muc_msgs.msg  # noqa: F401  (the check is that these import)
    import rclpy  # noqa: F401
    import torch

    from muc_ros import __version__

    print(f"muc_ros {__version__}: rclpy and muc_msgs import; torch {torch.__version__}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="verify the installation (imports, messages, models)")
    p.set_defaults(func=run_check)
