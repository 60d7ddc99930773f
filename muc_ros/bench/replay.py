"""Offline replay speed: a 4-camera, 30 Hz ViewEstimate bag through `muc-ros replay` (fusion only).

The baseline is real time (the bag's duration): ratio = bag seconds / wall seconds is the
multiple of real time (target >= 5x). Replay fuses the synchronised sets in batches
(muc_ros.core.replay.REPLAY_BATCH) on REPLAY_WORKERS threads, writing the output bag on another;
measured alongside: the same with one fusion worker, replay with mesh and markers off
(mesh_rate = marker_rate = 0), replay one set at a time as the live node fuses (batch_size 1),
and, on the same synchronised sets without bag, synchroniser or outputs, the fusion pipeline alone
batched (FusionPipeline.fuse_many) and one set at a time (fuse), on one thread: what one fusion
worker can reach.
"""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import List

import torch

from muc_ros.eval.timing import BenchRow

CAMERAS = 4
FPS = 30.0
TARGET = ">= 5x real time"
FUSED_ONLY = {"marker_rate": 0.0, "mesh_rate": 0.0}


def _pipeline(body_model):
    """The default pipeline (jrn+srn with the shipped checkpoint)."""
    from muc_ros.fusion.pipeline import FusionPipeline

    return FusionPipeline.create(body_model=body_model)


def run(quick: bool) -> List[BenchRow]:
    previous_threads = torch.get_num_threads()
    threads = 1  # as `muc-ros replay` runs by default (--threads)
    torch.set_num_threads(threads)
    try:
        return _rows(quick, threads)
    finally:
        torch.set_num_threads(previous_threads)


def _rows(quick: bool, threads: int) -> List[BenchRow]:
    from muc_ros.bag import convert as C
    from muc_ros.bag.io import BagReader
    from muc_ros.body import load_body_model
    from muc_ros.core.replay import REPLAY_BATCH, REPLAY_WORKERS, replay_bag
    from muc_ros.sim.sim_bag import write_sim_bag

    seconds = 10.0  # a short bag is mostly start-up and the last batches (3 s: ~20 % slower per set)
    body_model = load_body_model()
    pipeline = _pipeline(body_model)
    note = f"{CAMERAS} cams x {FPS:g} Hz, {seconds:g} s bag, mode {pipeline.mode}, torch threads {threads}"
    rows: List[BenchRow] = []
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "views.mcap"
        write_sim_bag(bag, num_cameras=CAMERAS, seconds=seconds, fps=FPS, seed=0, images=False, body_model=body_model)
        replay_bag(bag, Path(tmp) / "warmup.mcap", pipeline=pipeline, params=dict(FUSED_ONLY))
        default = f"mesh 15 Hz, markers 10 Hz, batches of {REPLAY_BATCH}"
        cases = (
            (f"replay, default outputs (body, {default}), {REPLAY_WORKERS} fusion workers", {}, REPLAY_BATCH,
             REPLAY_WORKERS),
            (f"replay, default outputs (body, {default}), 1 fusion worker", {}, REPLAY_BATCH, 1),
            (f"replay, fused_body only (mesh_rate = marker_rate = 0), {REPLAY_WORKERS} fusion workers", FUSED_ONLY,
             REPLAY_BATCH, REPLAY_WORKERS),
            ("replay, fused_body only, one set at a time (batch_size 1, as the live node)", FUSED_ONLY, 1, 1))
        # best of `rounds`, the cases interleaved: on a shared machine noise only ever adds time
        rounds = 2 if quick else 3
        best = [float("inf")] * len(cases)
        for r in range(rounds):
            for i, (_, params, batch, workers) in enumerate(cases):
                t0 = time.perf_counter()
                result = replay_bag(bag, Path(tmp) / f"out{r}_{i}.mcap", pipeline=pipeline, params=dict(params),
                                    batch_size=batch, workers=workers)
                best[i] = min(best[i], time.perf_counter() - t0)
        for (case, *_), wall in zip(cases, best):
            rows.append(BenchRow("replay", case, wall, "s", baseline=result.bag_s, baseline_name="real time",
                                 target=TARGET, note=f"{note}; {result.fused} sets; whole replay_bag call, "
                                                     f"best of {rounds}"))
        with BagReader(bag) as reader:
            sets = defaultdict(list)
            for m in reader.messages([f"/cam{i}/view_estimate" for i in range(CAMERAS)]):
                view = C.view_from_msg(reader.deserialize(m))
                sets[view.stamp_ns].append(view)
            bag_s = reader.duration_ns / 1e9
        ordered = [(views, "cam0", stamp) for stamp, views in sorted(sets.items())]
        t0 = time.perf_counter()
        for i in range(0, len(ordered), REPLAY_BATCH):
            pipeline.fuse_many(ordered[i:i + REPLAY_BATCH])
        rows.append(BenchRow("replay", f"FusionPipeline.fuse_many alone, batches of {REPLAY_BATCH}, same sets, one "
                             "thread (what one fusion worker can reach)", time.perf_counter() - t0, "s", baseline=bag_s,
                             baseline_name="real time", target=TARGET, note=f"{note}; {len(sets)} sets"))
        t0 = time.perf_counter()
        for views, reference, stamp in ordered:
            pipeline.fuse(views, reference, stamp)
        rows.append(BenchRow("replay", "FusionPipeline.fuse alone, one set at a time, same sets",
                             time.perf_counter() - t0, "s", baseline=bag_s, baseline_name="real time",
                             target=TARGET, note=f"{note}; {len(sets)} sets"))
    return rows
