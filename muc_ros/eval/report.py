"""Evaluation results as JSON, a Markdown table and a PNG plot of error against the number of cameras."""

from __future__ import annotations

import json
import os
from typing import Dict, List, Optional

from muc_ros.eval.benchmark import METRICS, method_order
from muc_ros.fusion.baselines import BASELINES

_LABELS = {"pa_mpjpe": "PA-MPJPE", "mpjpe": "MPJPE", "pa_mpvpe": "PA-MPVPE", "pa_mpvpe_hands": "PA-MPVPE hands",
           "pa_mpvpe_face": "PA-MPVPE face", "body_geodesic_deg": "body geodesic (deg)"}


def markdown_tables(results: Dict[str, Dict[str, Dict[str, float]]], targets: Dict[str, object],
                    leakage: Optional[Dict[str, float]] = None) -> str:
    """The by-cameras table (PA-MPJPE / PA-MPVPE mm / body geodesic degrees), the ablation at the
    largest k, the targets and the leakage probe (eval.leakage: r2, oracle_r2, ceiling)."""
    ks = sorted(results, key=int)
    methods = method_order(results)
    lines: List[str] = ["### Error by number of cameras (PA-MPJPE mm / PA-MPVPE mm / body geodesic deg)", "",
                        "| method | " + " | ".join(f"{k} cam" for k in ks) + " |",
                        "|---|" + "---|" * len(ks)]
    for m in methods:
        cells = [f"{results[k][m]['pa_mpjpe']:.1f} / {results[k][m]['pa_mpvpe']:.1f} / "
                 f"{results[k][m]['body_geodesic_deg']:.2f}" if m in results[k] else "-" for k in ks]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    top = ks[-1]
    lines += ["", f"### Ablation at {top} cameras (mm; geodesic in degrees)", "",
              "| method | " + " | ".join(_LABELS[m] for m in METRICS) + " |", "|---|" + "---|" * len(METRICS)]
    for m in methods:
        lines.append(f"| {m} | " + " | ".join(f"{results[top][m][x]:.1f}" for x in METRICS) + " |")
    if targets:
        lines += ["", "### Targets", ""]
        for key, value in targets.items():
            text = f"{value:.1%}" if key.startswith("gain") else f"{value:.1f}" if isinstance(value, float) else str(value)
            lines.append(f"- {key}: {text}")
    if leakage:
        oracle = leakage.get("oracle_r2")
        lines += ["", "### Leakage probe", "",
                  f"R^2 of the view's own fusion inputs for its per-joint log error (beyond the joint's identity): "
                  f"{leakage['r2']:.2f} (ceiling {leakage['ceiling']:.2f}"
                  + (f"; the true noise level alone: {oracle:.2f})" if oracle is not None else ")")]
    return "\n".join(lines) + "\n"


def plot(results: Dict[str, Dict[str, Dict[str, float]]], path: str) -> None:
    """PNG: PA-MPJPE, PA-MPVPE and body geodesic error against the number of cameras, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ks = sorted(results, key=int)
    methods = method_order(results)
    colors = plt.get_cmap("tab20")(range(len(methods)))
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    for ax, metric in zip(axes, ("pa_mpjpe", "pa_mpvpe", "body_geodesic_deg")):
        for m, color in zip(methods, colors):
            xs = [int(k) for k in ks if m in results[k]]
            style = "--" if m in BASELINES else ":" if m in ("single", "best_single", "oracle") else "-"
            ax.plot(xs, [results[str(k)][m][metric] for k in xs], style, marker="o", color=color, label=m)
        ax.set_xlabel("number of cameras")
        ax.set_ylabel(_LABELS[metric] if metric == "body_geodesic_deg" else f"{_LABELS[metric]} (mm)")
        ax.set_xticks([int(k) for k in ks])
        ax.grid(alpha=0.3)
    axes[-1].legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8)
    fig.suptitle("muc_ros fusion on the synthetic test set (dashed: baselines without learning; dotted: single views, "
                 "oracle)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(results, targets, meta: Dict[str, object], out_dir: str,
                 leakage: Optional[Dict[str, float]] = None) -> Dict[str, str]:
    """results.json, results.md and error_vs_cameras.png in out_dir; returns their paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = {"json": os.path.join(out_dir, "results.json"), "markdown": os.path.join(out_dir, "results.md"),
             "plot": os.path.join(out_dir, "error_vs_cameras.png")}
    with open(paths["json"], "w", encoding="utf-8") as f:
        json.dump({"meta": meta, "results": results, "targets": targets, "leakage": leakage}, f, indent=2)
    with open(paths["markdown"], "w", encoding="utf-8") as f:
        f.write(markdown_tables(results, targets, leakage))
    plot(results, paths["plot"])
    return paths
