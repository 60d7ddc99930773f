"""Evaluation results as JSON, a Markdown table and a PNG plot of error against the number of cameras."""

from __future__ import annotations

import json
import os
from typing import Dict, List

from muc_ros.eval.benchmark import METRICS, method_order

_LABELS = {"pa_mpjpe": "PA-MPJPE", "mpjpe": "MPJPE", "pa_mpvpe": "PA-MPVPE", "pa_mpvpe_hands": "PA-MPVPE hands",
           "pa_mpvpe_face": "PA-MPVPE face"}


def markdown_tables(results: Dict[str, Dict[str, Dict[str, float]]], targets: Dict[str, object]) -> str:
    """The by-cameras table (JRN+SRN, PA-MPJPE / PA-MPVPE) and the ablation at the largest k, in mm."""
    ks = sorted(results, key=int)
    methods = method_order(results)
    lines: List[str] = ["### Error by number of cameras (PA-MPJPE / PA-MPVPE, mm)", "",
                        "| method | " + " | ".join(f"{k} cam" for k in ks) + " |",
                        "|---|" + "---|" * len(ks)]
    for m in methods:
        cells = [f"{results[k][m]['pa_mpjpe']:.1f} / {results[k][m]['pa_mpvpe']:.1f}" if m in results[k] else "-" for k in ks]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    top = ks[-1]
    lines += ["", f"### Ablation at {top} cameras (mm)", "", "| method | " + " | ".join(_LABELS[m] for m in METRICS) + " |",
              "|---|" + "---|" * len(METRICS)]
    for m in methods:
        lines.append(f"| {m} | " + " | ".join(f"{results[top][m][x]:.1f}" for x in METRICS) + " |")
    if targets:
        lines += ["", "### Targets", ""]
        for key, value in targets.items():
            text = f"{value:.1%}" if key.startswith("gain") else f"{value:.1f}" if isinstance(value, float) else str(value)
            lines.append(f"- {key}: {text}")
    return "\n".join(lines) + "\n"


def plot(results: Dict[str, Dict[str, Dict[str, float]]], path: str) -> None:
    """PNG: PA-MPJPE and PA-MPVPE against the number of cameras, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ks = sorted(results, key=int)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, metric in zip(axes, ("pa_mpjpe", "pa_mpvpe")):
        for m in method_order(results):
            xs = [int(k) for k in ks if m in results[k]]
            ax.plot(xs, [results[str(k)][m][metric] for k in xs], marker="o", label=m)
        ax.set_xlabel("number of cameras")
        ax.set_ylabel(f"{_LABELS[metric]} (mm)")
        ax.set_xticks([int(k) for k in ks])
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle("muc_ros fusion on the synthetic test set")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(results, targets, meta: Dict[str, object], out_dir: str) -> Dict[str, str]:
    """results.json, results.md and error_vs_cameras.png in out_dir; returns their paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = {"json": os.path.join(out_dir, "results.json"), "markdown": os.path.join(out_dir, "results.md"),
             "plot": os.path.join(out_dir, "error_vs_cameras.png")}
    with open(paths["json"], "w", encoding="utf-8") as f:
        json.dump({"meta": meta, "results": results, "targets": targets}, f, indent=2)
    with open(paths["markdown"], "w", encoding="utf-8") as f:
        f.write(markdown_tables(results, targets))
    plot(results, paths["plot"])
    return paths
