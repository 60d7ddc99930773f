"""Real footage scored against a calibrated triangulation (`muc-ros eval --real DIR --calibration FILE`).

A folder of synchronised videos (one camera per file, frame i of every file at the same instant)
goes through the landmark encoder (MediaPipe Holistic in video mode, one tracker per camera, the
subject chosen and followed as the encoder node does, the calibration's intrinsics and distortion)
and the fusion, exactly as the nodes would run it. The calibration is used for two things only:
each camera's intrinsics and distortion for its own encoder, as a CameraInfo would give them, and
the reference: the subject's detected 2D landmarks (the encoder's own) triangulated across the calibrated
cameras (eval/triangulation.py, robust to left/right swaps and to a camera that follows someone
else). The fusion never sees the extrinsics.

Score: PA-MPJPE (mm) over the limb landmarks the reference has in that frame (shoulders, elbows,
wrists, hips, knees, ankles: the body's SMPL-X points the landmark fit uses, against their
triangulated MediaPipe landmarks; frames with fewer than MIN_POINTS are not scored), for every
camera alone, every fusion method over the views of the frame, the per-frame best single view
(an oracle pick) and the best camera. The reference comes from the same detector as the views, so
it is not independent of the detector's 2D errors, and the SMPL-X joints and MediaPipe's landmarks
sit at slightly different anatomical points (an offset every method shares).

Frames where the reference swapped a camera's left and right are listed with the fused error, the
best unswapped camera's error and whether the fusion mirrored that view back.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
from tqdm import tqdm

from muc_ros.encoder.landmarks.topology import LANDMARK_NAMES, SMPLX_JOINT_OF_LANDMARK
from muc_ros.eval.metrics import mean_distance_mm, procrustes_align
from muc_ros.eval.triangulation import FrameReference, triangulate_frame
from muc_ros.geometry.types import ImageFrame

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")
LIMB_NAMES = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
              "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")
LIMBS = np.array([LANDMARK_NAMES.index(n) for n in LIMB_NAMES])
MIRROR = np.array([LANDMARK_NAMES.index(n.replace("left", "#").replace("right", "left").replace("#", "right"))
                   for n in LANDMARK_NAMES])
MIN_POINTS = 8
MIN_VISIBILITY = 0.3


def video_files(folder: "str | Path") -> List[Path]:
    """The videos of a rig folder (or of its `videos/` subfolder), sorted by name; ValueError if none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"--real {folder}: not a folder")
    for where in (folder, folder / "videos"):
        files = sorted(p for p in where.glob("*") if p.suffix.lower() in VIDEO_SUFFIXES) if where.is_dir() else []
        if files:
            return files
    raise ValueError(f"--real {folder}: no video files ({', '.join(VIDEO_SUFFIXES)}) in it or in its videos/ folder")


@dataclass
class RealFrame:
    """One scored instant: its index, the views found (camera id -> ViewEstimate) and the reference."""

    index: int
    stamp_ns: int
    views: Dict[str, object]
    reference: FrameReference


@dataclass
class RealResults:
    """errors[method][frame] mm (NaN where the method had no output); cameras: camera ids; frames:
    the indices of the scored frames; swapped: one row per (frame, camera) the reference swapped."""

    cameras: List[str]
    frames: List[int]
    errors: Dict[str, List[float]]
    flipped_by_fusion: Dict[int, List[str]] = field(default_factory=dict)
    swapped: List[Dict[str, object]] = field(default_factory=list)
    skipped: int = 0


def open_rig(folder: "str | Path", calibration_path: "str | Path") -> Tuple[List[Path], Dict[str, object]]:
    """(video files, camera name -> CameraCalibration with extrinsics). Cameras are named after the
    files (cam01.mp4 -> cam01) and matched to the calibration by name, else by order.
    CalibrationError (a ValueError) when the calibration cannot serve as the reference."""
    from muc_ros.geometry.calibration import CalibrationError, match_calibrations, read_calibration

    files = video_files(folder)
    names = [p.stem for p in files]
    calibrations = match_calibrations(read_calibration(calibration_path), names, str(calibration_path))
    missing = [n for n in names if calibrations[n].world_T_camera is None]
    if missing:
        raise CalibrationError(f"{calibration_path}: camera(s) {', '.join(missing)} have no extrinsics; "
                               "the reference needs them")
    return files, calibrations


def encode_videos(folder: "str | Path", calibration_path: "str | Path", body_model, max_frames: Optional[int] = None,
                  progress: bool = True) -> Tuple[List[str], List[RealFrame]]:
    """Run the landmark encoder on every frame of every video and triangulate the reference."""
    import cv2

    from muc_ros.encoder.landmarks.backend import LandmarkEncoder

    files, calibrations = open_rig(folder, calibration_path)
    names = [p.stem for p in files]
    captures = [cv2.VideoCapture(str(p)) for p in files]
    if not all(c.isOpened() for c in captures):
        raise ValueError(f"cannot open {', '.join(str(p) for p, c in zip(files, captures) if not c.isOpened())}")
    fps = captures[0].get(cv2.CAP_PROP_FPS) or 30.0
    count = min(int(c.get(cv2.CAP_PROP_FRAME_COUNT)) or 10**9 for c in captures)
    count = min(count, max_frames or count)
    encoder = LandmarkEncoder(body_model=body_model)
    # what a CameraInfo would give each encoder: intrinsics and distortion, never the extrinsics
    camera_info = {n: replace(c, world_T_camera=None) for n, c in calibrations.items()}
    cam_T_world = np.stack([np.linalg.inv(calibrations[n].world_T_camera) for n in names])
    focal = np.array([calibrations[n].K[0, 0] for n in names])
    frames: List[RealFrame] = []
    try:
        for index in tqdm(range(count), desc="real footage: landmarks", unit="frame", disable=not progress):
            images = []
            for name, capture in zip(names, captures):
                ok, bgr = capture.read()
                if not ok:
                    break
                images.append(ImageFrame(int(index * 1e9 / fps), name, f"{name}_optical_frame",
                                         cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), camera=camera_info[name]))
            if len(images) < len(names):
                break
            views = {im.camera_id: v for im, v in zip(images, encoder.estimate(images)) if v is not None}
            rays, weights = [], []
            for name in names:
                lm = encoder.last_landmarks.get(name)  # the subject's landmarks, in full-image pixels
                rays.append(None if lm is None else undistorted_rays(calibrations[name], lm.image_xy))
                weights.append(None if lm is None else lm.visibility * lm.presence)
            reference = triangulate_frame(rays, weights, cam_T_world, focal, names, MIRROR, LIMBS)
            frames.append(RealFrame(index, images[0].stamp_ns, views, reference))
    finally:
        encoder.close()
        for c in captures:
            c.release()
    return names, frames


def undistorted_rays(calibration, pixels: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of the calibrated camera's image -> (N, 2) normalised coordinates, lens
    distortion removed (OpenCV's iterative undistortion)."""
    import cv2

    pts = np.asarray(pixels, np.float64).reshape(-1, 1, 2)
    return cv2.undistortPoints(pts, calibration.K, np.asarray(calibration.distortion, np.float64)).reshape(-1, 2)


def _pa_mm(joints: np.ndarray, reference: FrameReference) -> float:
    """PA-MPJPE (mm) of a body's 127 joints against the frame's valid limb landmarks."""
    keep = LIMBS[reference.valid[LIMBS]]
    pred = torch.as_tensor(joints[SMPLX_JOINT_OF_LANDMARK[keep]], dtype=torch.float64)[None]
    target = torch.as_tensor(reference.points[keep], dtype=torch.float64)[None]
    return float(mean_distance_mm(procrustes_align(pred, target), target)[0])


def score_frames(cameras: Sequence[str], frames: Sequence[RealFrame], pipelines: Dict[str, object],
                 single=None, progress: bool = True) -> RealResults:
    """Every method's error per scored frame. pipelines: method name -> FusionPipeline; single: the
    pipeline that poses one view alone (default: the first of pipelines)."""
    single = single or next(iter(pipelines.values()))
    errors: Dict[str, List[float]] = {m: [] for m in [*cameras, *pipelines, "best_single_view"]}
    results = RealResults(cameras=list(cameras), frames=[], errors=errors)
    for frame in tqdm(frames, desc="real footage: fusion", unit="frame", disable=not progress):
        if int(frame.reference.valid[LIMBS].sum()) < MIN_POINTS or not frame.views:
            results.skipped += 1
            continue
        results.frames.append(frame.index)
        views = [frame.views[c] for c in cameras if c in frame.views]
        own = {}
        for cam in cameras:
            view = frame.views.get(cam)
            own[cam] = _pa_mm(single.fuse([view], cam, frame.stamp_ns).joints, frame.reference) if view else float("nan")
            errors[cam].append(own[cam])
        errors["best_single_view"].append(float(np.nanmin([own[c] for c in frame.views])))
        reference_camera = views[0].camera_id
        for method, pipe in pipelines.items():
            out = pipe.fuse(views, reference_camera, frame.stamp_ns)
            errors[method].append(_pa_mm(out.joints, frame.reference))
            if getattr(out, "flipped", None):
                results.flipped_by_fusion.setdefault(frame.index, [])
                results.flipped_by_fusion[frame.index] = sorted(set(results.flipped_by_fusion[frame.index]) |
                                                                set(out.flipped))
        for cam in frame.reference.swapped:
            if cam not in frame.views:
                continue
            unswapped = [own[c] for c in frame.views if c not in frame.reference.swapped]
            results.swapped.append({"frame": frame.index, "camera": cam, "camera_error_mm": own[cam],
                                    "best_unswapped_mm": float(min(unswapped)) if unswapped else float("nan"),
                                    "fused_mm": {m: errors[m][-1] for m in pipelines},
                                    "mirrored_back": cam in results.flipped_by_fusion.get(frame.index, [])})
    return results


def summary(results: RealResults) -> Dict[str, object]:
    """Means per method over the scored frames, the best camera, and the swapped-frame checks."""
    mean = {m: float(np.nanmean(v)) if np.isfinite(v).any() else float("nan") for m, v in results.errors.items()}
    present = {c: int(np.isfinite(results.errors[c]).sum()) for c in results.cameras}
    best_camera = min(results.cameras, key=lambda c: mean[c] if present[c] else float("inf"))
    methods = [m for m in results.errors if m not in results.cameras and m != "best_single_view"]
    dragged = {m: sum(1 for row in results.swapped if row["fused_mm"][m] > row["best_unswapped_mm"]) for m in methods}
    return {"frames_scored": len(results.frames), "frames_skipped": results.skipped, "mean_pa_mpjpe_mm": mean,
            "views_per_camera": present, "best_camera": best_camera,
            "swapped_views": len(results.swapped), "swapped_frames": sorted({r["frame"] for r in results.swapped}),
            "fused_above_best_unswapped": dragged,
            "mirrored_back": sum(1 for r in results.swapped if r["mirrored_back"])}


def markdown(results: RealResults, info: Dict[str, object]) -> str:
    """The tables of results.md: mean error per method and camera, then the swapped views."""
    s = summary(results)
    mean = s["mean_pa_mpjpe_mm"]
    lines = [f"Real footage: {s['frames_scored']} frames scored ({s['frames_skipped']} without a usable reference), "
             f"PA-MPJPE in mm over the triangulated limb landmarks.", "", "| method | PA-MPJPE (mm) | views |", "|---|---|---|"]
    for cam in results.cameras:
        best = " (best camera)" if cam == s["best_camera"] else ""
        lines.append(f"| camera {cam} alone{best} | {mean[cam]:.1f} | {s['views_per_camera'][cam]} |")
    lines.append(f"| best single view per frame (oracle pick) | {mean['best_single_view']:.1f} | |")
    for m in (k for k in results.errors if k not in results.cameras and k != "best_single_view"):
        lines.append(f"| {m} | {mean[m]:.1f} | |")
    lines += ["", f"Views whose left and right the reference swapped: {s['swapped_views']} in "
              f"{len(s['swapped_frames'])} frames; mirrored back by the fusion: {s['mirrored_back']}.", ""]
    if results.swapped:
        methods = list(results.swapped[0]["fused_mm"])
        lines += ["| frame | camera | its error | best unswapped camera | " + " | ".join(methods) + " | mirrored back |",
                  "|---" * (5 + len(methods)) + "|"]
        for r in results.swapped:
            lines.append(f"| {r['frame']} | {r['camera']} | {r['camera_error_mm']:.1f} | {r['best_unswapped_mm']:.1f} | "
                         + " | ".join(f"{r['fused_mm'][m]:.1f}" for m in methods) + f" | {'yes' if r['mirrored_back'] else 'no'} |")
    lines += ["", f"Frames where a swapped view left the fused body above the best unswapped camera: "
              + ", ".join(f"{m} {n}" for m, n in s["fused_above_best_unswapped"].items())]
    return "\n".join(lines) + "\n"


def real_pipelines(body_model, checkpoint: Optional[str] = None) -> Dict[str, object]:
    """Fusion mode -> FusionPipeline for every baseline without learning and both networks (from
    `checkpoint`, default: the one shipped for the landmark encoder)."""
    from muc_ros.encoder.landmarks.tokens import token_shapes
    from muc_ros.fusion.pipeline import PIPELINE_MODES, FusionPipeline

    return {mode: FusionPipeline.create(checkpoint=checkpoint, mode=mode, body_model=body_model,
                                        encoder_token_shapes=token_shapes(), encoder_name="landmarks")
            for mode in PIPELINE_MODES}


def write_real_report(results: RealResults, info: Dict[str, object], out: "str | Path") -> Dict[str, str]:
    """results.json (summary, per-frame errors, swapped views) and results.md in `out`."""
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    blob = {"info": info, "summary": summary(results), "frames": results.frames, "errors_mm": results.errors,
            "swapped": results.swapped, "mirrored_by_fusion": {str(k): v for k, v in results.flipped_by_fusion.items()}}
    paths = {"json": str(out / "results.json"), "markdown": str(out / "results.md")}
    with open(paths["json"], "w", encoding="utf-8") as f:
        json.dump(blob, f, indent=1, allow_nan=True)
    with open(paths["markdown"], "w", encoding="utf-8") as f:
        f.write(markdown(results, info))
    return paths
