"""Fusion forward time (JRN + SRN + body layer) for N = 1, 2, 4, 8 views, batch 1, CPU.

Each case runs FusionPipeline.fuse end to end (validation, JRN, the SRN's body-layer pass and UV
maps for every view, the SRN, the final body-layer pass); with the shipped checkpoint the JRN's
consensus cues, flip and outlier checks and reweighting are part of it. The baseline is plain
averaging through the same pipeline (validation + final body-layer pass), measured in the same run.
Also at 4 views: the robust median (fusion_mode median) against averaging; JRN mixing on SO(3)
against the paper's axis-angle mean; the networks in bfloat16 against float32 (native where the CPU
has AMX / AVX-512 BF16, else emulated and slower: what network_precision auto avoids there); a 30 Hz
stream of 4-view sets with srn_rate 10 Hz against the SRN on every set.
"""

from __future__ import annotations

from typing import List

import torch

from muc_ros.eval.timing import BenchRow, time_ms

VIEW_COUNTS = (1, 2, 4, 8)
STREAM_NS = 33_333_333  # 30 Hz


def _bf16_row(body, views, repeats: int, note: str) -> BenchRow:
    from muc_ros.fusion.pipeline import FusionPipeline
    from muc_ros.fusion.precision import native_bf16

    exact, low = (FusionPipeline.create(body_model=body, precision=p) for p in ("float32", "bfloat16"))
    ms_low = time_ms(lambda: low.fuse(views, "cam0", 0), repeats)
    ms_exact = time_ms(lambda: exact.fuse(views, "cam0", 0), repeats)
    how = "native bf16 (AMX / AVX-512 BF16)" if native_bf16() else "emulated: no native bf16 on this CPU, auto keeps float32"
    return BenchRow("fusion", "jrn+srn forward, 4 views, networks in bfloat16", ms_low, "ms", ms_exact,
                    "float32 networks", "", f"{note}; {how}")


def _srn_rate_row(body, generate_samples, repeats: int, note: str) -> BenchRow:
    """Mean fusion time per set over one second of a 30 Hz stream, SRN at most 10 times a second."""
    from muc_ros.fusion.pipeline import FusionPipeline

    samples = [s.views for s in generate_samples(body, 6, 4, seed=7)]
    stream = [(samples[k % len(samples)], "cam0", k * STREAM_NS) for k in range(30)]
    pipes = {rate: FusionPipeline.create(body_model=body, srn_rate=rate, srn_tolerance_s=0.02) for rate in (0.0, 10.0)}

    def per_set(pipe) -> float:
        pipe.fuse(*stream[0])  # warm-up; the stream starting again at stamp 0 restarts the SRN period
        return time_ms(lambda: [pipe.fuse(*s) for s in stream], max(1, repeats // 5)) / len(stream)

    every, reuse = per_set(pipes[0.0]), per_set(pipes[10.0])
    return BenchRow("fusion", "jrn+srn, 4 views at 30 Hz, srn_rate 10 Hz: mean per set", reuse, "ms", every,
                    "SRN on every set (srn_rate 0, the default)", "", f"{note}; 30 sets")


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
                                 "plain average (same pipeline)", "<= 10 ms at 4 views" if n == 4 else "", note))
        subset = views[:4]
        median = time_ms(lambda: pipes[("median", "axis_angle")].fuse(subset, "cam0", 0), repeats)
        average = time_ms(lambda: pipes[("average", "axis_angle")].fuse(subset, "cam0", 0), repeats)
        rows.append(BenchRow("fusion", "median forward (chordal L1, no network), 4 views", median, "ms", average,
                             "plain average (same pipeline)", "", note))
        so3 = time_ms(lambda: pipes[("jrn", "so3")].fuse(subset, "cam0", 0), repeats)
        aa = time_ms(lambda: pipes[("jrn", "axis_angle")].fuse(subset, "cam0", 0), repeats)
        rows.append(BenchRow("fusion", "jrn forward, SO(3) chordal mean, 4 views", so3, "ms", aa, "axis-angle mean", "", note))
        rows.append(_bf16_row(body, subset, repeats, note))
        rows.append(_srn_rate_row(body, generate_samples, repeats, note))
        return rows
    finally:
        torch.set_num_threads(previous)
