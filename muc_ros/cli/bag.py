"""`muc-ros bag info | play | record | from-videos`: the bag tools, with ros2 bag's flag names.

info reads any rosbag2 bag (MCAP or sqlite3, directory or single file) without ROS; play and
record talk to the ROS graph (muc_ros.ros.bag_play / bag_record, the only parts that need rclpy);
from-videos writes a camera bag from video files (muc_ros.bag.videos).
Where ours had other names first they stay as aliases (--start for --start-offset, --duration for
--playback-duration). Everything after --ros-args goes to the player's or recorder's node.
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime

from muc_ros.bag.errors import BagError
from muc_ros.bag.outputs import OutputOverlapError


def run_info(args: argparse.Namespace) -> int:
    from muc_ros.bag.info import describe_bag

    try:
        lines = describe_bag(args.bag, verify=args.verify)
    except BagError as exc:
        print(f"muc-ros bag info: {exc}", file=sys.stderr)
        return 1
    print("\n".join(lines))
    return 0


def _topic_filter(args: argparse.Namespace, everything: bool):
    from muc_ros.core.topic_filter import TopicFilter

    return TopicFilter(all=everything, topics=args.topics or [], regex=args.regex,
                       exclude_regex=args.exclude_regex, exclude_topics=args.exclude_topics or [])


def _qos_overrides(args: argparse.Namespace) -> dict:
    if not args.qos_profile_overrides_path:
        return {}
    from muc_ros.ros.bag_graph import qos_overrides

    return qos_overrides(args.qos_profile_overrides_path)


def run_play(args: argparse.Namespace) -> int:
    from muc_ros.ros.bag_play import PlayOptions, parse_remaps, play

    try:
        options = PlayOptions(rate=args.rate, loop=args.loop, filter=_topic_filter(args, not (args.topics or args.regex)),
                              start_offset_s=args.start_offset, duration_s=args.playback_duration,
                              clock_hz=args.clock, clock_each_message=args.clock_topics_all, delay_s=args.delay,
                              wait_for_subscribers_s=args.wait_for_subscribers, remaps=parse_remaps(args.remap or []),
                              qos_overrides=_qos_overrides(args), ros_args=args.ros_args, quiet=args.quiet)
    except ValueError as exc:
        print(f"muc-ros bag play: {exc}", file=sys.stderr)
        return 2
    try:
        return play(args.bag, options)
    except (BagError, ValueError) as exc:
        print(f"muc-ros bag play: {exc}", file=sys.stderr)
        return 1


def run_record(args: argparse.Namespace) -> int:
    from muc_ros.ros.bag_record import RecordOptions, record

    args.topics = (args.topics or []) + (args.topics_positional or [])
    if not (args.all or args.topics or args.regex):
        print("muc-ros bag record: name the topics to record (--topics), a --regex, or -a/--all", file=sys.stderr)
        return 2
    output = args.output or datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")  # ros2 bag record's default
    try:
        options = RecordOptions(filter=_topic_filter(args, args.all), duration_s=args.duration,
                                max_messages=args.max_messages, max_bag_size=args.max_bag_size or None,
                                max_bag_duration_s=args.max_bag_duration or None, use_sim_time=args.use_sim_time,
                                qos_overrides=_qos_overrides(args), ros_args=args.ros_args, overwrite=args.force,
                                quiet=args.quiet)
    except ValueError as exc:
        print(f"muc-ros bag record: {exc}", file=sys.stderr)
        return 2
    try:
        return record(output, options)
    except OutputOverlapError as exc:
        print(f"muc-ros bag record: {exc}", file=sys.stderr)
        return 2
    except (BagError, ValueError) as exc:
        print(f"muc-ros bag record: {exc}", file=sys.stderr)
        return 1


def run_from_videos(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from muc_ros.bag.videos import check_names, default_names, from_videos
    from muc_ros.geometry.calibration import CalibrationError, match_calibrations, read_calibration

    try:
        names = check_names(args.names or default_names(len(args.videos)), len(args.videos))
    except ValueError as exc:
        print(f"muc-ros bag from-videos: {exc}", file=sys.stderr)
        return 2
    try:
        calibrations = {}
        if args.calibration:
            cameras = [c for path in args.calibration for c in read_calibration(path)]
            calibrations = match_calibrations(cameras, names, source=", ".join(args.calibration))
        with tqdm(unit="frame", desc="from-videos", disable=args.quiet) as bar:
            def progress(n: int, total) -> None:
                bar.total = total
                bar.update(n)

            summary = from_videos(args.out, args.videos, names, fps=args.fps, start_s=args.start,
                                  max_frames=args.max_frames, calibrations=calibrations,
                                  image_format=args.image_format, scale=args.scale, overwrite=args.force,
                                  progress=progress, inputs=args.calibration or ())
    except OutputOverlapError as exc:
        print(f"muc-ros bag from-videos: {exc}", file=sys.stderr)
        return 2
    except (BagError, CalibrationError, ValueError) as exc:
        print(f"muc-ros bag from-videos: {exc}", file=sys.stderr)
        return 1
    sizes = ", ".join(f"{n} {w}x{h}" for n, (w, h) in summary.sizes.items())
    print(f"wrote {summary.path}: {summary.frames} frames per camera at {summary.fps:g} fps ({sizes}); "
          f"camera_info for {', '.join(summary.calibrated) or 'no camera (no --calibration)'}")
    hint = fusion_rate_hint(summary.fps)
    if hint:
        print(hint)
    return 0


def fusion_rate_hint(fps: float) -> str:
    """For cameras faster than the fusion's default min_period allows: the setting that fits their
    rate (min_period just below the frame period, slop half of it), else ''."""
    from muc_ros.core.params import FUSION_PARAMS

    default = next(p.default for p in FUSION_PARAMS if p.name == "min_period")
    if not fps > 0 or 1.0 / fps > default:
        return ""
    return (f"note: at {fps:g} fps the frames are {1e3 / fps:.1f} ms apart, less than the fusion's default "
            f"min_period ({1e3 * default:g} ms): fuse with -p min_period:={0.9 / fps:.4f} -p slop:={0.5 / fps:.4f}")


def _number(minimum: float, strict: bool, kind=float):
    """argparse type: a number (of `kind`) > minimum (strict) or >= minimum."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            value = None
        if value is None or not (value > minimum if strict else value >= minimum):
            sign = ">" if strict else ">="
            raise argparse.ArgumentTypeError(f"got '{text}', expected {'an integer' if kind is int else 'a number'} "
                                             f"{sign} {minimum:g}")
        return value
    return parse


_positive, _non_negative = _number(0, True), _number(0, False)


def _split_size(text: str) -> int:
    """argparse type of -b: 0 (no split) or at least rosbag2's smallest MCAP split size."""
    from muc_ros.bag.io import MIN_SPLIT_BYTES

    value = _number(0, False, int)(text)
    if 0 < value < MIN_SPLIT_BYTES:
        raise argparse.ArgumentTypeError(f"got {value}, expected 0 (no split) or at least {MIN_SPLIT_BYTES} bytes")
    return value


def _add_filter_options(parser: argparse.ArgumentParser, verb: str) -> None:
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help=f"{verb} these topics")
    parser.add_argument("-e", "--regex", default="", metavar="REGEX",
                        help=f"{verb} the topics a part of whose name matches this regular expression")
    parser.add_argument("-x", "--exclude-regex", default="", metavar="REGEX",
                        help=f"do not {verb} the topics a part of whose name matches this regular expression")
    parser.add_argument("--exclude-topics", nargs="+", metavar="TOPIC", help=f"do not {verb} these topics")
    parser.add_argument("--qos-profile-overrides-path", metavar="FILE",
                        help="YAML file of topic -> QoS profile (history, depth, reliability, durability, deadline, "
                             "lifespan, liveliness, liveliness_lease_duration), as ros2 bag reads it")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bag", help="inspect, play and record rosbag2 MCAP bags",
                       description="Bag tools with ros2 bag's flags (ros2 bag itself is not available from PyPI "
                                   "wheels). play and record take --ros-args for their node.")
    bag = p.add_subparsers(dest="bag_command", metavar="<bag command>")

    def show_help(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=show_help)

    info = bag.add_parser("info", help="topics, types, message counts, duration of a bag",
                          description="Print a bag's files, size, storage, ROS distribution, duration, start and end, "
                                      "and per topic its type, message count, rate and recorded QoS. Reads rosbag2 "
                                      "directories (MCAP or sqlite3, split or not) and single .mcap files, including "
                                      "bags written by rosbags or ros2 bag.")
    info.add_argument("bag", help="rosbag2 directory or .mcap file")
    info.add_argument("--verify", action="store_true",
                      help="read every byte: check the summary, data-section and chunk CRCs, chunk sizes, message "
                           "indexes and statistics against the data (exit 1 naming the file and the byte offset of "
                           "any damage); replay and play always do this")
    info.set_defaults(func=run_info)

    play = bag.add_parser("play", help="publish a bag's messages into the ROS graph with the recorded timing",
                          description="Publish the serialized messages of a bag on their topics, with the recorded "
                                      "QoS and timing (log time). Needs rclpy and the message packages.",
                          epilog="examples:\n  muc-ros bag play run/ -l --clock 100     # loop, /clock at 100 Hz "
                                 "(use_sim_time)\n  muc-ros bag play run/ -r 0.5 --topics /cam0/image --remap "
                                 "/cam0/image:=/left/image",
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    play.add_argument("bag", help="rosbag2 directory or .mcap file")
    play.add_argument("-r", "--rate", type=_positive, default=1.0, help="playback speed factor (default 1.0)")
    play.add_argument("-l", "--loop", action="store_true", help="start again at the end (until Ctrl-C)")
    _add_filter_options(play, "play")
    play.add_argument("--start-offset", "--start", dest="start_offset", type=_non_negative, default=0.0,
                      metavar="SECONDS", help="start this many seconds into the bag (default 0)")
    play.add_argument("--playback-duration", "--duration", dest="playback_duration", type=_positive,
                      metavar="SECONDS", help="play at most this many seconds of the bag")
    clock = play.add_mutually_exclusive_group()
    clock.add_argument("--clock", type=_positive, nargs="?", const=40.0, default=0.0, metavar="HZ",
                       help="publish the bag time on /clock at HZ (default 40 when given without a value), with the "
                            "clock QoS; a /clock recorded in the bag is then not played")
    clock.add_argument("--clock-topics-all", action="store_true",
                       help="publish the bag time on /clock just before each played message")
    play.add_argument("-m", "--remap", nargs="+", metavar="OLD:=NEW", help="publish topic OLD of the bag as NEW")
    play.add_argument("-d", "--delay", type=_non_negative, default=0.0, metavar="SECONDS",
                      help="sleep this long before playing (each loop; default 0)")
    play.add_argument("--wait-for-subscribers", type=_non_negative, default=0.0, metavar="SECONDS",
                      help="before playing, wait up to this long until every topic has a subscriber (default 0)")
    play.add_argument("--quiet", action="store_true", help="no progress bar")
    play.set_defaults(func=run_play, ros_args=[], takes_ros_args=True)

    rec = bag.add_parser("record", help="record live topics into a rosbag2 MCAP bag",
                         description="Subscribe to topics as serialized messages and write them, with the publishers' "
                                     "offered QoS and the full message definitions, into a rosbag2 MCAP bag. Topics "
                                     "that appear later are picked up. Stop with Ctrl-C (or --duration / "
                                     "--max-messages); the bag is complete only once the command has ended.",
                         epilog="examples:\n  muc-ros bag record -a -o run -d 60          # a new file every minute\n"
                                "  muc-ros bag record -e '/cam[0-9]/view_estimate' --topics /fused_body -o views\n"
                                "  muc-ros bag record -a -x image -b 500000000  # no images, files of 500 MB",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    rec.add_argument("topics_positional", nargs="*", metavar="TOPIC", help="topics to record (as --topics)")
    rec.add_argument("-a", "--all", "--all-topics", dest="all", action="store_true",
                     help="record every topic (except /rosout, /parameter_events and hidden topics)")
    _add_filter_options(rec, "record")
    rec.add_argument("-o", "--output", help="output: a rosbag2 directory, or a single .mcap file "
                                            "(default: rosbag2_<date>-<time> here, as ros2 bag record names it)")
    rec.add_argument("-s", "--storage", default="mcap", choices=("mcap",), help="storage (only mcap is written)")
    rec.add_argument("-d", "--max-bag-duration", type=_positive, default=0, metavar="SECONDS",
                     help="start a new file after this many seconds (0 = one file); the files share one metadata.yaml")
    rec.add_argument("-b", "--max-bag-size", type=_split_size, default=0, metavar="BYTES",
                     help="start a new file once the current one has this many bytes (0 = one file; at least 1024)")
    rec.add_argument("--use-sim-time", action="store_true",
                     help="log times from /clock; nothing is written before the first /clock message")
    rec.add_argument("--duration", type=_positive, metavar="SECONDS", help="stop after this many seconds")
    rec.add_argument("--max-messages", type=_number(0, True, int), metavar="N", help="stop after N messages in all")
    rec.add_argument("--force", action="store_true",
                     help="replace the output if it is a bag already (never a directory holding other files)")
    rec.add_argument("--quiet", action="store_true", help="no progress messages")
    rec.set_defaults(func=run_record, ros_args=[], takes_ros_args=True)

    vid = bag.add_parser(
        "from-videos", help="turn synchronised video files (one per camera) into a rosbag2 MCAP bag",
        description="Write one camera per video file: /<name>/image (sensor_msgs/Image rgb8) or "
                    "/<name>/image/compressed (CompressedImage jpeg), and /<name>/camera_info when a calibration "
                    "is given. Frame i of every file gets the same stamp (start + i / fps); the bag ends with the "
                    "shortest file. Replay it with `muc-ros replay BAG --out fused.mcap --encoder landmarks`.",
        epilog="example: muc-ros bag from-videos --out lab.mcap videos/cam01.mp4 videos/cam02.mp4 "
               "--calibration Calib.qca.txt --scale 0.5 --image-format jpeg")
    vid.add_argument("videos", nargs="+", metavar="VIDEO", help="video files, one per camera, in camera order")
    vid.add_argument("--out", required=True, help="output: a rosbag2 directory, or a single file ending in .mcap")
    vid.add_argument("--names", nargs="+", metavar="NAME", help="camera names, one per video (default cam0 cam1 ...)")
    vid.add_argument("--fps", type=_positive, help="frame rate of the videos (default: the first file's container "
                                                   "rate; give it when that is wrong)")
    vid.add_argument("--start", type=_non_negative, default=0.0, metavar="SECONDS",
                     help="skip this many seconds at the start of every file (default 0)")
    vid.add_argument("--max-frames", type=_number(0, True, int), metavar="N", help="write at most N frames per camera")
    vid.add_argument("--calibration", nargs="+", metavar="FILE",
                     help="camera calibration: a Qualisys .qca.txt or a Pose2Sim .toml (all cameras), or OpenCV / ROS "
                          "camera .yaml files (one per camera); matched to the cameras by name, else in order. "
                          "Fills /<name>/camera_info (K and distortion, scaled to --scale)")
    vid.add_argument("--image-format", choices=("raw", "jpeg"), default="raw",
                     help="raw: sensor_msgs/Image rgb8 on /<name>/image (default); jpeg: CompressedImage on "
                          "/<name>/image/compressed (about 10x smaller)")
    vid.add_argument("--scale", type=_positive, default=1.0,
                     help="resize the frames by this factor (e.g. 0.5 for half width and height; default 1)")
    vid.add_argument("--force", action="store_true", help="replace the output if it exists")
    vid.add_argument("--quiet", action="store_true", help="no progress bar")
    vid.set_defaults(func=run_from_videos)
