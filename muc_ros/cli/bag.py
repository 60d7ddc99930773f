"""`muc-ros bag info | play | record`: the bag tools, shaped like `ros2 bag`.

info reads any rosbag2 bag (MCAP or sqlite3, directory or single file) without ROS; play and
record talk to the ROS graph (muc_ros.ros.bag_play / bag_record, the only parts that need rclpy).
"""

from __future__ import annotations

import argparse
import sys

from muc_ros.bag.errors import BagError


def run_info(args: argparse.Namespace) -> int:
    from muc_ros.bag.info import describe_bag

    try:
        lines = describe_bag(args.bag)
    except BagError as exc:
        print(f"muc-ros bag info: {exc}", file=sys.stderr)
        return 1
    print("\n".join(lines))
    return 0


def run_play(args: argparse.Namespace) -> int:
    from muc_ros.ros.bag_play import PlayOptions, play

    options = PlayOptions(rate=args.rate, loop=args.loop, topics=args.topics, start_offset_s=args.start,
                          duration_s=args.duration, clock=args.clock, delay_s=args.delay,
                          wait_for_subscribers_s=args.wait_for_subscribers, quiet=args.quiet)
    try:
        return play(args.bag, options)
    except (BagError, ValueError) as exc:
        print(f"muc-ros bag play: {exc}", file=sys.stderr)
        return 1


def run_record(args: argparse.Namespace) -> int:
    from muc_ros.ros.bag_record import RecordOptions, record

    if not args.all and not args.topics:
        print("muc-ros bag record: name the topics to record, or -a/--all", file=sys.stderr)
        return 2
    options = RecordOptions(topics=None if args.all else args.topics, duration_s=args.duration,
                            max_messages=args.max_messages, overwrite=args.force, quiet=args.quiet)
    try:
        return record(args.output, options)
    except (BagError, ValueError) as exc:
        print(f"muc-ros bag record: {exc}", file=sys.stderr)
        return 1


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"got {text}, expected a number > 0")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"got {text}, expected a number >= 0")
    return value


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bag", help="inspect, play and record rosbag2 MCAP bags",
                       description="Bag tools shaped like 'ros2 bag' (which is not available from PyPI wheels).")
    bag = p.add_subparsers(dest="bag_command", metavar="<bag command>")

    def show_help(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=show_help)

    info = bag.add_parser("info", help="topics, types, message counts, duration of a bag",
                          description="Print a bag's files, duration, start and end, and per topic its type, message "
                                      "count, rate and recorded QoS. Reads rosbag2 directories (MCAP or sqlite3) and "
                                      "single .mcap files, including bags written by rosbags or ros2 bag.")
    info.add_argument("bag", help="rosbag2 directory or .mcap file")
    info.set_defaults(func=run_info)

    play = bag.add_parser("play", help="publish a bag's messages into the ROS graph with the recorded timing",
                          description="Publish the serialized messages of a bag on their topics, with the recorded "
                                      "QoS and timing (log time). Needs rclpy and the message packages.")
    play.add_argument("bag", help="rosbag2 directory or .mcap file")
    play.add_argument("--rate", type=_positive, default=1.0, help="playback speed factor (default 1.0)")
    play.add_argument("--loop", action="store_true", help="start again at the end (until Ctrl-C)")
    play.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    play.add_argument("--start", type=_non_negative, default=0.0, metavar="SECONDS",
                      help="skip this many seconds from the bag's start (default 0)")
    play.add_argument("--duration", type=_positive, metavar="SECONDS", help="play at most this many seconds of the bag")
    play.add_argument("--clock", action="store_true", help="also publish the bag time on /clock (for use_sim_time)")
    play.add_argument("--delay", type=_non_negative, default=0.0, metavar="SECONDS",
                      help="wait this long after creating the publishers before playing (default 0)")
    play.add_argument("--wait-for-subscribers", type=_non_negative, default=0.0, metavar="SECONDS",
                      help="before playing, wait up to this long until every topic has a subscriber (default 0)")
    play.add_argument("--quiet", action="store_true", help="no progress bar")
    play.set_defaults(func=run_play)

    rec = bag.add_parser("record", help="record live topics into a rosbag2 MCAP bag",
                         description="Subscribe to topics as serialized messages and write them, with the publishers' "
                                     "offered QoS and the full message definitions, into a rosbag2 MCAP bag. Topics "
                                     "that appear later are picked up. Stop with Ctrl-C (or --duration / "
                                     "--max-messages); the bag is complete only once the command has ended.")
    rec.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record")
    rec.add_argument("-a", "--all", action="store_true", help="record every topic (except /rosout, /parameter_events)")
    rec.add_argument("-o", "--output", required=True, help="output: a rosbag2 directory, or a single .mcap file")
    rec.add_argument("--duration", type=_positive, metavar="SECONDS", help="stop after this many seconds")
    rec.add_argument("--max-messages", type=int, metavar="N", help="stop after N messages in all")
    rec.add_argument("--force", action="store_true", help="replace the output if it exists")
    rec.add_argument("--quiet", action="store_true", help="no progress messages")
    rec.set_defaults(func=run_record)
