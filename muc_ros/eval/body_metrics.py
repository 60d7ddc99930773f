"""Error of fused bodies against a bag's ground truth (muc_ros.eval metrics), beside the baselines.

The baselines (fusion.baselines: average, chordal_mean, median, confidence, confidence_median) fuse
the very views each fused body was made of, with the same reference view, so every row of the
table scores the same sets. Errors in mm; the body joints' geodesic rotation error in degrees.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from muc_ros.body.body_io import run_body
from muc_ros.eval.metrics import body_geodesic_deg, mpjpe, pa_mpjpe, pa_mpvpe
from muc_ros.fusion.baselines import BASELINES
from muc_ros.fusion.data import fused_pose_of
from muc_ros.geometry.types import BodyGroundTruth, FusedBody, SmplxParams, ViewEstimate

METRICS = ("pa_mpjpe", "mpjpe", "pa_mpvpe", "pa_mpvpe_hands", "pa_mpvpe_face", "body_geodesic_deg")
LABELS = {"pa_mpjpe": "PA-MPJPE", "mpjpe": "MPJPE", "pa_mpvpe": "PA-MPVPE", "pa_mpvpe_hands": "PA-MPVPE hands",
          "pa_mpvpe_face": "PA-MPVPE face", "body_geodesic_deg": "body geodesic (deg)"}
BATCH = 128
VIEW_TYPE = "muc_msgs/msg/ViewEstimate"
TRUTH_TYPE = "muc_msgs/msg/BodyGroundTruth"
ViewKey = Tuple[str, int]  # (camera id, stamp ns)


def read_views_and_truth(path: Path | str) -> Tuple[Dict[ViewKey, ViewEstimate], Dict[int, BodyGroundTruth]]:
    """Every ViewEstimate of a bag by (camera id, stamp), and every ground-truth frame by stamp."""
    from muc_ros.bag import convert
    from muc_ros.bag.io import BagReader

    views: Dict[ViewKey, ViewEstimate] = {}
    truth: Dict[int, BodyGroundTruth] = {}
    with BagReader(Path(path)) as reader:
        topics = [t.name for t in reader.topics if t.msgtype in (VIEW_TYPE, TRUTH_TYPE)]
        for message in reader.messages(topics):
            msg = reader.deserialize(message)
            if message.msgtype == VIEW_TYPE:
                view = convert.view_from_msg(msg)
                views[(view.camera_id, view.stamp_ns)] = view
            else:
                gt = convert.ground_truth_from_msg(msg)
                truth[gt.stamp_ns] = gt
    return views, truth


def params_errors(predicted: Sequence[SmplxParams], true: Sequence[SmplxParams], body_model) -> Dict[str, np.ndarray]:
    """Errors of each predicted body against its true one, both in the same frame (mm; geodesic in
    degrees). Returns {metric: (N,) float array}."""
    out: Dict[str, List[np.ndarray]] = {name: [] for name in METRICS}
    region = body_model.vertex_region
    for start in range(0, len(predicted), BATCH):
        pred_params, true_params = predicted[start:start + BATCH], true[start:start + BATCH]
        pred = run_body(body_model, pred_params)
        truth = run_body(body_model, true_params)
        with torch.no_grad():
            vertex = pa_mpvpe(pred.vertices, truth.vertices, region)
            scores = {"mpjpe": mpjpe(pred.skinned_joints, truth.skinned_joints),
                      "pa_mpjpe": pa_mpjpe(pred.skinned_joints, truth.skinned_joints),
                      "pa_mpvpe": vertex["all"], "pa_mpvpe_hands": vertex["hands"], "pa_mpvpe_face": vertex["face"],
                      "body_geodesic_deg": body_geodesic_deg(
                          torch.as_tensor(np.stack([fused_pose_of(p) for p in pred_params])),
                          torch.as_tensor(np.stack([fused_pose_of(p) for p in true_params])))}
        for name in METRICS:
            out[name].append(scores[name].double().numpy())
    return {name: np.concatenate(v) if v else np.zeros(0) for name, v in out.items()}


def _scored(bodies: Sequence[FusedBody], ground_truth: Dict[int, BodyGroundTruth]) -> List[FusedBody]:
    return [b for b in bodies if b.stamp_ns in ground_truth]


def body_errors(bodies: Sequence[FusedBody], ground_truth: Dict[int, BodyGroundTruth], body_model) -> Dict[str, np.ndarray]:
    """Per fused body with a ground-truth frame at its stamp: errors, compared in the reference
    camera's frame. Returns {metric: (N,) float array} (N = bodies with ground truth)."""
    scored = _scored(bodies, ground_truth)
    return params_errors([b.params for b in scored],
                         [ground_truth[b.stamp_ns].for_camera(b.reference_camera_id) for b in scored], body_model)


def baseline_errors(bodies: Sequence[FusedBody], views: Dict[ViewKey, ViewEstimate],
                    ground_truth: Dict[int, BodyGroundTruth], body_model) -> Dict[str, Dict[str, np.ndarray]]:
    """{baseline: {metric: (N,)}}: each baseline fusing the views of every fused body with ground truth
    (its camera_ids at its view_stamps_ns, its reference camera). Bodies whose views are not all in
    `views` are left out of every baseline row (and counted in the table's note)."""
    from muc_ros.fusion.pipeline import FusionPipeline

    sets, truths = [], []
    for b in _scored(bodies, ground_truth):
        keys = list(zip(b.camera_ids, b.view_stamps_ns))
        if all(k in views for k in keys):
            sets.append(([views[k] for k in keys], b.reference_camera_id, b.stamp_ns))
            truths.append(ground_truth[b.stamp_ns].for_camera(b.reference_camera_id))
    out: Dict[str, Dict[str, np.ndarray]] = {}
    for name in BASELINES:
        pipe = FusionPipeline(None, body_model, mode=name)
        fused = [o.body.params for i in range(0, len(sets), BATCH) for o in pipe.fuse_many(sets[i:i + BATCH])]
        out[name] = params_errors(fused, truths, body_model)
    return out


def strongest(rows: Dict[str, Dict[str, float]], names: Sequence[str], metric: str = "pa_mpjpe") -> Optional[str]:
    """The row among `names` with the lowest mean `metric` (None when none is present)."""
    present = [n for n in names if n in rows]
    return min(present, key=lambda n: rows[n][metric]) if present else None


def gain_line(rows: Dict[str, Dict[str, float]], ours: str, baselines: Sequence[str]) -> str:
    """One sentence: `ours` against the strongest of `baselines`, on PA-MPJPE and body geodesic error."""
    parts = []
    for metric in ("pa_mpjpe", "body_geodesic_deg"):
        best = strongest(rows, baselines, metric)
        if best is None or ours not in rows:
            return ""
        gain = 1.0 - rows[ours][metric] / rows[best][metric]
        parts.append(f"{LABELS[metric]} {abs(gain):.0%} {'below' if gain >= 0 else 'above'} the strongest baseline "
                     f"({best}, {rows[best][metric]:.1f})")
    return f"{ours}: " + "; ".join(parts)


def means_table(rows: Dict[str, Dict[str, float]]) -> List[str]:
    """Markdown table: one row per method, the mean of every metric."""
    lines = ["| method | " + " | ".join(LABELS[m] for m in METRICS) + " |", "|---" * (len(METRICS) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(f"{values[m]:.1f}" for m in METRICS) + " |" for name, values in rows.items()]
    return lines


def metric_table(bodies: Sequence[FusedBody], ground_truth: Dict[int, BodyGroundTruth], body_model,
                 views: Optional[Dict[ViewKey, ViewEstimate]] = None) -> List[str]:
    """Markdown: the fused bodies' mean errors beside each baseline on the same sets (when `views` are
    given), the strongest baseline named, and the fused bodies' median and 90th percentile."""
    errors = body_errors(bodies, ground_truth, body_model)
    n = len(errors["mpjpe"])
    if n == 0:
        return ["no fused body has a ground-truth frame at its stamp: no metrics"]
    mode = next((b.fusion_mode for b in bodies if b.fusion_mode), "fused")
    rows = {f"fused ({mode})": {m: float(v.mean()) for m, v in errors.items()}}
    note = []
    if views is not None:
        base = baseline_errors(bodies, views, ground_truth, body_model)
        kept = len(next(iter(base.values()))["mpjpe"])
        if kept < n:
            note = [f"(baselines on the {kept} of {n} bodies whose views are all in the bag)"]
        rows.update({name: {m: float(v.mean()) for m, v in e.items()} for name, e in base.items() if len(e["mpjpe"])})
    lines = [f"error of {n} fused bodies against /ground_truth (mm, geodesic in degrees, reference camera frame):",
             *means_table(rows), *note]
    if len(rows) > 1:
        lines.append(gain_line(rows, f"fused ({mode})", BASELINES))
    lines.append("fused, median / p90: " + ", ".join(f"{LABELS[m]} {np.median(v):.1f} / {np.percentile(v, 90):.1f}"
                                                     for m, v in errors.items()))
    return lines


def stamp_groups(views: Dict[ViewKey, ViewEstimate]) -> Dict[int, Dict[str, ViewEstimate]]:
    """{stamp: {camera id: view}} of views keyed by (camera id, stamp)."""
    out: Dict[int, Dict[str, ViewEstimate]] = defaultdict(dict)
    for (camera, stamp), view in views.items():
        out[stamp][camera] = view
    return out
