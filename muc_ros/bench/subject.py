"""Benchmark "subject": is the landmark encoder's person the subject, on ../shared/real (when it is there)?

Reference, from the rig's calibration (never used by the encoder): per frame, every person the
person detector finds in each view (on a 272 x 480 copy) is a hip point; hip points of different
views whose triangulation reprojects within 25 px (in 272 x 480 pixels) are one person; the
subject is the person seen by the most views in the first frame (the cameras are aimed at it),
then the nearest such person frame to frame, median-filtered over 7 frames. Its box in each view is
the projection of an upright cylinder 0.3 m in radius from the floor to 1 m above the hips.

Measured: the landmark backend's ViewEstimate.body_box per camera and frame at 544 x 960 (video
mode, subject tracked): kept = IoU >= 0.3 with the reference box; "on someone else" = an estimate
whose box misses the reference (IoU < 0.1); beside them (in the note) the same backend without
tracking (MediaPipe's own choice of person on the whole frame).
"""

from __future__ import annotations

import itertools
from typing import Dict, List

import numpy as np

from muc_ros.eval.timing import BenchRow

GROUP = "subject"
SMALL = (272, 480)
SIZE = (544, 960)
MATCH_PX = 25.0


def _projection(calibration) -> np.ndarray:
    return calibration.K @ np.linalg.inv(calibration.world_T_camera)[:3]


def _triangulate(views: List[tuple]) -> tuple:
    """[(P (3, 4), uv (2,))] -> (X (3,), worst reprojection error in pixels)."""
    rows = []
    for p, uv in views:
        rows += [uv[0] * p[2] - p[0], uv[1] * p[2] - p[1]]
    x = np.linalg.svd(np.array(rows))[2][-1]
    x = x[:3] / x[3]
    errors = [np.linalg.norm((p @ np.append(x, 1.0))[:2] / (p @ np.append(x, 1.0))[2] - uv) for p, uv in views]
    return x, float(max(errors))


def reference_boxes(calibrations, hips: List[List[List[np.ndarray]]]) -> Dict[int, np.ndarray]:
    """hips[camera][frame] = detected hip points (272 x 480 pixels) -> {camera: (F, 4) boxes at SIZE}."""
    small = [c.scaled_to(*SMALL) for c in calibrations]
    ps = [_projection(c) for c in small]
    frames = len(hips[0])
    people = []
    for f in range(frames):
        options = [[(ps[c], uv) for uv in hips[c][f]] + [None] for c in range(len(ps))]
        found = []
        for combo in itertools.product(*options):
            views = [v for v in combo if v is not None]
            if len(views) >= 2:
                x, error = _triangulate(views)
                if error < MATCH_PX:
                    found.append((len(views), -error, x))
        people.append([x for _, _, x in sorted(found, key=lambda t: (t[0], t[1]), reverse=True)])
    track = [people[0][0]]
    for f in range(1, frames):
        track.append(min(people[f], key=lambda x: np.linalg.norm(x - track[-1])) if people[f] else track[-1])
    track = np.array(track)
    padded = np.concatenate([track[:1].repeat(3, 0), track, track[-1:].repeat(3, 0)])
    track = np.stack([np.median(padded[i:i + 7], 0) for i in range(frames)])
    scale = SIZE[0] / SMALL[0]
    out = {}
    for c, p in enumerate(ps):
        boxes = []
        for x in track:
            ring = [x + [0.3 * np.cos(a), 0.3 * np.sin(a), dz] for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)
                    for dz in (-x[2], 1.0)]
            uv = np.array([(p @ np.append(q, 1.0))[:2] / (p @ np.append(q, 1.0))[2] for q in ring]) * scale
            boxes.append([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
        out[c] = np.array(boxes)
    return out


def run(quick: bool) -> List[BenchRow]:
    import cv2

    from muc_ros.bench.landmarks import real_video
    from muc_ros.encoder.landmarks.backend import LandmarkEncoder
    from muc_ros.encoder.landmarks.people import PersonDetector
    from muc_ros.encoder.person import box_center, box_iou
    from muc_ros.geometry.calibration import read_calibration
    from muc_ros.geometry.types import ImageFrame

    first = real_video("cam01.mp4")
    if first is None:
        return []
    videos = sorted(first.parent.glob("cam*.mp4"))
    calibrations = read_calibration(first.parents[1] / "calibration" / "Calib.qca.txt")
    frames = 30 if quick else 100
    images = []
    for path in videos:
        capture = cv2.VideoCapture(str(path))
        images.append([cv2.resize(cv2.cvtColor(capture.read()[1], cv2.COLOR_BGR2RGB), SIZE, interpolation=cv2.INTER_AREA)
                       for _ in range(frames)])
        capture.release()
    people = PersonDetector(max_side=SMALL[1])
    hips = [[[box_center(b) * SMALL[0] / SIZE[0] for b in people.detect(img)] for img in cam] for cam in images]
    people.close()
    reference = reference_boxes(calibrations, hips)
    rows = []
    results = {}
    for tracked in (False, True):
        encoder = LandmarkEncoder(track_subject=tracked)
        for c, cam in enumerate(images):
            ious = []
            for f, image in enumerate(cam):
                view = encoder.estimate([ImageFrame(f * 16_666_667, f"cam{c}", "f", image)])[0]
                ious.append(-1.0 if view is None else box_iou(view.body_box, reference[c][f]))
            results[(tracked, c)] = np.array(ious)
        encoder.close()
    note = (f"../shared/real, {frames} frames per camera at 544x960, reference: calibrated triangulation of the "
            "subject (see muc_ros/bench/subject.py); baseline: MediaPipe's own person on the whole frame")
    for c in range(len(images)):
        mine, plain = results[(True, c)], results[(False, c)]
        kept, kept_plain = (100.0 * float(np.mean(r >= 0.3)) for r in (mine, plain))
        wrong, wrong_plain = (100.0 * float(np.mean((r >= 0) & (r < 0.1))) for r in (mine, plain))
        rows.append(BenchRow(GROUP, f"cam{c}: frames with the subject (IoU >= 0.3)", kept, "%", target=">= 98 %",
                             note=f"untracked {kept_plain:.0f} %; {note}"))
        rows.append(BenchRow(GROUP, f"cam{c}: frames on someone else (IoU < 0.1)", wrong, "%", target="0 %",
                             note=f"untracked {wrong_plain:.0f} %; {note}"))
    return rows
