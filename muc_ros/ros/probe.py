"""Graph probes for tests and benchmarks: a synthetic camera that publishes ViewEstimates, and a
recorder of fused_body and /diagnostics. Each writes one JSON object per line (flushed) to --log.

    python -m muc_ros.ros.probe views --camera cam0 --rate 30 --seconds 6 --log cam0.jsonl
    python -m muc_ros.ros.probe record --log fused.jsonl
    python -m muc_ros.ros.probe hri --log hri.jsonl

views: waits until the fusion node subscribes (and for --start-file); frame k is due at
start + k / rate (wall clock), its stamp is that time plus a uniform jitter of +-jitter_ms.
Load: --burst-at/--burst-seconds/--burst-factor publish that many frames per period for a while
(a burst). Logged: stamp_ns, publish_ns, kind (frame, or burst for the extra ones).
record: logged per FusedBody: stamp_ns, camera_ids, view_stamps_ns, receive_ns; per diagnostics
status of the fusion node: its values. hri: per /tf transform its frames and pose, per
/humans/bodies/tracked message its ids, per joint_states message its topic and joints, and the message
types /tf is offered with. All stop on SIGINT / SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence, TextIO

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from muc_msgs.msg import FusedBody as FusedBodyMsg
from muc_msgs.msg import ViewEstimate as ViewEstimateMsg
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile

from muc_ros.geometry.types import SmplxParams, ViewEstimate
from muc_ros.ros import convert


class ProcessGroup:
    """OS processes of one graph run (test or benchmark), each logging to <folder>/<name>.out.

    Leaving the `with` block kills whatever is still running, whatever happened.
    """

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.procs: Dict[str, subprocess.Popen] = {}

    def start(self, name: str, cmd: List[str], env: dict) -> subprocess.Popen:
        with open(self.folder / f"{name}.out", "w") as out:
            self.procs[name] = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
        return self.procs[name]

    def output(self, name: str) -> str:
        return (self.folder / f"{name}.out").read_text()

    def wait_for(self, name: str, text: str, timeout: float) -> None:
        """Wait until process `name` has printed `text`; AssertionError if it exits or times out first."""
        deadline = time.monotonic() + timeout
        while text not in self.output(name):
            assert self.procs[name].poll() is None, f"{name} exited early:\n{self.output(name)}"
            assert time.monotonic() < deadline, f"{name} did not print {text!r} in {timeout} s:\n{self.output(name)}"
            time.sleep(0.05)

    def wait(self, name: str, timeout: float) -> int:
        """The exit status of process `name`; AssertionError with its output if it runs past `timeout` s."""
        try:
            return self.procs[name].wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{name} still running after {timeout} s:\n{self.output(name)}") from None

    def stop(self, name: str, timeout: float = 10.0) -> int:
        """SIGINT, then SIGKILL after `timeout` seconds; returns the exit status."""
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
            proc.wait()


def read_jsonl(path: Path) -> List[dict]:
    """The records of a probe log."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def _log(out: TextIO, **record) -> None:
    out.write(json.dumps(record) + "\n")
    out.flush()


def run_views(args: argparse.Namespace, out: TextIO) -> None:
    node = Node(f"probe_{args.camera}")
    pub = node.create_publisher(ViewEstimateMsg, f"{args.camera}/view_estimate", QoSProfile(depth=100))
    deadline = time.monotonic() + args.wait_for_subscriber
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    convert.to_cdr(ViewEstimate(stamp_ns=0, camera_id=args.camera, frame_id="", params=SmplxParams()))  # warm-up
    print(f"{args.camera} ready", flush=True)
    start_ns = time.time_ns()
    if args.start_file:
        while not os.path.exists(args.start_file):
            time.sleep(0.005)
        with open(args.start_file, encoding="utf-8") as f:
            start_ns = int(float(f.read()) * 1e9)
    rng = random.Random(args.seed)
    period_ns = int(1e9 / args.rate)
    params = SmplxParams(transl=np.array([0.0, 0.0, 3.0], np.float32))
    burst = (start_ns + int(args.burst_at * 1e9), start_ns + int((args.burst_at + args.burst_seconds) * 1e9))

    def publish(stamp: int, kind: str) -> None:
        view = ViewEstimate(stamp_ns=stamp, camera_id=args.camera, frame_id=f"{args.camera}_optical_frame",
                            params=params, encoder_name="probe")
        payload = convert.to_cdr(view)
        publish_ns = time.time_ns()
        pub.publish(payload)
        _log(out, stamp_ns=stamp, publish_ns=publish_ns, kind=kind)

    for k in range(int(args.seconds * args.rate)):
        due = start_ns + k * period_ns
        bursting = args.burst_factor > 1 and burst[0] <= due < burst[1]
        for j in range(args.burst_factor if bursting else 1):
            sub_due = due + j * period_ns // args.burst_factor
            delay = (sub_due - time.time_ns()) / 1e9
            if delay > 0:
                time.sleep(delay)
            jitter = int(rng.uniform(-args.jitter_ms, args.jitter_ms) * 1e6) // (args.burst_factor if bursting else 1)
            publish(sub_due + jitter, "burst" if j else "frame")
    print(f"{args.camera} published its views", flush=True)
    acked = pub.wait_for_all_acked(Duration(seconds=2))  # deliver the last views before the writer goes away
    print(f"{args.camera} {'all acknowledged' if acked else 'not all acknowledged in 2 s'}", flush=True)
    node.destroy_node()


def run_record(args: argparse.Namespace, out: TextIO) -> None:
    node = Node("probe_recorder")

    def on_body(msg: FusedBodyMsg) -> None:
        _log(out, stamp_ns=convert.stamp_to_ns(msg.header.stamp), frame_id=msg.header.frame_id,
             camera_ids=list(msg.camera_ids), view_stamps_ns=[convert.stamp_to_ns(s) for s in msg.view_stamps],
             receive_ns=time.time_ns())

    heard_node = threading.Event()

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == args.node:
                heard_node.set()
                _log(out, diagnostics=status.name, level=status.level[0], message=status.message,
                     values={kv.key: kv.value for kv in status.values})

    bodies = node.create_subscription(FusedBodyMsg, args.topic, on_body, QoSProfile(depth=100))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, QoSProfile(depth=10))
    # "up" only once discovery has run both ways: the node's publisher is matched here, and one of its
    # diagnostics has arrived (its writers know this process's readers); bodies sent before would be lost
    def matched() -> bool:
        return bodies.get_publisher_count() >= 1 and heard_node.is_set()

    deadline = time.monotonic() + args.wait_for_publisher
    while time.monotonic() < deadline and not matched():
        rclpy.spin_once(node, timeout_sec=0.05)
    print("recorder up" if matched() else f"recorder up (unmatched after {args.wait_for_publisher:g} s)", flush=True)
    rclpy.spin(node)


def run_hri(args: argparse.Namespace, out: TextIO) -> None:
    from hri_msgs.msg import IdsList
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage

    node = Node("probe_hri")

    def on_tf(msg: TFMessage) -> None:
        for t in msg.transforms:
            r, p = t.transform.rotation, t.transform.translation
            _log(out, tf=t.child_frame_id, parent=t.header.frame_id, stamp_ns=convert.stamp_to_ns(t.header.stamp),
                 translation=[p.x, p.y, p.z], rotation_wxyz=[r.w, r.x, r.y, r.z])

    def on_joints(topic: str, msg: JointState) -> None:
        _log(out, joint_states=topic, names=list(msg.name), position=list(msg.position))

    joint_subscriptions = {}
    tf_types: List[str] = []

    def discover() -> None:
        for topic, types in node.get_topic_names_and_types():
            if topic.startswith("/humans/bodies/") and topic.endswith("/joint_states") and topic not in joint_subscriptions:
                joint_subscriptions[topic] = node.create_subscription(
                    JointState, topic, lambda msg, t=topic: on_joints(t, msg), QoSProfile(depth=10))
            if topic == "/tf" and not tf_types:
                tf_types.extend(sorted({i.topic_type for i in node.get_publishers_info_by_topic("/tf")}))
                if tf_types:
                    _log(out, tf_types=tf_types)

    node.create_subscription(TFMessage, "/tf", on_tf, QoSProfile(depth=100))
    node.create_subscription(IdsList, "/humans/bodies/tracked", lambda m: _log(out, tracked=list(m.ids)),
                             QoSProfile(depth=10))
    node.create_timer(0.1, discover)
    print("hri probe up", flush=True)
    rclpy.spin(node)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m muc_ros.ros.probe", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    v = sub.add_parser("views", help="publish synthetic ViewEstimates of one camera")
    v.add_argument("--camera", required=True)
    v.add_argument("--rate", type=float, default=30.0, help="frames per second (default: %(default)s)")
    v.add_argument("--seconds", type=float, default=5.0)
    v.add_argument("--jitter-ms", type=float, default=3.0)
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--start-file", default="", help="wait for this file, then start at the wall-clock time it "
                   "holds (seconds since the epoch): cameras started together stay in step")
    v.add_argument("--wait-for-subscriber", type=float, default=20.0, help="seconds (default: %(default)s)")
    v.add_argument("--burst-at", type=float, default=0.0, help="seconds after the start a burst begins")
    v.add_argument("--burst-seconds", type=float, default=0.0, help="how long the burst lasts")
    v.add_argument("--burst-factor", type=int, default=1, help="frames per period during the burst (default 1: none)")
    r = sub.add_parser("record", help="record fused_body and the fusion node's /diagnostics")
    r.add_argument("--topic", default="fused_body")
    r.add_argument("--node", default="/fusion_node", help="hardware_id of the diagnostics to keep (the node's "
                   "fully qualified name)")
    r.add_argument("--wait-for-publisher", type=float, default=30.0, help="seconds to wait for the node's "
                   "fused body publisher and first diagnostics before recording anyway (default: %(default)s)")
    h = sub.add_parser("hri", help="record /tf, /humans/bodies/tracked and /humans/bodies/*/joint_states")
    for p in (v, r, h):
        p.add_argument("--log", required=True, help="JSON-lines output file")
    args, ros_args = parser.parse_known_args(argv)
    rclpy.init(args=[sys.argv[0], *ros_args])
    try:
        with open(args.log, "w", encoding="utf-8") as out:
            {"views": run_views, "record": run_record, "hri": run_hri}[args.what](args, out)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
