"""`muc-ros body`: check a SMPL-X model file, export the embedded model, draw the body."""

from __future__ import annotations

import argparse
import sys
import time


def _check(args: argparse.Namespace) -> int:
    import torch

    from muc_ros.body import load_body_model
    from muc_ros.body.model_file import ModelFileError
    from muc_ros.body.uv import UVLayoutError, UVNormalMapper

    try:
        model = load_body_model(args.model, gender=args.gender, num_betas=args.num_betas,
                                num_expression=args.num_expression)
        mapper = UVNormalMapper.from_model(model, uv_obj=args.uv_obj) if (args.uv_obj or model.vt is not None) \
            else None
    except (ModelFileError, UVLayoutError, ValueError) as exc:
        print(f"body check: {exc}", file=sys.stderr)
        return 1
    kind = "embedded procedural model (no SMPL-X file given)" if model.is_embedded else "SMPL-X file"
    print(f"{kind}: {model.path}")
    print(f"  {model.num_vertices} vertices, {model.num_faces} faces, 55 joints, {model.num_output_joints} "
          f"output joints; {model.num_betas} betas, {model.num_expression} expression coefficients; "
          f"pose correctives: {'yes' if model.has_posedirs else 'none'}")
    with torch.no_grad():
        t0 = time.perf_counter()
        out = model(body_pose=torch.zeros(1, 63))
        ms = (time.perf_counter() - t0) * 1e3
    lo, hi = out.vertices[0].min(0).values, out.vertices[0].max(0).values
    print(f"  rest pose: height {float(hi[1] - lo[1]):.3f} m, arm span {float(hi[0] - lo[0]):.3f} m; "
          f"first forward {ms:.1f} ms")
    if mapper is None:
        print("  UV layout: none in the file (pass --uv-obj smplx_uv.obj for UV normal maps)")
    else:
        print(f"  UV layout: {'from ' + args.uv_obj if args.uv_obj else 'from the model file'}; "
              f"{mapper.size}x{mapper.size} map covers {float(mapper.body_mask.float().mean()):.0%}, "
              f"face crop box (u0, v0, u1, v1) = {tuple(round(x, 3) for x in mapper.face_box)}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from muc_ros.body.embedded import write_embedded_model

    print(f"wrote {write_embedded_model(args.out)}")
    return 0


def _figure(args: argparse.Namespace) -> int:
    from muc_ros.body.figure import write_figures

    write_figures(args.out, args.uv_out, model_path=args.model, uv_obj=args.uv_obj, seed=args.seed)
    print(f"wrote {args.out} and {args.uv_out}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "body", help="check a SMPL-X model file, export the embedded model, draw the body",
        description="The SMPL-X body layer. Without --model everything uses the embedded procedural "
                    "model (same layout as SMPL-X, generated on first use). Point --model at a "
                    "SMPLX_NEUTRAL.npz (or a folder holding SMPLX_{NEUTRAL,MALE,FEMALE}.npz) to use the "
                    "licensed model.",
        epilog="examples:\n  muc-ros body check --model ~/models/smplx --gender female\n"
               "  muc-ros body figure --out body.png --uv-out body_uv.png\n"
               "  muc-ros body export --out SMPLX_EMBEDDED.npz",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    bsub = p.add_subparsers(dest="body_command", metavar="<action>", required=True)

    def model_args(q: argparse.ArgumentParser) -> None:
        q.add_argument("--model", default=None, help="SMPL-X .npz file or folder (default: embedded model)")
        q.add_argument("--uv-obj", default=None, help="SMPL-X UV .obj for the UV normal maps")

    c = bsub.add_parser("check", help="load a model file, say what it holds, run one forward pass")
    model_args(c)
    c.add_argument("--gender", default="neutral", choices=("neutral", "male", "female"),
                   help="which file to take from a folder (default: %(default)s)")
    c.add_argument("--num-betas", type=int, default=10, help="shape coefficients (default: %(default)s)")
    c.add_argument("--num-expression", type=int, default=10, help="expression coefficients (default: %(default)s)")
    c.set_defaults(func=_check)
    e = bsub.add_parser("export", help="write the embedded model as a SMPL-X-format .npz")
    e.add_argument("--out", required=True, help="output .npz path")
    e.set_defaults(func=_export)
    f = bsub.add_parser("figure", help="PNG of the body (rest and random pose, front and side) and its UV maps")
    model_args(f)
    f.add_argument("--out", default="docs/images/body_model.png", help="pose panels (default: %(default)s)")
    f.add_argument("--uv-out", default="docs/images/body_uv.png", help="UV maps (default: %(default)s)")
    f.add_argument("--seed", type=int, default=3, help="random pose seed (default: %(default)s)")
    f.set_defaults(func=_figure)
