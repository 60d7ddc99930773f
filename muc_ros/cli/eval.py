"""`muc-ros eval`: score the fusion on a held-out synthetic test set (or recorded bags)."""

from __future__ import annotations

import argparse
import sys

from muc_ros.cli.options import add_threads_option, positive_int, set_threads
from muc_ros.eval.view_sets import VIEW_SETS

_EPILOG = """\
examples:
  muc-ros eval                                   # shipped checkpoint, 2000 synthetic 4-camera samples
  muc-ros eval --checkpoint runs/fusion/fusion.pt --samples 500 --out results/mine
  muc-ros eval --bags my_rig_test.mcap           # ViewEstimate topics + ground_truth topic
  muc-ros eval --views rendered                  # landmarks checkpoint on rendered images through MediaPipe
  muc-ros eval --real rig/ --calibration rig/calibration/Calib.qca.txt   # a calibrated rig's videos

Writes results.json, results.md (table by number of cameras, ablation: single view, best single
view, the baselines without learning -- axis-angle average, chordal mean, chordal L1 median, the
encoder's confidence as weights (mean and median) --, JRN, JRN+SRN with both rotation mixings,
oracle inverse-variance weights), the targets against the strongest baseline, the leakage probe
(how much of each view's error its own tokens predict, muc_ros/eval/leakage.py) and
error_vs_cameras.png. Metrics: PA-MPJPE, MPJPE, PA-MPVPE (all, hands, face) in mm and the body
joints' geodesic rotation error in degrees. The test set's seed (default 777) is disjoint from the
training seeds.

--real DIR: a folder of synchronised videos of a calibrated rig (one camera per file, or a videos/
subfolder) and --calibration FILE (.qca.txt, .toml or .yaml, cameras named like the files). The
videos go through the landmark encoder and every fusion method; the calibration gives each
encoder its intrinsics and triangulates the reference (never used by the fusion). Writes
results.json and results.md: PA-MPJPE against the triangulated limb landmarks per camera and per
method, and the frames where a camera had the person's left and right swapped.
"""


def _test_data(args: argparse.Namespace, body, model):
    """(FusionTensors, source description) from the bags or the simulator; ValueError when unusable."""
    from muc_ros.eval.benchmark import synthetic_test_set
    from muc_ros.fusion.data import tensors_from_pairs
    from muc_ros.fusion.model import check_token_shapes
    from muc_ros.sim.tokens import token_shapes

    if args.bags:
        from muc_ros.train.bag_data import pairs_from_bag

        pairs = [p for path in args.bags for p in pairs_from_bag(path)]
        usable = [(views[:args.cameras], gt) for views, gt in pairs if len(views) >= args.cameras]
        if not usable:
            raise ValueError(f"{', '.join(args.bags)}: no frame has {args.cameras} views with ground truth")
        return tensors_from_pairs(usable, body, args.cameras, model.token_shapes), {"bags": args.bags}
    if args.views == "simulated":
        check_token_shapes(model.token_shapes, token_shapes(), args.checkpoint or "(shipped default)",
                           "the simulated encoder")
        data = synthetic_test_set(body, args.samples, args.cameras, args.seed, args.cache, progress=not args.quiet)
        return data, {"simulator": {"samples": args.samples, "seed": args.seed}}
    from muc_ros.encoder.landmarks.tokens import token_shapes as landmark_token_shapes
    from muc_ros.eval.view_sets import landmark_test_set, rendered_test_set

    check_token_shapes(model.token_shapes, landmark_token_shapes(), args.checkpoint or "(shipped landmarks)",
                       "the landmarks encoder")
    if args.views == "landmarks":
        data = landmark_test_set(body, args.samples, args.cameras, args.seed, args.cache, progress=not args.quiet)
        return data, {"landmark view model": {"samples": args.samples, "complete": len(data), "seed": args.seed}}
    data = rendered_test_set(body, args.sequences, args.cameras, args.seed, args.cache, progress=not args.quiet)
    return data, {"rendered images, landmark encoder": {"sequences": args.sequences, "complete": len(data),
                                                        "seed": args.seed}}


def run_real_eval(args: argparse.Namespace) -> int:
    """`muc-ros eval --real DIR --calibration FILE` (see the epilog)."""
    import os

    from muc_ros.body import load_body_model
    from muc_ros.eval.real import (encode_videos, markdown, open_rig, real_pipelines, score_frames, video_files,
                                  write_real_report)
    from muc_ros.geometry.calibration import CalibrationError

    if not args.calibration:
        print("muc-ros eval: --real needs --calibration FILE (the rig's calibration, for the reference)", file=sys.stderr)
        return 2
    if not os.path.isfile(args.calibration):
        print(f"muc-ros eval: --calibration {args.calibration}: no such file", file=sys.stderr)
        return 2
    set_threads(args)
    try:
        video_files(args.real)
    except ValueError as exc:  # not a folder, no videos in it
        print(f"muc-ros eval: {exc}", file=sys.stderr)
        return 2
    try:
        open_rig(args.real, args.calibration)
    except CalibrationError as exc:  # a calibration that cannot serve as the reference
        print(f"muc-ros eval: {exc}", file=sys.stderr)
        return 1
    try:
        body = load_body_model(path=args.body_model)
        pipelines = real_pipelines(body, args.checkpoint)
    except ValueError as exc:  # missing / foreign checkpoint, model files
        print(f"muc-ros eval: {exc}", file=sys.stderr)
        return 2
    try:
        cameras, frames = encode_videos(args.real, args.calibration, body, args.frames, progress=not args.quiet)
    except ValueError as exc:  # a video that cannot be read
        print(f"muc-ros eval: {exc}", file=sys.stderr)
        return 1
    results = score_frames(cameras, frames, pipelines, progress=not args.quiet)
    info = {"videos": str(args.real), "calibration": str(args.calibration),
            "checkpoint": args.checkpoint or "shipped default (landmarks)", "frames_read": len(frames)}
    paths = write_real_report(results, info, args.out)
    print(markdown(results, info))
    print("written: " + ", ".join(paths.values()))
    return 0


def run_eval(args: argparse.Namespace) -> int:
    from muc_ros.bag.outputs import OutputOverlapError, check_output

    try:
        check_output(args.out, [args.checkpoint, args.body_model, *(args.bags or []), args.real, args.calibration])
    except OutputOverlapError as exc:
        print(f"muc-ros eval: {exc}", file=sys.stderr)
        return 2
    if args.real:
        return run_real_eval(args)

    from muc_ros.body import load_body_model
    from muc_ros.eval.benchmark import check_targets, evaluate
    from muc_ros.eval.leakage import LEAKAGE_CEILING, leakage_probe
    from muc_ros.eval.report import markdown_tables, write_report
    from muc_ros.fusion.model import default_checkpoint, load_model

    set_threads(args)
    try:
        body = load_body_model(path=args.body_model)
        model, blob = load_model(args.checkpoint or (default_checkpoint("landmarks") if args.views != "simulated" else None))
        data, source = _test_data(args, body, model)
    except ValueError as exc:  # missing / foreign checkpoint, token sizes, unreadable bags, model files
        print(f"muc-ros eval: {exc}", file=sys.stderr)
        return 2
    results = evaluate(model, body, data, args.cameras, args.mixing, progress=not args.quiet)
    targets = check_targets(results, args.cameras)
    leakage = None
    if len(data) >= 5:  # enough samples to split for the probe
        probe = leakage_probe(data.data)
        leakage = {"r2": probe.r2, "oracle_r2": probe.oracle_r2, "ceiling": LEAKAGE_CEILING, "rows": probe.rows}
    meta = {"checkpoint": args.checkpoint or "shipped default", "mixing": args.mixing, "samples": len(data),
            "body_model": "embedded" if body.is_embedded else body.path, "source": source,
            "checkpoint_metrics": blob.get("metrics", {})}
    paths = write_report(results, targets, meta, args.out, leakage)
    print(markdown_tables(results, targets, leakage))
    print("written: " + ", ".join(paths.values()))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="score the fusion: error by number of cameras and ablation (JSON, Markdown, PNG)",
                       description=__doc__, epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", help="fusion checkpoint (default: the shipped one)")
    p.add_argument("--body-model", help="SMPL-X .npz file or folder (default: the embedded model)")
    p.add_argument("--samples", type=positive_int, default=2000, help="synthetic test samples (default 2000)")
    p.add_argument("--seed", type=int, default=777, help="test-set seed (default 777; training uses 1 and 1001)")
    p.add_argument("--cameras", type=positive_int, default=4, help="largest number of cameras in the table (default 4)")
    p.add_argument("--mixing", choices=("axis_angle", "so3"), default="axis_angle",
                   help="rotation mixing of the main rows (default axis_angle; the other one gets its own row)")
    p.add_argument("--views", choices=VIEW_SETS, default="simulated",
                   help="test views: the simulated encoder's (default), the landmark view model's, or rendered images "
                        "through the real landmark encoder (the last two score the landmarks checkpoint by default)")
    p.add_argument("--sequences", type=positive_int, default=10,
                   help="--views rendered: rendered 4 s sequences at 10 fps (default 10)")
    p.add_argument("--bags", nargs="+", help="evaluate on recorded bags instead of the simulator")
    p.add_argument("--real", metavar="DIR", help="evaluate on a calibrated rig's videos (needs --calibration)")
    p.add_argument("--calibration", metavar="FILE", help="with --real: the rig's calibration (.qca.txt, .toml, .yaml)")
    p.add_argument("--frames", type=positive_int, metavar="N", help="with --real: read at most N frames per video")
    p.add_argument("--cache", help="folder to keep the generated test set in (reused when it matches)")
    p.add_argument("--out", default="results/eval", help="output folder (default results/eval)")
    add_threads_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run_eval)
