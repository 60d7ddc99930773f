"""`muc-ros run --config muc_ros/config/muc.yaml`: bring up the encoder nodes and the fusion node.

The config is an ordinary ROS 2 parameter file. Every entry named `/<namespace>/encoder_node`
(no wildcard) starts one encoder node in that namespace; the `fusion_node` entry starts the fusion
node. Wildcard entries (`/**/encoder_node`, `/**`) only supply shared parameters. The same file works
with `ros2 run muc_ros <node> --ros-args -r __ns:=/cam0 --params-file muc_ros/config/muc.yaml`.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import List

import yaml

ENCODER = "encoder_node"
FUSION = "fusion_node"


@dataclass(frozen=True)
class NodeEntry:
    kind: str       # ENCODER or FUSION
    namespace: str  # "/" or "/cam0"


def read_layout(path: Path) -> List[NodeEntry]:
    """The nodes a parameter file asks for, encoders first; raises ValueError on a bad file."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"config {path}: cannot read it ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"config {path}: expected a ROS 2 parameter file (node name -> ros__parameters)")
    nodes = []
    for key, body in data.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ValueError(f"config {path}: entry '{key}' has no 'ros__parameters'")
        name = str(key).strip("/")
        namespace, _, node = name.rpartition("/")
        if "*" in name or node not in (ENCODER, FUSION):
            continue
        nodes.append(NodeEntry(node, "/" + namespace))
    if sum(n.kind == FUSION for n in nodes) != 1:
        raise ValueError(f"config {path}: expected exactly one '{FUSION}' entry, found "
                         f"{sum(n.kind == FUSION for n in nodes)}")
    return sorted(nodes, key=lambda n: (n.kind != ENCODER, n.namespace))


# The ground truth is one topic for the whole rig (muc-ros sim writes /ground_truth), not one per camera.
GROUND_TRUTH_REMAP = ["-r", "ground_truth:=/ground_truth"]


def ros_args(config: Path, entry: NodeEntry, log_level: str) -> List[str]:
    return ["--ros-args", "-r", f"__ns:={entry.namespace}", *GROUND_TRUTH_REMAP, "--params-file", str(config),
            "--log-level", log_level]


def run_in_process(config: Path, layout: List[NodeEntry], log_level: str) -> int:
    """All nodes in this process, each spun by a single-threaded executor on a thread of its own (ros.spin.run_nodes)."""
    from muc_ros.ros.encoder_node import EncoderNode
    from muc_ros.ros.fusion_node import FusionNode
    from muc_ros.ros.spin import run_nodes

    def make_nodes():
        return [(EncoderNode if e.kind == ENCODER else FusionNode)(namespace=e.namespace) for e in layout]

    return run_nodes(make_nodes, ["--ros-args", *GROUND_TRUTH_REMAP, "--params-file", str(config), "--log-level",
                                  log_level], "muc-ros run")


def run_processes(config: Path, layout: List[NodeEntry], log_level: str) -> int:
    """One process per node; Ctrl-C / SIGTERM are passed on; the worst exit status is returned."""
    children = [subprocess.Popen([sys.executable, "-m", f"muc_ros.ros.{e.kind}", *ros_args(config, e, log_level)])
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


def run(args: argparse.Namespace) -> int:
    config = Path(args.config)
    try:
        layout = read_layout(config)
    except ValueError as exc:
        print(f"muc-ros run: {exc}", file=sys.stderr)
        return 2
    print("muc-ros run: " + ", ".join(f"{e.kind} in {e.namespace}" for e in layout)
          + (" (one process each)" if args.processes else " (one process)"), flush=True)
    runner = run_processes if args.processes else run_in_process
    return runner(config, layout, args.log_level)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="bring up the encoder nodes and the fusion node from a parameter file",
        description="Start one encoder node per '/<ns>/encoder_node' entry of the ROS 2 parameter file and "
                    "the 'fusion_node' entry, in one process (default) or one process per node. Stops "
                    "cleanly on Ctrl-C and SIGTERM. Every parameter is documented in muc_ros/config/muc.yaml.",
        epilog="example:\n  muc-ros run --config muc_ros/config/muc.yaml\n"
               "  ros2 topic echo /fused_body   # in a full ROS install",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="muc_ros/config/muc.yaml", help="ROS 2 parameter file (default: %(default)s)")
    p.add_argument("--processes", action="store_true", help="one OS process per node instead of one for all")
    p.add_argument("--log-level", default="info", choices=("debug", "info", "warn", "error"),
                   help="ROS log level (default: %(default)s)")
    p.set_defaults(func=run)
