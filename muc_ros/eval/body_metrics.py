"""Error of replayed fused bodies against the bag's ground truth (muc_ros.eval metrics), as a table."""

from __future__ import annotations

from typing import Dict, List, Sequence

import numpy as np
import torch

from muc_ros.body.body_io import run_body
from muc_ros.eval.metrics import mpjpe, pa_mpjpe, pa_mpvpe
from muc_ros.geometry.types import BodyGroundTruth, FusedBody, SmplxParams

METRICS = ("mpjpe", "pa_mpjpe", "pa_mpvpe", "pa_mpvpe_hands", "pa_mpvpe_face")
BATCH = 128


def body_errors(bodies: Sequence[FusedBody], ground_truth: Dict[int, BodyGroundTruth], body_model) -> Dict[str, np.ndarray]:
    """Per fused body with a ground-truth frame at its stamp: errors in mm, compared in the reference
    camera's frame. Returns {metric: (N,) float array} (N = bodies with ground truth)."""
    pairs = [(b.params, ground_truth[b.stamp_ns].for_camera(b.reference_camera_id))
             for b in bodies if b.stamp_ns in ground_truth]
    return params_errors([p for p, _ in pairs], [t for _, t in pairs], body_model)


def params_errors(predicted: Sequence[SmplxParams], true: Sequence[SmplxParams], body_model) -> Dict[str, np.ndarray]:
    """Errors in mm of each predicted body against its true one, both in the same frame.
    Returns {metric: (N,) float array}."""
    out: Dict[str, List[np.ndarray]] = {name: [] for name in METRICS}
    region = body_model.vertex_region
    for start in range(0, len(predicted), BATCH):
        pred = run_body(body_model, predicted[start:start + BATCH])
        truth = run_body(body_model, true[start:start + BATCH])
        with torch.no_grad():
            vertex = pa_mpvpe(pred.vertices, truth.vertices, region)
            scores = {"mpjpe": mpjpe(pred.skinned_joints, truth.skinned_joints),
                      "pa_mpjpe": pa_mpjpe(pred.skinned_joints, truth.skinned_joints),
                      "pa_mpvpe": vertex["all"], "pa_mpvpe_hands": vertex["hands"], "pa_mpvpe_face": vertex["face"]}
        for name in METRICS:
            out[name].append(scores[name].double().numpy())
    return {name: np.concatenate(v) if v else np.zeros(0) for name, v in out.items()}


def metric_table(bodies: Sequence[FusedBody], ground_truth: Dict[int, BodyGroundTruth], body_model) -> List[str]:
    """Markdown table: mean / median / 90th percentile of every metric over the fused bodies (mm)."""
    errors = body_errors(bodies, ground_truth, body_model)
    n = len(errors["mpjpe"])
    if n == 0:
        return ["no fused body has a ground-truth frame at its stamp: no metrics"]
    lines = [f"error of {n} fused bodies against /ground_truth (mm, reference camera frame):",
             "| metric | mean | median | p90 |", "|---|---|---|---|"]
    for name in METRICS:
        v = errors[name]
        lines.append(f"| {name} | {v.mean():.1f} | {np.median(v):.1f} | {np.percentile(v, 90):.1f} |")
    return lines
