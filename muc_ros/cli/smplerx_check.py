"""`muc-ros smplerx-check`: tell whether a file is a loadable SMPLer-X checkpoint, before a node needs it."""

from __future__ import annotations

import argparse
import sys

EXIT_BAD_FILE = 2


def run_check(args: argparse.Namespace) -> int:
    from muc_ros.encoder.smplerx import SIZES, CheckpointError, load_checkpoint

    try:
        model, report = load_checkpoint(args.checkpoint, size=args.size, strict=not args.non_strict)
    except (CheckpointError, FileNotFoundError) as exc:
        print(f"smplerx-check: {exc}", file=sys.stderr)
        return EXIT_BAD_FILE
    size = SIZES[report.size]
    print(report.summary())
    print(f"{sum(p.numel() for p in model.parameters()):,} parameters (expected {size.num_params:,}); "
          f"ViT {size.embed_dim} wide, {size.depth} blocks; task tokens (31, {size.embed_dim}); "
          f"use it with: backend:=smplerx checkpoint:={args.checkpoint}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "smplerx-check",
        help="check a SMPLer-X checkpoint file (size, key naming, missing keys)",
        description="Load a SMPLer-X checkpoint (smpler_x_{s32,b32,l32,h32}.pth.tar from the SMPLer-X "
        "model zoo) the way the smplerx encoder backend does, and report its size, key naming "
        "(current or legacy) and any missing or unexpected keys. Exit 0 when it loads, 2 when not.",
        epilog="example: muc-ros smplerx-check ~/models/smpler_x_b32.pth.tar --size b32",
    )
    p.add_argument("checkpoint", help="path of the .pth.tar file")
    p.add_argument("--size", choices=("s32", "b32", "l32", "h32"), help="fail unless the file is this size")
    p.add_argument("--non-strict", action="store_true", help="report missing/unexpected keys instead of failing")
    p.set_defaults(func=run_check)
