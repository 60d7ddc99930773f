"""`muc-ros bag record`: live topics -> rosbag2 MCAP (like ros2 bag record, storage mcap).

Subscriptions are generic (raw=True): messages arrive as CDR bytes and are written unchanged, with
the receive time on the node clock as log time (sim time when use_sim_time is set). Every topic
carries its publishers' offered QoS profiles (metadata.yaml and the MCAP channel) and its full
message definition; the subscription QoS adapts to the publishers as rosbag2's does. Topics that
appear later are picked up. The bag is renamed into place when recording ends (SIGINT, SIGTERM,
--duration or --max-messages), never left half-written under its name.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import List, Optional, Set

from muc_ros.bag.io import BagWriter
from muc_ros.bag.typestore import normalise_type_name
from muc_ros.ros.bag_graph import StopFlag, bag_qos, message_class, subscription_qos

HIDDEN_TOPICS = {"/rosout", "/parameter_events"}
DISCOVERY_PERIOD_S = 0.2


@dataclass
class RecordOptions:
    """topics: names to record (None = all but HIDDEN_TOPICS); stop after duration_s seconds or
    max_messages messages (None = until SIGINT/SIGTERM)."""

    topics: Optional[List[str]] = None
    duration_s: Optional[float] = None
    max_messages: Optional[int] = None
    overwrite: bool = False
    quiet: bool = False


class _Recorder:
    def __init__(self, node, writer: BagWriter, options: RecordOptions):
        self.node, self.writer, self.options = node, writer, options
        self.subscriptions = {}
        self.skipped: Set[str] = set()
        self.count = 0

    def discover(self) -> None:
        wanted = None if self.options.topics is None else {"/" + t.lstrip("/") for t in self.options.topics}
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or topic in self.skipped:
                continue
            if (wanted is None and topic in HIDDEN_TOPICS) or (wanted is not None and topic not in wanted):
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
            self.subscriptions[topic] = self.node.create_subscription(
                cls, topic, lambda data, t=topic: self.on_message(t, data), subscription_qos(offered), raw=True)
            if not self.options.quiet:
                print(f"recording {topic} ({msgtype})", file=sys.stderr)

    def on_message(self, topic: str, data: bytes) -> None:
        self.writer.write(topic, self.node.get_clock().now().nanoseconds, data)
        self.count += 1


def record(out_path: str, options: RecordOptions) -> int:
    """Record until stopped; returns 0 (the bag is complete when this returns)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    writer = BagWriter(out_path, overwrite=options.overwrite)  # checks the output before joining the graph
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("muc_bag_recorder")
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
            counts = dict(writer.counts)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    if not options.quiet:
        summary = ", ".join(f"{t} {n}" for t, n in sorted(counts.items())) or "no topics"
        print(f"wrote {out_path}: {sum(counts.values())} messages ({summary})", file=sys.stderr)
    return 0
