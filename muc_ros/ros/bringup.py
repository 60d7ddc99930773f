"""`muc-ros run`: bring up the encoder nodes and the fusion node of a parameter file.

The config is an ordinary ROS 2 parameter file (default: the installed share/muc_ros/config/muc.yaml).
Every entry named `/<namespace>/encoder_node` (no wildcard) starts one encoder node in that
namespace; the `fusion_node` entry starts the fusion node (muc_ros.core.layout). The same job as
`ros2 launch muc_ros muc.launch.py`, and the same file works with
`ros2 run muc_ros <node> --ros-args -r __ns:=/cam0 -r ground_truth:=/ground_truth --params-file muc.yaml`.

Arguments after `--ros-args` go to every node (remaps, `-p use_sim_time:=true`, log levels), except
`-r __ns:=/outer`, which puts the whole rig under /outer (/outer/cam0/encoder_node, ...), as the launch
file's `namespace` argument does, instead of giving every node the same namespace.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

from muc_ros.core.layout import (ENCODER, FUSION, NodeEntry, ground_truth_remap, join_namespace, layout_of,
                                 namespaced_params, read_params_file)
from muc_ros.core.share import share_file

DEFAULT_CONFIG = "config/muc.yaml"


def split_namespace(ros_args: Sequence[str]) -> Tuple[str, List[str]]:
    """('/outer' from `-r __ns:=/outer`, or '', the other arguments unchanged)."""
    outer, rest = "", []
    tokens = list(ros_args)
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if token in ("-r", "--remap") and i + 1 < len(tokens) and tokens[i + 1].startswith("__ns:="):
            outer = tokens[i + 1].split(":=", 1)[1]
            i += 2
            continue
        rest.append(token)
        i += 1
    if rest == ["--ros-args"]:
        rest = []
    return outer, rest


def node_args(config: Path, log_level: str, outer: str, user_args: Sequence[str]) -> List[str]:
    """The ROS arguments every node gets: the rig's ground-truth remap, the file, the log level, the user's."""
    return ["--ros-args", "-r", ground_truth_remap(outer), "--params-file", str(config), "--log-level", log_level,
            *user_args]


def run_in_process(config: Path, layout: List[NodeEntry], outer: str, args: List[str]) -> int:
    """All nodes in this process, an executor each (muc_ros.ros.spin.run_nodes)."""
    from muc_ros.ros.encoder_node import EncoderNode
    from muc_ros.ros.fusion_node import FusionNode
    from muc_ros.ros.spin import run_nodes

    def make_nodes():
        return [(EncoderNode if e.kind == ENCODER else FusionNode)(namespace=join_namespace(outer, e.namespace))
                for e in layout]

    return run_nodes(make_nodes, args, "muc-ros run")


def run_processes(config: Path, layout: List[NodeEntry], outer: str, args: List[str]) -> int:
    """One process per node; Ctrl-C / SIGTERM are passed on; the worst exit status is returned."""
    children = [subprocess.Popen([sys.executable, "-m", f"muc_ros.ros.{e.kind}", *args,
                                  "--ros-args", "-r", f"__ns:={join_namespace(outer, e.namespace)}"])
                for e in layout]

    def forward(signum, _frame):
        for child in children:
            if child.poll() is None:
                child.send_signal(signal.SIGINT)

    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        codes = []
        for child in children:
            try:
                codes.append(child.wait())
            except KeyboardInterrupt:
                forward(signal.SIGINT, None)
                codes.append(child.wait())
        return max(abs(c) for c in codes)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for child in children:
            if child.poll() is None:
                child.kill()


def _config_path(given: Optional[str]) -> Path:
    return Path(given) if given else share_file(DEFAULT_CONFIG)


def run(args: argparse.Namespace) -> int:
    try:
        config = _config_path(args.config)
        data = read_params_file(config)
        layout = layout_of(data, f"config {config}")
    except (ValueError, FileNotFoundError) as exc:
        print(f"muc-ros run: {exc}", file=sys.stderr)
        return 2
    if args.only:
        layout = [e for e in layout if e.kind == args.only]
    outer, user_args = split_namespace(args.ros_args)
    print("muc-ros run: " + ", ".join(f"{e.kind} in {join_namespace(outer, e.namespace)}" for e in layout)
          + (" (one process each)" if args.processes else " (one process)") + f" from {config}", flush=True)
    runner = run_processes if args.processes else run_in_process
    if not outer.strip("/"):
        return runner(config, layout, outer, node_args(config, args.log_level, outer, user_args))
    import yaml

    with tempfile.TemporaryDirectory(prefix="muc_ros_run_") as folder:
        rewritten = Path(folder) / config.name  # the entries under the outer namespace (core.layout)
        rewritten.write_text(yaml.safe_dump(namespaced_params(data, outer), sort_keys=False), encoding="utf-8")
        return runner(rewritten, layout, outer, node_args(rewritten, args.log_level, outer, user_args))


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="bring up the encoder nodes and the fusion node from a parameter file",
        description="Start one encoder node per '/<ns>/encoder_node' entry of the ROS 2 parameter file and "
                    "the 'fusion_node' entry, in one process (default) or one process per node, as "
                    "'ros2 launch muc_ros muc.launch.py' does. Stops cleanly on Ctrl-C and SIGTERM. Every "
                    "parameter is documented in the config. Arguments after --ros-args go to every node; "
                    "'-r __ns:=/outer' puts the whole rig under /outer.",
        epilog="examples:\n"
               "  muc-ros run                                   # the installed config/muc.yaml\n"
               "  muc-ros run --config my_rig.yaml --processes\n"
               "  muc-ros run --ros-args -p use_sim_time:=true  # with 'muc-ros bag play ... --clock'\n"
               "  muc-ros run --ros-args -r __ns:=/robot1 -r fused_body:=body\n"
               "  muc-ros run --only encoder_node               # this host's cameras; fusion runs elsewhere\n"
               "  ros2 topic echo /fused_body                   # in a full ROS install",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", help=f"ROS 2 parameter file (default: {DEFAULT_CONFIG} of the installed muc_ros)")
    p.add_argument("--processes", action="store_true", help="one OS process per node instead of one for all")
    p.add_argument("--only", choices=(ENCODER, FUSION), help="start only the encoder nodes, or only the fusion node, "
                   "of the file (the encoders on the cameras' host, the fusion node on another: README, Across machines)")
    p.add_argument("--log-level", default="info", choices=("debug", "info", "warn", "error"),
                   help="ROS log level (default: %(default)s)")
    p.set_defaults(func=run, ros_args=[], takes_ros_args=True)
