"""`muc-ros bag record`: live topics -> rosbag2 MCAP (like ros2 bag record, storage mcap).

Subscriptions are generic (raw=True): messages arrive as CDR bytes and are written unchanged, with
the receive time on the node clock as log time (sim time with --use-sim-time: nothing is written
before the first /clock message, as rosbag2 does). Topics are chosen by muc_ros.core.topic_filter
(rosbag2's rules); -d / -b split the bag into several MCAP files (muc_ros.bag.io.BagWriter). Every topic
carries its publishers' offered QoS profiles (metadata.yaml and the MCAP channel) and its full
message definition; the subscription QoS adapts to the publishers as rosbag2's does. Topics that
appear later are picked up. The bag is renamed into place when recording ends (SIGINT, SIGTERM,
--duration or --max-messages), never left half-written under its name.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence, Set

from muc_ros.bag.io import BagWriter
from muc_ros.bag.typestore import normalise_type_name
from muc_ros.core.topic_filter import TopicFilter
from muc_ros.ros.bag_graph import StopFlag, bag_qos, message_class, subscription_qos

HIDDEN_TOPICS = {"/rosout", "/parameter_events"}
DISCOVERY_PERIOD_S = 0.2


@dataclass
class RecordOptions:
    """filter: which topics (`all` leaves out HIDDEN_TOPICS too); stop after duration_s seconds or
    max_messages messages (None = until SIGINT/SIGTERM); max_bag_size (bytes) / max_bag_duration_s:
    split the bag (None = one file); use_sim_time: log times from /clock; qos_overrides: topic ->
    the QoSProfile to subscribe with; ros_args: for the recorder node (['--ros-args', ...])."""

    filter: TopicFilter = field(default_factory=lambda: TopicFilter(all=True))
    duration_s: Optional[float] = None
    max_messages: Optional[int] = None
    max_bag_size: Optional[int] = None
    max_bag_duration_s: Optional[float] = None
    use_sim_time: bool = False
    qos_overrides: Dict[str, object] = field(default_factory=dict)
    ros_args: Sequence[str] = ()
    overwrite: bool = False
    quiet: bool = False


class _Recorder:
    def __init__(self, node, writer: BagWriter, options: RecordOptions):
        self.node, self.writer, self.options = node, writer, options
        self.subscriptions = {}
        self.skipped: Set[str] = set()
        self.count = 0

    def discover(self) -> None:
        chooser = self.options.filter
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or topic in self.skipped:
                continue
            if not chooser.take(topic) or (chooser.all and topic in HIDDEN_TOPICS):
                continue
            offered = [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]
            if not offered:
                continue  # no publisher yet: its QoS is unknown, try again later
            msgtype = normalise_type_name(types[0])
            try:
                cls = message_class(msgtype)
                self.writer.add_topic(topic, msgtype, qos=[bag_qos(q) for q in offered])
            except ValueError as exc:  # BagError (unknown definition) or a missing Python package
                self.skipped.add(topic)
                print(f"muc-ros bag record: not recording {topic}: {exc}", file=sys.stderr)
                continue
            qos = self.options.qos_overrides.get(topic) or subscription_qos(offered)
            self.subscriptions[topic] = self.node.create_subscription(
                cls, topic, lambda data, t=topic: self.on_message(t, data), qos, raw=True)
            if not self.options.quiet:
                print(f"recording {topic} ({msgtype})", file=sys.stderr)

    def on_message(self, topic: str, data: bytes) -> None:
        now_ns = self.node.get_clock().now().nanoseconds
        if self.options.use_sim_time and now_ns == 0:
            return  # no /clock yet: the message has no time to be logged at
        self.writer.write(topic, now_ns, data)
        self.count += 1


def record(out_path: str, options: RecordOptions) -> int:
    """Record until stopped; returns 0 (the bag is complete when this returns)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    # checks the output before joining the graph
    writer = BagWriter(out_path, overwrite=options.overwrite, max_file_bytes=options.max_bag_size,
                       max_file_duration_ns=(None if options.max_bag_duration_s is None
                                             else int(options.max_bag_duration_s * 1e9)))
    rclpy.init(args=["muc-ros-bag-record", *options.ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("muc_bag_recorder", parameter_overrides=[Parameter("use_sim_time", value=True)]
                             if options.use_sim_time else [])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        with StopFlag() as stop, writer:
            rec = _Recorder(node, writer, options)
            started = time.monotonic()
            next_discovery = started
            while not stop.stopped:
                now = time.monotonic()
                if now >= next_discovery:
                    rec.discover()
                    next_discovery = now + DISCOVERY_PERIOD_S
                if options.duration_s is not None and now - started >= options.duration_s:
                    break
                if options.max_messages is not None and rec.count >= options.max_messages:
                    break
                executor.spin_once(timeout_sec=0.05)
            counts, files = dict(writer.counts), writer.files
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    if not options.quiet:
        summary = ", ".join(f"{t} {n}" for t, n in sorted(counts.items())) or "no topics"
        split = f" in {len(files)} files" if len(files) > 1 else ""
        print(f"wrote {out_path}: {sum(counts.values())} messages{split} ({summary})", file=sys.stderr)
    return 0
