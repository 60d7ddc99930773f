"""`muc-ros sim`: write a synthetic multi-view bag (images, camera info, view estimates, ground truth)."""

from __future__ import annotations

import argparse
import sys
from typing import Tuple

from muc_ros.bag.errors import BagError
from muc_ros.bag.outputs import OutputOverlapError


def image_size(text: str) -> Tuple[int, int]:
    """'320x240' -> (320, 240)."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"image size: got '{text}', expected WIDTHxHEIGHT, e.g. 320x240") from None
    if width < 8 or height < 8:
        raise argparse.ArgumentTypeError(f"image size: got '{text}', expected at least 8x8")
    return width, height


def run_sim(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from muc_ros.sim.sim_bag import write_sim_bag

    frames = max(1, int(round(args.seconds * args.fps)))
    try:
        with tqdm(total=frames, unit="frame", desc="sim", disable=args.quiet) as bar:
            summary = write_sim_bag(args.out, num_cameras=args.cameras, seconds=args.seconds, fps=args.fps,
                                    seed=args.seed, image_size=args.image_size, images=not args.no_images,
                                    overwrite=args.force, progress=bar.update)
    except OutputOverlapError as exc:
        print(f"muc-ros sim: {exc}", file=sys.stderr)
        return 2
    except (BagError, ValueError) as exc:
        print(f"muc-ros sim: {exc}; no bag written", file=sys.stderr)
        return 1
    sizes = ", ".join(f"{cam} {w}x{h}" for cam, (w, h) in summary.image_sizes.items()) or "no images"
    print(f"wrote {summary.path}: {summary.cameras} cameras, {summary.frames} frames, "
          f"{summary.messages} messages ({sizes})")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim", help="write a synthetic multi-view bag",
        description="Write a synthetic rosbag2 MCAP bag: a person moving in front of N random cameras. Per camera "
                    "camN: /camN/image (rendered, rgb8), /camN/camera_info, /camN/view_estimate (simulated encoder); "
                    "plus /ground_truth with the true body per frame. The same --seed gives the same messages, "
                    "byte for byte.",
        epilog="example: muc-ros sim --cameras 4 --seconds 5 --fps 30 --seed 1 --out sim_bag "
               "&& muc-ros replay sim_bag --out fused_bag")
    p.add_argument("--cameras", type=int, default=4, help="number of cameras (default 4)")
    p.add_argument("--seconds", type=float, default=5.0, help="length of the recording, seconds (default 5)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second of every camera (default 30)")
    p.add_argument("--seed", type=int, default=0, help="random seed of motion, rig and encoder noise (default 0)")
    p.add_argument("--image-size", type=image_size, default=(320, 240), metavar="WxH",
                   help="largest published image; cameras are binned by an integer factor to fit (default 320x240)")
    p.add_argument("--no-images", action="store_true", help="leave out images and camera info (view estimates only)")
    p.add_argument("--out", required=True, help="output: a rosbag2 directory, or a single file ending in .mcap")
    p.add_argument("--force", action="store_true",
                   help="replace the output if it is a bag already (never a directory holding other files)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_sim)
