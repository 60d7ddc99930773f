"""`muc-ros bag play`: publish a bag's serialized messages with the recorded timing (like ros2 bag play).

The CDR bytes go out unchanged (Publisher.publish accepts serialized messages), so playing costs
no deserialisation and any message type with an installed rclpy package can be played. Message i
goes out at wall time t0 + (log_time_i - start) / rate (muc_ros.core.playback_clock). QoS per topic:
the recorded offered profiles' common denominator (muc_ros.ros.bag_graph.publisher_qos), unless a
--qos-profile-overrides-path file names the topic. With clock_hz > 0 the bag time goes out on /clock
at that rate with the clock QoS (keep last 1, best effort), as rosbag2's player does; with
clock_each_message just before each message (--clock-topics-all). Either way a /clock topic recorded
in the bag is not played.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

from muc_ros.bag.io import BagError, BagReader, TopicSummary
from muc_ros.core.playback_clock import PlaybackClock
from muc_ros.core.topic_filter import TopicFilter, absolute
from muc_ros.ros.bag_graph import CLOCK_QOS, StopFlag, message_class, publisher_qos

NS_PER_S = 1_000_000_000
CLOCK_TOPIC = "/clock"


@dataclass
class PlayOptions:
    """rate: speed factor; loop: start again at the end; filter: what to play (topics it names must
    exist); start_offset_s / duration_s: the window of the bag to play (seconds from its start);
    clock_hz: publish /clock at this rate (0 = not); clock_each_message: /clock before each message;
    delay_s: pause before each pass; wait_for_subscribers_s: wait up to this long for a subscriber on
    every played topic (and /clock); remaps: bag topic -> published topic; qos_overrides: published
    topic -> QoSProfile; ros_args: for the player node (['--ros-args', ...])."""

    rate: float = 1.0
    loop: bool = False
    filter: TopicFilter = field(default_factory=lambda: TopicFilter(all=True))
    start_offset_s: float = 0.0
    duration_s: Optional[float] = None
    clock_hz: float = 0.0
    clock_each_message: bool = False
    delay_s: float = 0.0
    wait_for_subscribers_s: float = 0.0
    remaps: Dict[str, str] = field(default_factory=dict)
    qos_overrides: Dict[str, object] = field(default_factory=dict)
    ros_args: Sequence[str] = ()
    quiet: bool = False

    @property
    def publishes_clock(self) -> bool:
        return self.clock_hz > 0 or self.clock_each_message


def parse_remaps(rules: Sequence[str]) -> Dict[str, str]:
    """['old:=new', ...] -> {'/old': '/new'}; ValueError naming a rule without ':='."""
    remaps = {}
    for rule in rules:
        old, sep, new = rule.partition(":=")
        if not sep or not old or not new:
            raise ValueError(f"--remap: '{rule}' is not of the form old_topic:=new_topic")
        remaps[absolute(old)] = absolute(new)
    return remaps


def selected_topics(reader: BagReader, options: PlayOptions) -> List[TopicSummary]:
    """The bag's topics (with messages) that the filter takes; BagError for a named topic it lacks."""
    available = {t.name: t for t in reader.topics}
    missing = [t for t in options.filter.topics if t not in available]
    if missing:
        raise BagError(f"{reader.path}: no topic {', '.join(missing)} in the bag (has {', '.join(available) or 'none'})")
    chosen = [t for t in available.values() if t.count and options.filter.take(t.name)]
    if options.publishes_clock:
        chosen = [t for t in chosen if t.name != CLOCK_TOPIC]  # the player's /clock replaces the recorded one
    return chosen


def _message_classes(reader: BagReader, topics: List[TopicSummary]):
    """topic -> installed rclpy message class; BagError naming the bag, the topic and the missing type."""
    classes = {}
    for t in topics:
        try:
            classes[t.name] = message_class(t.msgtype)
        except ValueError as exc:
            raise BagError(f"{reader.path}: topic {t.name}: {exc} (play only some topics with --topics)") from None
    return classes


def play(bag_path: str, options: PlayOptions) -> int:
    """Play the bag into the ROS graph; returns 0 when done (or stopped by SIGINT/SIGTERM)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from tqdm import tqdm

    with BagReader(bag_path, verify=True) as reader:
        selected = selected_topics(reader, options)
        classes = _message_classes(reader, selected)
        start_ns = reader.start_ns + int(options.start_offset_s * NS_PER_S)
        stop_ns = start_ns + int(options.duration_s * NS_PER_S) if options.duration_s is not None else None
        rclpy.init(args=["muc-ros-bag-play", *options.ros_args], signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("muc_bag_player")
        clock = PlaybackClock(start_ns, options.rate)
        try:
            publishers = {}
            for t in selected:
                name = options.remaps.get(t.name, t.name)
                publishers[t.name] = node.create_publisher(
                    classes[t.name], name, options.qos_overrides.get(name) or publisher_qos(t.qos))
            clock_pub = (node.create_publisher(_clock_class(), CLOCK_TOPIC, CLOCK_QOS) if options.publishes_clock
                         else None)
            with StopFlag() as stop:
                ticker = _ClockTicker(clock_pub, clock, options.clock_hz, stop) if options.clock_hz > 0 else None
                waited = list(publishers.values()) + ([clock_pub] if clock_pub is not None else [])
                _wait_for_subscribers(waited, options.wait_for_subscribers_s, stop)
                total = sum(t.count for t in selected)
                with tqdm(total=total, unit="msg", desc="play", disable=options.quiet) as bar:
                    while not stop.wait(options.delay_s):
                        _play_once(reader, publishers, clock, start_ns, stop_ns, stop, bar,
                                   clock_pub if options.clock_each_message else None)
                        if not options.loop or stop.stopped:
                            break
                        bar.reset()
                if ticker is not None:
                    ticker.close()
                _wait_for_delivery(publishers.values())
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


def _clock_class():
    from rosgraph_msgs.msg import Clock

    return Clock


class _ClockTicker:
    """Publishes the playback clock on /clock every 1/hz seconds (wall time) on a thread of its own."""

    def __init__(self, publisher, clock: PlaybackClock, hz: float, stop: StopFlag):
        self._publisher, self._clock, self._period, self._stop = publisher, clock, 1.0 / hz, stop
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="clock", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_tick = time.monotonic()
        while not self._done.is_set() and not self._stop.stopped:
            _publish_clock(self._publisher, self._clock.now_ns(time.monotonic()))
            next_tick += self._period
            self._done.wait(max(0.0, next_tick - time.monotonic()))

    def close(self) -> None:
        self._done.set()
        self._thread.join()


def _publish_clock(publisher, stamp_ns: int) -> None:
    from builtin_interfaces.msg import Time

    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    publisher.publish(_clock_class()(clock=Time(sec=sec, nanosec=nanosec)))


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


def _play_once(reader: BagReader, publishers, clock: PlaybackClock, start_ns: int, stop_ns: Optional[int],
               stop: StopFlag, bar, clock_each_message=None) -> None:
    clock.start_pass(start_ns, time.monotonic())
    for message in reader.messages(publishers.keys(), start_ns=start_ns, stop_ns=stop_ns):
        if stop.wait(clock.due_wall_s(message.log_time_ns) - time.monotonic()):
            return
        if clock_each_message is not None:
            _publish_clock(clock_each_message, message.log_time_ns)
        publishers[message.topic].publish(message.data)
        bar.update(1)
