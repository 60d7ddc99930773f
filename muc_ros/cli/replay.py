"""`muc-ros replay`: run the pipeline offline over a bag and write the fused results to a new bag."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Dict, List

from muc_ros.bag.errors import BagError
from muc_ros.bag.outputs import OutputOverlapError
from muc_ros.cli.options import add_threads_option, positive_int, set_threads


def _parameter(text: str) -> tuple:
    """'name:=value' -> (name, YAML-parsed value), like --ros-args -p."""
    from muc_ros.core.param_file import parameter_argument
    from muc_ros.core.params import ParameterError

    try:
        return parameter_argument(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def collect_params(args: argparse.Namespace) -> Dict[str, Any]:
    """The fusion node's parameters from --params-file (as rclpy reads it for /fusion_node), then -p."""
    from muc_ros.core.param_file import node_parameters

    params: Dict[str, Any] = node_parameters(args.params_file, "/fusion_node") if args.params_file else {}
    params.update(dict(args.param or []))
    return params


def two_significant(value: float) -> str:
    """0.0873 -> '0.087', 1.54 -> '1.5', 12.3 -> '12', 154 -> '150'."""
    if not math.isfinite(value) or value <= 0:
        return f"{value:g}"
    digits = 1 - int(math.floor(math.log10(value)))
    rounded = round(value, digits)
    return f"{rounded:.{max(digits, 0)}f}"


def summary_lines(result) -> List[str]:
    lines = [
        f"wrote {result.output}: {result.fused} fused bodies from {len(result.view_topics)} view topics "
        f"({result.inputs}{', encoder ' + result.encoder if result.encoder else ''}: {', '.join(result.view_topics)})",
        f"speed: {result.bag_s:.2f} s of bag in {result.wall_s:.2f} s = {two_significant(result.realtime_factor)}x "
        "real time",
    ]
    counters = result.stats.counters
    lines.append(f"sets fused: {counters.get('sets_fused', 0)}, partial: {counters.get('partial_sets', 0)}")
    dropped = {k: v for k, v in sorted(result.dropped.items()) if v}
    if dropped:
        lines.append("dropped: " + ", ".join(f"{k} {v}" for k, v in dropped.items()))
    without_person = counters.get("frames_without_person", 0)
    if without_person:
        lines.append(f"images without a person: {without_person}")
    return lines


def run_replay(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from muc_ros.core.param_file import ParamFileError
    from muc_ros.core.params import ParameterError
    from muc_ros.core.replay import REPLAY_WORKERS, replay_bag
    from muc_ros.fusion.model import CheckpointError

    set_threads(args)
    try:
        params = collect_params(args)
        with tqdm(unit="msg", desc="replay", disable=args.quiet, delay=1.0) as bar:  # no bar for a quick refusal
            def progress(n: int, total: int) -> None:
                bar.total = total
                bar.update(n)

            def warn(message: str) -> None:
                bar.write(f"muc-ros replay: warning: {message}", file=sys.stderr)

            result = replay_bag(args.bag, args.out, params=params, inputs=args.inputs, encoder=args.encoder,
                                encoder_seed=args.encoder_seed, overwrite=args.force, progress=progress,
                                workers=args.workers or REPLAY_WORKERS, image_transport=args.image_transport,
                                warn=warn)
    except OutputOverlapError as exc:
        print(f"muc-ros replay: {exc}", file=sys.stderr)
        return 2
    except (ParameterError, ParamFileError, CheckpointError) as exc:
        print(f"muc-ros replay: {exc}; no output written", file=sys.stderr)
        return 2
    except (BagError, ValueError) as exc:
        print(f"muc-ros replay: {exc}; no output written", file=sys.stderr)
        return 1
    print("\n".join(summary_lines(result)))
    if result.ground_truth:
        from muc_ros.eval.body_metrics import metric_table, read_views_and_truth

        views, _ = read_views_and_truth(result.output)  # the views the output bag holds: what was fused
        print("\n".join(metric_table(result.bodies, result.ground_truth, result.body_model, views)))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay", help="run the pipeline offline over a bag (no DDS), write a new bag",
        description="Run the fusion node's pipeline over a bag in log-time order, with the bag's time as the clock: "
                    "ViewEstimate topics are fused directly; images go through an encoder first (--inputs). "
                    "The output bag holds the inputs used plus /fused_body (muc_msgs/FusedBody), /mesh "
                    "(muc_msgs/BodyMesh) and /markers (visualization_msgs/MarkerArray). With /ground_truth in the "
                    "bag, the error of the fused bodies is printed beside the baselines without learning (average, "
                    "chordal mean, chordal L1 median, encoder confidence weights) fusing the same views.",
        epilog="example: muc-ros replay sim_bag --out fused.mcap -p fusion_mode:=average")
    p.add_argument("bag", help="input: rosbag2 directory or .mcap file")
    p.add_argument("--out", required=True, help="output: a rosbag2 directory, or a single file ending in .mcap")
    p.add_argument("--params-file", metavar="YAML",
                   help="ROS 2 parameter file, read as rclpy reads it for /fusion_node: the '/**' section, then "
                        "'/fusion_node' (use_sim_time and the like are accepted and have no effect offline)")
    p.add_argument("-p", "--param", action="append", type=_parameter, metavar="NAME:=VALUE",
                   help="a fusion node parameter, e.g. -p fusion_mode:=jrn -p max_wait:=0.05 (repeatable)")
    p.add_argument("--inputs", choices=("auto", "views", "images"), default="auto",
                   help="fuse the bag's ViewEstimates ('views'), run the encoder on its images first ('images'), "
                        "or 'auto': views when there are any (default)")
    p.add_argument("--encoder", default=None,
                   help="encoder backend for images (default: 'simulated' when the bag has /ground_truth, else "
                        "'landmarks'); for views the fusion checkpoint follows the views' encoder_name")
    p.add_argument("--image-transport", choices=("auto", "raw", "compressed"), default="auto",
                   help="read each camera's sensor_msgs/Image ('raw') or its <image>/compressed CompressedImage "
                        "('compressed'); 'auto' takes raw where a camera has both (default)")
    p.add_argument("--encoder-seed", type=int, default=0,
                   help="seed of the simulated encoder (use the bag's --seed to reproduce `muc-ros sim`)")
    add_threads_option(p)
    p.add_argument("--workers", type=positive_int, metavar="N",
                   help="batches of sets fused at once, each on a thread of its own with --threads torch threads "
                        "(default: one per core, at most 2; on 2 cores 1.6x the speed of one)")
    p.add_argument("--force", action="store_true",
                   help="replace the output if it is a bag already (never the input, nor a directory holding other files)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_replay)
