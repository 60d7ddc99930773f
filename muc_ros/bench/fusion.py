"""Fusion forward time (JRN + SRN + body layer) for N = 1, 2, 4, 8 views, batch 1, CPU.

Each case runs FusionPipeline.fuse end to end (validation, JRN, the SRN's body-layer pass and UV
maps for every view, the SRN, the final body-layer pass); with the shipped checkpoint the JRN's
consensus cues, flip and outlier checks and reweighting are part of it. The baseline is plain
averaging through the same pipeline (validation + final body-layer pass), measured in the same run.
Also at 4 views: the robust median (fusion_mode median) against averaging, and JRN mixing on SO(3)
against the paper's axis-angle mean.
"""

from __future__ import annotations

from typing import List

import torch

from muc_ros.eval.timing import BenchRow, time_ms

VIEW_COUNTS = (1, 2, 4, 8)


def run(quick: bool) -> List[BenchRow]:
    from muc_ros.body import load_body_model
    from muc_ros.fusion.pipeline import FusionPipeline
    from muc_ros.sim.dataset import generate_samples

    threads = 1
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        body = load_body_model()
        views = next(generate_samples(body, 1, max(VIEW_COUNTS), seed=99)).views
        pipes = {(mode, mixing): FusionPipeline.create(mode=mode, mixing=mixing, body_model=body)
                 for mode, mixing in (("jrn+srn", "axis_angle"), ("average", "axis_angle"), ("median", "axis_angle"),
                                      ("jrn", "axis_angle"), ("jrn", "so3"))}
        repeats = 5 if quick else 30
        note = f"torch threads {threads}, batch 1, shipped checkpoint, embedded body model"
        rows = []
        for n in VIEW_COUNTS:
            subset = views[:n]
            ours = time_ms(lambda: pipes[("jrn+srn", "axis_angle")].fuse(subset, "cam0", 0), repeats)
            base = time_ms(lambda: pipes[("average", "axis_angle")].fuse(subset, "cam0", 0), repeats)
            rows.append(BenchRow("fusion", f"jrn+srn forward, {n} view{'s' if n > 1 else ''}", ours, "ms", base,
                                 "plain average (same pipeline)", "<= 25 ms at 4 views" if n == 4 else "", note))
        subset = views[:4]
        median = time_ms(lambda: pipes[("median", "axis_angle")].fuse(subset, "cam0", 0), repeats)
        average = time_ms(lambda: pipes[("average", "axis_angle")].fuse(subset, "cam0", 0), repeats)
        rows.append(BenchRow("fusion", "median forward (chordal L1, no network), 4 views", median, "ms", average,
                             "plain average (same pipeline)", "", note))
        so3 = time_ms(lambda: pipes[("jrn", "so3")].fuse(subset, "cam0", 0), repeats)
        aa = time_ms(lambda: pipes[("jrn", "axis_angle")].fuse(subset, "cam0", 0), repeats)
        rows.append(BenchRow("fusion", "jrn forward, SO(3) chordal mean, 4 views", so3, "ms", aa, "axis-angle mean", "", note))
        return rows
    finally:
        torch.set_num_threads(previous)
