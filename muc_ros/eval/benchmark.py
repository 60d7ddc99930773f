"""The evaluation: error by number of cameras and the fusion ablation on a held-out test set.

For k = 1..K cameras each sample uses its first k views (view 0 is the reference: its root
orientation and translation place the fused body). Methods:
    single      each view alone, averaged over the k views (the "1 cam" numbers)
    best_single per sample the single view with the lowest PA-MPJPE (an oracle pick)
    average, chordal_mean, median, confidence, confidence_median
                the baselines without learning (fusion.baselines): axis-angle mean, chordal L2
                mean, chordal L1 median, the encoder's per-joint confidence as weights (mean, median)
    jrn         JRN pose, mean betas / expression
    jrn+srn     JRN pose, SRN betas / expression
    jrn+srn:<m> the same with the other rotation mixing <m> (so3 or axis_angle)
    oracle      per joint / coefficient weights proportional to the simulator's true inverse error
                variance 1 / sigma^2, chordal mean (the limit of weighted fusion; needs the
                simulator's noise levels)
Metrics: PA-MPJPE and MPJPE (22 body joints), PA-MPVPE of all vertices, hands and face (mm), and
the body joints' geodesic rotation error (degrees). A gain is claimed against the strongest
baseline (the lowest PA-MPJPE of BASELINES at that number of cameras), named in the targets.
"""

from __future__ import annotations

from typing import Dict, List, Optional, Sequence

import torch
from tqdm import tqdm

from muc_ros.eval.metrics import body_geodesic_deg, mpjpe, pa_mpjpe, pa_mpvpe
from muc_ros.fusion.baselines import BASELINES, BatchFusion, fuse_with_weights
from muc_ros.fusion.data import FusionTensors
from muc_ros.fusion.model import MucFusion
from muc_ros.fusion.pipeline import fuse_batch
from muc_ros.fusion.surface import SurfaceMaps

METRICS = ("pa_mpjpe", "mpjpe", "pa_mpvpe", "pa_mpvpe_hands", "pa_mpvpe_face", "body_geodesic_deg")
NETWORK_METHODS = ("jrn", "jrn+srn", "jrn+srn:other")
FUSED_METHODS = BASELINES + NETWORK_METHODS + ("oracle",)
OTHER_MIXING = {"axis_angle": "so3", "so3": "axis_angle"}


def synthetic_test_set(body_model, samples: int, cameras: int, seed: int, cache: Optional[str] = None,
                       progress: bool = False) -> FusionTensors:
    """The held-out synthetic test set (simulated encoder, `cameras` views per sample), cached in
    `cache`/test_<simulator version>_seed<seed>_n<samples>_v<cameras>.pt when a folder is given."""
    import os

    from muc_ros.fusion.data import tensors_from_samples
    from muc_ros.sim.dataset import generate_samples
    from muc_ros.sim.tokens import token_shapes

    from muc_ros.sim.views import ENCODER_VERSION

    tag = ENCODER_VERSION.split("/")[0]  # a cache of another simulator is never reused
    path = os.path.join(cache, f"test_{tag}_seed{seed}_n{samples}_v{cameras}.pt") if cache else None
    if path and os.path.isfile(path):
        return FusionTensors.load(path)
    data = tensors_from_samples(generate_samples(body_model, samples, cameras, seed, progress=progress), body_model,
                                cameras, token_shapes())
    if path:
        os.makedirs(cache, exist_ok=True)
        data.save(path)
    return data


def oracle_fusion(data: Dict[str, torch.Tensor]) -> BatchFusion:
    """Weights proportional to the true inverse error variance, normalised over the valid views;
    chordal mean of the rotations, weighted means of betas and expression."""
    def weights(sigma: torch.Tensor) -> torch.Tensor:
        inv = sigma.clamp_min(1e-6).pow(-2) * data["mask"][..., None]
        return inv / inv.sum(1, keepdim=True)

    return fuse_with_weights(data, weights(data["sigma_pose"]), weights(data["sigma_betas"]),
                             weights(data["sigma_expression"]))


def _body_kwargs(pose: torch.Tensor, betas: torch.Tensor, expression: torch.Tensor, global_orient: torch.Tensor,
                 transl: torch.Tensor) -> Dict[str, torch.Tensor]:
    return dict(global_orient=global_orient, body_pose=pose[:, :21].flatten(1), left_hand_pose=pose[:, 21:36].flatten(1),
                right_hand_pose=pose[:, 36:51].flatten(1), jaw_pose=pose[:, 51], betas=betas, expression=expression,
                transl=transl)


def _scores(body_model, kwargs: Dict[str, torch.Tensor], truth, pose: torch.Tensor,
            true_pose: torch.Tensor) -> Dict[str, torch.Tensor]:
    out = body_model(**kwargs)
    joints = out.skinned_joints
    mv = pa_mpvpe(out.vertices, truth.vertices, body_model.vertex_region)
    return {"pa_mpjpe": pa_mpjpe(joints, truth.skinned_joints), "mpjpe": mpjpe(joints, truth.skinned_joints),
            "pa_mpvpe": mv["all"], "pa_mpvpe_hands": mv["hands"], "pa_mpvpe_face": mv["face"],
            "body_geodesic_deg": body_geodesic_deg(pose, true_pose)}


def evaluate(model: Optional[MucFusion], body_model, data: FusionTensors, max_cameras: int = 4, mixing: str = "axis_angle",
             batch_size: int = 100, progress: bool = True) -> Dict[str, Dict[str, Dict[str, float]]]:
    """results[str(k)][method][metric] = mean over samples (mm); k = 1..max_cameras."""
    if data.num_views < max_cameras:
        raise ValueError(f"evaluate: the test set has {data.num_views} views per sample, need {max_cameras}")
    if not bool(data["mask"][:, :max_cameras].all()):
        raise ValueError(f"evaluate: every test sample needs {max_cameras} valid views")
    maps = SurfaceMaps(body_model, model.config.srn_map_size) if model is not None else None
    methods = [m.replace("other", OTHER_MIXING[mixing]) for m in FUSED_METHODS
               if (m != "oracle" or data.has_oracle) and (model is not None or m not in NETWORK_METHODS)]
    sums: Dict[str, Dict[str, Dict[str, float]]] = {}

    def add(k: int, method: str, scores: Dict[str, torch.Tensor]) -> None:
        table = sums.setdefault(str(k), {}).setdefault(method, {m: 0.0 for m in METRICS})
        for m in METRICS:
            table[m] += float(scores[m].sum())

    bar = tqdm(total=len(data), desc="evaluating", unit="sample", disable=not progress)
    with torch.no_grad():
        for start in range(0, len(data), batch_size):
            d = data.subset(slice(start, start + batch_size)).first_views(max_cameras).data
            b = d["mask"].shape[0]
            truth = body_model(**_body_kwargs(d["gt_pose"], d["gt_betas"], d["gt_expression"], d["gt_global_orient"][:, 0],
                                              d["gt_transl"][:, 0]))
            single: List[Dict[str, torch.Tensor]] = []
            for c in range(max_cameras):
                # each view against the truth in its own camera frame (PA metrics do not care; MPJPE's root does)
                truth_c = truth if c == 0 else body_model(**_body_kwargs(d["gt_pose"], d["gt_betas"], d["gt_expression"],
                                                                           d["gt_global_orient"][:, c], d["gt_transl"][:, c]))
                single.append(_scores(body_model, _body_kwargs(d["pose"][:, c], d["betas"][:, c], d["expression"][:, c],
                                                               d["global_orient"][:, c], d["transl"][:, c]), truth_c,
                                      d["pose"][:, c], d["gt_pose"]))
            for k in range(1, max_cameras + 1):
                add(k, "single", {m: torch.stack([s[m] for s in single[:k]]).mean(0) for m in METRICS})
                best = torch.stack([s["pa_mpjpe"] for s in single[:k]]).argmin(0)
                add(k, "best_single", {m: torch.stack([s[m] for s in single[:k]])[best, torch.arange(b)] for m in METRICS})
                dk = FusionTensors(d).first_views(k).data
                for method in methods:
                    if k == 1:
                        add(k, method, single[0])
                        continue
                    if method == "oracle":
                        fused = oracle_fusion(dk)
                    else:
                        mode, _, alt = method.partition(":")
                        fused = fuse_batch(model, maps, dk, mode, alt or mixing)
                    add(k, method, _scores(body_model, _body_kwargs(fused.pose, fused.betas, fused.expression,
                                                                   d["global_orient"][:, 0], d["transl"][:, 0]), truth,
                                           fused.pose, d["gt_pose"]))
            bar.update(b)
    bar.close()
    n = len(data)
    return {k: {meth: {m: v / n for m, v in row.items()} for meth, row in table.items()} for k, table in sums.items()}


def strongest_baseline(table: Dict[str, Dict[str, float]], metric: str = "pa_mpjpe") -> str:
    """The baseline without learning with the lowest `metric` in one k's table."""
    present = [m for m in BASELINES if m in table]
    return min(present, key=lambda m: table[m][metric])


def check_targets(results: Dict[str, Dict[str, Dict[str, float]]], cameras: int = 4,
                  method: str = "jrn+srn") -> Dict[str, object]:
    """The issue's targets, measured at `cameras` views: gains of `method` over the strongest
    baseline (PA-MPJPE, and body geodesic error against the baseline strongest in it), monotone
    fall, gap to the oracle."""
    top = results[str(cameras)]
    out: Dict[str, object] = {}
    if method not in top:
        return out
    ours = top[method]
    for metric, label in (("pa_mpjpe", "pa_mpjpe"), ("body_geodesic_deg", "body_geodesic")):
        best = strongest_baseline(top, metric)
        out[f"strongest_baseline_{label}"] = best
        out[f"gain_{label}_vs_strongest_baseline"] = 1.0 - ours[metric] / top[best][metric]
    out["gain_pa_mpjpe_vs_average"] = 1.0 - ours["pa_mpjpe"] / top["average"]["pa_mpjpe"]
    series = [results[str(k)][method]["pa_mpjpe"] for k in range(1, cameras + 1)]
    out["falls_every_step"] = all(b < a for a, b in zip(series, series[1:]))
    out["beats_best_single"] = ours["pa_mpjpe"] < top["best_single"]["pa_mpjpe"]
    if "oracle" in top:
        out["gap_to_oracle_pa_mpjpe_mm"] = ours["pa_mpjpe"] - top["oracle"]["pa_mpjpe"]
        out["gap_to_oracle_body_geodesic_deg"] = ours["body_geodesic_deg"] - top["oracle"]["body_geodesic_deg"]
    return out


def method_order(results) -> Sequence[str]:
    present = set().union(*(set(t) for t in results.values()))
    order = ("single", "best_single") + BASELINES + ("jrn", "jrn+srn", "jrn+srn:so3", "jrn+srn:axis_angle", "oracle")
    return [m for m in order if m in present]
