"""`muc-ros demo`: the whole pipeline on a synthetic 4-camera recording, on the embedded defaults.

1. `muc-ros sim`: a person moving in front of 4 random uncalibrated cameras -> recording/ (MCAP).
2. `muc-ros replay`: the fusion node's own core over it (same synchroniser, JRN + SRN with the
   shipped checkpoint) -> fused.mcap, with FusedBody, mesh and markers.
3. The error table against the recording's ground truth: each single view, then fused over every
   subset of 2, 3 and 4 cameras beside the baselines without learning on the same subsets (axis-angle
   average, chordal mean, chordal L1 median, encoder confidence weights; demo_metrics.md), and a
   contact sheet PNG (contact_sheet.png).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Dict, List

from muc_ros.cli.options import add_threads_option, set_threads, spec_option
from muc_ros.core.params import FUSION_PARAMS
from muc_ros.geometry.types import FUSION_MODES

VIEW_TYPE = "muc_msgs/msg/ViewEstimate"


def metrics_by_cameras(recording: Path, pipeline, body_model) -> Dict[str, Dict[str, float]]:
    """Mean errors (mm; body geodesic in degrees) of the single views and, for k = 2..N cameras, of
    the fusion and of every baseline without learning (fusion.baselines) on the same sets.

    For k cameras every one of the C(N, k) camera subsets is fused (its first camera is the
    reference) and scored in the reference camera's frame; single views in their own frame.
    Rows: "single view (mean over cameras)", "best single camera (<id>)", "fused, <k> cameras",
    "<baseline>, <k> cameras".
    """
    from itertools import combinations

    from muc_ros.eval.body_metrics import BATCH, params_errors, read_views_and_truth, stamp_groups
    from muc_ros.fusion.baselines import BASELINES
    from muc_ros.fusion.pipeline import FusionPipeline

    views, truth = read_views_and_truth(recording)
    by_stamp = stamp_groups(views)
    cameras = sorted({camera for camera, _ in views})
    stamps = [s for s in sorted(by_stamp) if s in truth and len(by_stamp[s]) == len(cameras)]
    single = params_errors([by_stamp[s][c].params for s in stamps for c in cameras],
                           [truth[s].for_camera(c) for s in stamps for c in cameras], body_model)
    per_cam = {k: v.reshape(len(stamps), len(cameras)) for k, v in single.items()}
    best = int(per_cam["pa_mpjpe"].mean(0).argmin())
    rows = {"single view (mean over cameras)": {k: float(v.mean()) for k, v in per_cam.items()},
            f"best single camera ({cameras[best]})": {k: float(v[:, best].mean()) for k, v in per_cam.items()}}
    methods = [("fused", pipeline)] + [(name, FusionPipeline(None, body_model, mode=name)) for name in BASELINES]
    for k in range(2, len(cameras) + 1):
        sets = [([by_stamp[s][c] for c in subset], subset[0], s) for subset in combinations(cameras, k) for s in stamps]
        true = [truth[s].for_camera(ref) for _, ref, s in sets]
        for name, pipe in methods:
            fused = [o.body.params for i in range(0, len(sets), BATCH) for o in pipe.fuse_many(sets[i:i + BATCH])]
            rows[f"{name}, {k} cameras"] = {m: float(v.mean()) for m, v in params_errors(fused, true, body_model).items()}
    return rows


def metrics_markdown(rows: Dict[str, Dict[str, float]], frames: int, mode: str, cameras: int) -> List[str]:
    """The demo's error table, and the fused body at `cameras` against the strongest baseline there."""
    from muc_ros.eval.body_metrics import gain_line, means_table
    from muc_ros.fusion.baselines import BASELINES

    lines = [f"Errors against the recording's ground truth, mean over {frames} frames (mm; body geodesic in "
             f"degrees); fused = {mode}, baselines without learning on the same camera subsets:", "",
             *means_table(rows)]
    if cameras > 1:
        lines += ["", gain_line(rows, f"fused, {cameras} cameras", [f"{b}, {cameras} cameras" for b in BASELINES])]
    return lines


def sheet_rows(rows: Dict[str, Dict[str, float]], cameras: int) -> Dict[str, Dict[str, float]]:
    """The rows the contact sheet's bar chart shows: single views, the fusion by k, and the
    strongest baseline at `cameras`."""
    from muc_ros.eval.body_metrics import strongest
    from muc_ros.fusion.baselines import BASELINES

    keep = {name: v for name, v in rows.items() if not name.endswith("cameras") or name.startswith("fused")}
    best = strongest(rows, [f"{b}, {cameras} cameras" for b in BASELINES])
    return {**keep, **({best: rows[best]} if best else {})}


def contact_sheet(recording: Path, fused_bag: Path, out_png: Path, body_model,
                  errors: Dict[str, Dict[str, float]]) -> Path:
    """Contact sheet of the middle fused frame (see muc_ros.eval.contact_sheet)."""
    from muc_ros.bag import convert as C
    from muc_ros.bag.images import image_from_msg
    from muc_ros.bag.io import BagReader
    from muc_ros.eval.contact_sheet import CameraPanel, write_contact_sheet

    with BagReader(fused_bag) as reader:
        bodies = [C.fused_from_msg(reader.deserialize(m)) for m in reader.messages(["/fused_body"])]
    if not bodies:
        raise RuntimeError(f"{fused_bag}: no fused body to draw")
    body = bodies[len(bodies) // 2]
    images, infos, estimates, truth = {}, {}, {}, None
    with BagReader(recording) as reader:
        for message in reader.messages():
            if message.msgtype not in ("sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", VIEW_TYPE,
                                       "muc_msgs/msg/BodyGroundTruth"):
                continue
            msg = reader.deserialize(message)
            camera = message.topic.strip("/").split("/")[0]
            if message.msgtype == "sensor_msgs/msg/CameraInfo":
                infos.setdefault(camera, msg)
            elif C.stamp_to_ns(msg.header.stamp) != body.stamp_ns:
                continue
            elif message.msgtype == "sensor_msgs/msg/Image":
                images[camera] = image_from_msg(msg)
            elif message.msgtype == VIEW_TYPE:
                estimates[camera] = C.view_from_msg(msg)
            else:
                truth = C.ground_truth_from_msg(msg)
    panels = []
    for camera in sorted(images):
        info = infos[camera]
        K = C.camera_info_intrinsics(info).copy()
        binning = max(1, int(info.binning_x))
        K[:2] /= binning
        panels.append(CameraPanel(camera, images[camera], K, estimates[camera].params))
    write_contact_sheet(str(out_png), panels, body, truth.for_camera(body.reference_camera_id), body_model, errors)
    return out_png


def run_demo(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from muc_ros.cli.replay import summary_lines
    from muc_ros.core.replay import replay_bag
    from muc_ros.fusion.pipeline import FusionPipeline
    from muc_ros.sim.sim_bag import write_sim_bag

    set_threads(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    recording, fused_bag = out / "recording", out / "fused.mcap"
    started = time.perf_counter()

    print(f"[1/3] simulating {args.cameras} uncalibrated cameras, {args.seconds} s at {args.fps} fps -> {recording}")
    frames = int(round(args.seconds * args.fps))
    with tqdm(total=frames, unit="frame", desc="sim") as bar:
        write_sim_bag(recording, num_cameras=args.cameras, seconds=args.seconds, fps=args.fps, seed=args.seed,
                      image_size=(480, 360), overwrite=True, progress=bar.update)

    print(f"[2/3] fusing the views offline ({args.mode}) -> {fused_bag}")
    pipeline = FusionPipeline.create(mode=args.mode, precision="auto")  # as the node (network_precision)
    with tqdm(unit="msg", desc="replay") as bar:
        def progress(n: int, total: int) -> None:
            bar.total = total
            bar.update(n)

        result = replay_bag(recording, fused_bag, params={"fusion_mode": args.mode}, pipeline=pipeline,
                            overwrite=True, progress=progress)
    print("\n".join(summary_lines(result)))

    print("[3/3] scoring against the ground truth and drawing the contact sheet")
    body_model = pipeline.body_model
    rows = metrics_by_cameras(recording, pipeline, body_model)
    table = metrics_markdown(rows, frames, args.mode, args.cameras)
    (out / "demo_metrics.md").write_text("\n".join(table) + "\n", encoding="utf-8")
    print("\n".join(table))
    sheet = contact_sheet(recording, fused_bag, out / "contact_sheet.png", body_model, sheet_rows(rows, args.cameras))

    print(f"\ndone in {time.perf_counter() - started:.0f} s. Files in {out}/:")
    print(f"  {recording.name}/          the synthetic recording (images, camera info, view estimates, ground truth)")
    print(f"  {fused_bag.name}           fused bodies, meshes and markers: open it in Foxglove, or `muc-ros bag info`")
    print(f"  {sheet.name}      each camera with its own mesh and JRN weights, and the fused body")
    print("  demo_metrics.md        the error table above")
    print("Next: `muc-ros bag play " + str(fused_bag) + "` into RViz (fixed frame cam0_optical_frame, topic /markers);")
    print("      `muc-ros run` for the live graph; README.md has the five-minute tour.")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="the whole pipeline on a synthetic 4-camera recording (start here)",
        description="Simulate a person in front of several uncalibrated cameras, fuse the per-camera "
        "SMPL-X estimates with the shipped JRN + SRN checkpoint through the same code as the live fusion "
        "node, and write an MCAP, a contact sheet PNG and the error table (single view vs fused, by "
        "number of cameras). Everything runs on the embedded defaults: no model files needed.",
    )
    p.add_argument("--out", default="muc_demo", help="output folder (default: %(default)s)")
    p.add_argument("--cameras", type=int, default=4, choices=range(1, 9), metavar="N",
                   help="number of cameras, 1-8 (default: %(default)s)")
    p.add_argument("--seconds", type=float, default=4.0, help="length of the recording (default: %(default)s)")
    p.add_argument("--fps", type=float, default=15.0, help="camera rate, Hz (default: %(default)s)")
    p.add_argument("--seed", type=int, default=3, help="scene seed (default: %(default)s)")
    p.add_argument("--mode", default="jrn+srn", type=spec_option(FUSION_PARAMS, "fusion_mode"),
                   metavar="{" + ",".join(FUSION_MODES) + "}",
                   help="fusion mode, as the fusion node's fusion_mode parameter (default: %(default)s)")
    add_threads_option(p)
    p.set_defaults(func=run_demo)
