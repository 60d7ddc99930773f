"""`muc-ros train`: train the fusion networks (JRN, then SRN) from a YAML config."""

from __future__ import annotations

import argparse
import sys

_EPILOG = """\
examples:
  muc-ros train --config muc_ros/config/train_default.yaml            # the shipped CPU recipe (~25 min, 2 cores)
  muc-ros train --config muc_ros/config/train_default.yaml --resume   # continue from <output>/last.pt
  muc-ros train --config muc_ros/config/train_bags.yaml               # your own recorded multi-view bags

The config names the data (simulator or bags with ViewEstimate topics + a ground_truth topic), the
model sizes, and per stage the epochs, batch size, Adam learning rate and loss weights. Checkpoints
carry their config and the muc_ros version; <output>/fusion.pt is the final one, usable with
`muc-ros eval --checkpoint` and the fusion node's `checkpoint` parameter.
"""


def run_train(args: argparse.Namespace) -> int:
    from muc_ros.bag.outputs import OutputOverlapError, check_output
    from muc_ros.train.config import load_train_config
    from muc_ros.train.loop import Trainer

    try:
        config = load_train_config(args.config)
    except ValueError as exc:
        print(f"muc-ros train: {exc}", file=sys.stderr)
        return 2
    if args.output:
        config.output = args.output
    if args.threads:
        config.threads = args.threads
    inputs = [args.config, config.body_model_path, *config.data.train_bags, *config.data.val_bags]
    try:
        check_output(config.output, inputs, option="output folder")
    except OutputOverlapError as exc:
        print(f"muc-ros train: {exc}", file=sys.stderr)
        return 2
    try:
        path = Trainer(config, progress=not args.quiet).run(resume=args.resume)
    except ValueError as exc:  # bad data, token sizes, bags, a missing last.pt for --resume
        print(f"muc-ros train: {exc}", file=sys.stderr)
        return 2
    print(f"final checkpoint: {path}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the fusion networks (JRN + SRN) from a YAML config",
                       description=__doc__, epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True, help="training YAML (see muc_ros/config/train_default.yaml)")
    p.add_argument("--resume", action="store_true", help="continue from <output>/last.pt")
    p.add_argument("--output", help="override the config's output folder")
    p.add_argument("--threads", type=int, help="override the config's torch thread count")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run_train)
