"""Encoder benchmark (SMPLer-X part): network images/s on this machine's CPU per size and batch.

Random weights (timing does not depend on their values). Batch 4 is what one process serving four
cameras runs; its baseline is batch 1 measured in the same run, so the ratio is the batching
speed-up. The published V100 batch-1 speed (REFERENCE.md) is listed as context only. In full mode
a last row times the whole backend (crop, network, SMPL-X layer) for 4 cameras, batched against
one camera per call.
"""

from __future__ import annotations

import os
import tempfile
from typing import List

import numpy as np
import torch

from muc_ros.encoder.smplerx import SIZES, build_model, save_checkpoint
from muc_ros.eval.timing import BenchRow, time_ms
from muc_ros.geometry.types import ImageFrame

QUICK_SIZES = ("s32", "b32")


def _ms_per_image(model, batch: int, repeats: int, warmup: int) -> float:
    x = torch.rand(batch, 3, 512, 384)
    with torch.inference_mode():
        return time_ms(lambda: model(x), repeats=repeats, warmup=warmup) / batch


def run(quick: bool) -> List[BenchRow]:
    """Rows 'smplerx <size> batch <n>' in ms per image; quick: s32 and b32 only, 2 repeats, no backend
    row (about 10 s on an idle 2-core machine)."""
    repeats, warmup = (2, 1) if quick else (5, 2)
    threads = torch.get_num_threads()
    rows: List[BenchRow] = []
    for name in QUICK_SIZES if quick else tuple(SIZES):
        size = SIZES[name]
        torch.manual_seed(0)
        model = build_model(name)
        one = _ms_per_image(model, 1, repeats, warmup)
        four = _ms_per_image(model, 4, repeats, warmup)
        context = f"published V100 batch 1: {size.v100_fps:g} img/s"
        note = f"CPU, {threads} torch threads, random weights, network only (crop and SMPL-X layer excluded)"
        rows.append(BenchRow("encoders", f"smplerx {name} batch 1", one, "ms/img", target=context,
                             note=f"{1000 / one:.2f} img/s; {note}"))
        rows.append(BenchRow("encoders", f"smplerx {name} batch 4", four, "ms/img", baseline=one,
                             baseline_name="batch 1, same run", target=context,
                             note=f"{1000 / four:.2f} img/s; {note}"))
        del model
    if not quick:
        rows.append(_backend_row(repeats, warmup, threads))
    return rows


def _backend_row(repeats: int, warmup: int, threads: int) -> BenchRow:
    """The whole smplerx backend (crop, network, SMPL-X layer, ViewEstimate) for 4 cameras of
    640 x 480: one batched estimate() call against 4 calls of one camera each."""
    from muc_ros.encoder.smplerx_backend import SmplerXEncoder

    rng = np.random.default_rng(0)
    frames = [ImageFrame(i, f"cam{i}", f"cam{i}_optical", rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))
              for i in range(4)]
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "smpler_x_s32.pth.tar")
        torch.manual_seed(0)
        save_checkpoint(build_model("s32"), path)
        encoder = SmplerXEncoder(checkpoint=path)
    batched = time_ms(lambda: encoder.estimate(frames), repeats=repeats, warmup=warmup)
    one_by_one = time_ms(lambda: [encoder.estimate([f]) for f in frames], repeats=repeats, warmup=warmup)
    encoder.close()
    return BenchRow("encoders", "smplerx s32 backend, 4 cameras in one call", batched, "ms/set",
                    baseline=one_by_one, baseline_name="4 single-camera calls, same run",
                    note=f"CPU, {threads} torch threads, 640x480 images, crop + network + SMPL-X layer (embedded)")
