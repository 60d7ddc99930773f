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


def split_ros_args(argv: Sequence[str]) -> tuple:
    """(the command's own arguments, ['--ros-args', ...] from the first --ros-args on, or [])."""
    argv = list(argv)
    if "--ros-args" not in argv:
        return argv, []
    i = argv.index("--ros-args")
    return argv[:i], argv[i:]


def main(argv: Sequence[str] | None = None) -> int:
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(own)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    if ros_args:
        if not getattr(args, "takes_ros_args", False):
            parser.error(f"'muc-ros {args.command}' takes no --ros-args (run, bag play and bag record do)")
        args.ros_args = ros_args
    try:
        code = int(func(args) or 0)
        sys.stdout.flush()  # here, where a closed pipe can still be answered quietly, not at exit
        return code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return closed_pipe_exit()


def closed_pipe_exit() -> int:
    """The reader of our output went away (`muc-ros bag info X | head`): stop quietly, as coreutils do.

    stdout is pointed at /dev/null so that the interpreter's flush at exit does not fail again."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 128 + 13  # what a shell reports for a process ended by SIGPIPE


if __name__ == "__main__":
    sys.exit(main())
