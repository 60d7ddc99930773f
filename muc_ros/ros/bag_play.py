"""`muc-ros bag play`: publish a bag's serialized messages with the recorded timing (like ros2 bag play).

The CDR bytes go out unchanged (Publisher.publish accepts serialized messages), so playing costs
no deserialisation and any message type with an installed rclpy package can be played. Message i
goes out at wall time t0 + (log_time_i - start) / rate. QoS per topic: the recorded offered profiles'
common denominator (muc_ros.ros.bag_graph.publisher_qos).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import List, Optional

from muc_ros.bag.io import BagError, BagReader, TopicSummary
from muc_ros.geometry.types import NS_PER_S
from muc_ros.ros.bag_graph import StopFlag, message_class, publisher_qos



@dataclass
class PlayOptions:
    """rate: speed factor; start_offset_s / duration_s: the window of the bag to play (seconds from
    its start); clock: publish /clock; delay_s: pause after creating publishers;
    wait_for_subscribers_s: wait up to this long for a subscriber on every played topic (and /clock)."""

    rate: float = 1.0
    loop: bool = False
    topics: Optional[List[str]] = None
    start_offset_s: float = 0.0
    duration_s: Optional[float] = None
    clock: bool = False
    delay_s: float = 0.0
    wait_for_subscribers_s: float = 0.0
    quiet: bool = False


def _selected(reader: BagReader, topics: Optional[List[str]]) -> List[TopicSummary]:
    available = {t.name: t for t in reader.topics}
    if topics is None:
        return [t for t in available.values() if t.count]
    missing = [t for t in topics if t not in available]
    if missing:
        raise BagError(f"{reader.path}: no topic {', '.join(missing)} in the bag (has {', '.join(available) or 'none'})")
    return [available[t] for t in topics]


def play(bag_path: str, options: PlayOptions) -> int:
    """Play the bag into the ROS graph; returns 0 when done (or stopped by SIGINT/SIGTERM)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from tqdm import tqdm

    with BagReader(bag_path) as reader:
        selected = _selected(reader, options.topics)
        classes = {t.name: message_class(t.msgtype) for t in selected}
        start_ns = reader.start_ns + int(options.start_offset_s * NS_PER_S)
        stop_ns = start_ns + int(options.duration_s * NS_PER_S) if options.duration_s is not None else None
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("muc_bag_player")
        try:
            publishers = {t.name: node.create_publisher(classes[t.name], t.name, publisher_qos(t.qos))
                          for t in selected}
            clock = _clock_publisher(node) if options.clock else None
            with StopFlag() as stop:
                waited = list(publishers.values()) + ([clock] if clock is not None else [])
                _wait_for_subscribers(waited, options.wait_for_subscribers_s, stop)
                if stop.wait(options.delay_s):
                    return 0
                total = sum(t.count for t in selected)
                with tqdm(total=total, unit="msg", desc="play", disable=options.quiet) as bar:
                    while True:
                        _play_once(reader, publishers, clock, start_ns, stop_ns, options.rate, stop, bar)
                        if not options.loop or stop.stopped:
                            break
                        bar.reset()
                _wait_for_delivery(publishers.values())
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


def _clock_publisher(node):
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    return node.create_publisher(Clock, "/clock", QoSProfile(depth=10))


def _publish_clock(publisher, stamp_ns: int) -> None:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    publisher.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))


def _wait_for_delivery(publishers, timeout_s: float = 2.0) -> None:
    """Let reliable subscribers acknowledge the last messages before the process (and its DDS writers)
    goes away; otherwise the tail of the bag can be lost on the way."""
    from rclpy.duration import Duration

    for publisher in publishers:
        publisher.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9)))


def _wait_for_subscribers(publishers: List[object], timeout_s: float, stop: StopFlag) -> None:
    deadline = time.monotonic() + timeout_s
    while timeout_s > 0 and time.monotonic() < deadline and not stop.stopped:
        if all(p.get_subscription_count() > 0 for p in publishers):
            return
        stop.wait(0.05)


def _play_once(reader: BagReader, publishers, clock, start_ns: int, stop_ns: Optional[int], rate: float,
               stop: StopFlag, bar) -> None:
    wall0 = time.monotonic()
    for message in reader.messages(publishers.keys(), start_ns=start_ns, stop_ns=stop_ns):
        due = wall0 + (message.log_time_ns - start_ns) / NS_PER_S / rate
        if stop.wait(due - time.monotonic()):
            return
        if clock is not None:
            _publish_clock(clock, message.log_time_ns)
        publishers[message.topic].publish(message.data)
        bar.update(1)
