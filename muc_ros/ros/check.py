"""`muc-ros check`: verify the installation and say which models and defaults are in use."""

from __future__ import annotations

import argparse
import importlib.util
import os


def run_check(args: argparse.Namespace) -> int:
    import muc_msgs.msg  # noqa: F401  (the check is that these import)
    import rclpy  # noqa: F401
    import torch

    from muc_ros import __version__
    from muc_ros.body import load_body_model
    from muc_ros.fusion.model import ENCODER_CHECKPOINTS, default_checkpoint

    print(f"muc_ros {__version__}: rclpy and muc_msgs import; torch {torch.__version__}, "
          f"CUDA {'available' if torch.cuda.is_available() else 'not available'}")
    model = load_body_model(path=args.body_model)
    kind = "embedded procedural model (no SMPL-X file given)" if model.is_embedded else str(model.path)
    print(f"body model: {kind}, {model.num_vertices} vertices, {model.num_betas} betas")
    ok = True
    for encoder in ["simulated", *ENCODER_CHECKPOINTS]:
        path = default_checkpoint(encoder)
        present = os.path.isfile(path)
        ok &= present
        print(f"fusion checkpoint for the {encoder} encoder: {path} ({'present' if present else 'MISSING'})")
    landmarks = importlib.util.find_spec("mediapipe") is not None
    print("encoder backends: simulated (always); landmarks "
          + ("(mediapipe installed)" if landmarks else "(not installed: scripts/setup.sh --with-landmarks)")
          + "; smplerx (needs your smpler_x_*.pth.tar: checkpoint parameter)")
    return 0 if ok else 1


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="verify the installation and show which models are in use",
                       description="Import every layer, load the body model and list the fusion checkpoints "
                       "and encoder backends available. Exit status 1 when a shipped file is missing.")
    p.add_argument("--body-model", default=None, help="SMPL-X file or folder to check (default: embedded model)")
    p.set_defaults(func=run_check)
