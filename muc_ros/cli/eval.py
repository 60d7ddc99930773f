"""`muc-ros eval`: score the fusion on a held-out synthetic test set (or recorded bags)."""

from __future__ import annotations

import argparse
import sys

from muc_ros.cli.options import add_threads_option, positive_int, set_threads

_EPILOG = """\
examples:
  muc-ros eval                                   # shipped checkpoint, 2000 synthetic 4-camera samples
  muc-ros eval --checkpoint runs/fusion/fusion.pt --samples 500 --out results/mine
  muc-ros eval --bags my_rig_test.mcap           # ViewEstimate topics + ground_truth topic

Writes results.json, results.md (table by number of cameras, ablation: single view, best single
view, the baselines without learning -- axis-angle average, chordal mean, chordal L1 median, the
encoder's confidence as weights (mean and median) --, JRN, JRN+SRN with both rotation mixings,
oracle inverse-variance weights), the targets against the strongest baseline, the leakage probe
(how much of each view's error its own tokens predict, muc_ros/eval/leakage.py) and
error_vs_cameras.png. Metrics: PA-MPJPE, MPJPE, PA-MPVPE (all, hands, face) in mm and the body
joints' geodesic rotation error in degrees. The test set's seed (default 777) is disjoint from the
training seeds.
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
    check_token_shapes(model.token_shapes, token_shapes(), args.checkpoint or "(shipped default)", "the simulated encoder")
    data = synthetic_test_set(body, args.samples, args.cameras, args.seed, args.cache, progress=not args.quiet)
    return data, {"simulator": {"samples": args.samples, "seed": args.seed}}


def run_eval(args: argparse.Namespace) -> int:

    from muc_ros.body import load_body_model
    from muc_ros.eval.benchmark import check_targets, evaluate
    from muc_ros.eval.leakage import LEAKAGE_CEILING, leakage_probe
    from muc_ros.eval.report import markdown_tables, write_report
    from muc_ros.fusion.model import load_model

    set_threads(args)
    try:
        body = load_body_model(path=args.body_model)
        model, blob = load_model(args.checkpoint)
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
    p.add_argument("--bags", nargs="+", help="evaluate on recorded bags instead of the simulator")
    p.add_argument("--cache", help="folder to keep the generated test set in (reused when it matches)")
    p.add_argument("--out", default="results/eval", help="output folder (default results/eval)")
    add_threads_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run_eval)
