"""Offline replay speed: a 4-camera, 30 Hz ViewEstimate bag through `muc-ros replay` (fusion only).

The baseline is real time (the bag's duration): ratio = bag seconds / wall seconds is the
multiple of real time (targets: >= 8x with the default outputs, >= 10x with fused bodies only).
Replay fuses the synchronised sets in batches (muc_ros.core.replay.REPLAY_BATCH) on REPLAY_WORKERS
threads, writing the output bag on another; measured alongside: the same with one fusion worker,
replay with mesh and markers off (mesh_rate = marker_rate = 0), the same with srn_rate 10 Hz (not
the default: it trades expression accuracy for speed, see the README), replay one set at a time as
the live node fuses (batch_size 1), and, on the same synchronised sets without bag, synchroniser or
outputs, the fusion pipeline alone batched (FusionPipeline.fuse_many) and one set at a time (fuse),
on one thread: what one fusion worker can reach. Each replay row gives the CPU time of the whole
process too: on a shared machine the wall time moves with the other load, the CPU time much less.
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
TARGET_DEFAULT = ">= 8x real time"
TARGET_FUSED = ">= 10x real time"
FUSED_ONLY = {"marker_rate": 0.0, "mesh_rate": 0.0}


def _pipeline(body_model, srn_rate: float = 0.0):
    """The node's default pipeline (jrn+srn with the shipped checkpoint, network_precision auto)."""
    from muc_ros.fusion.pipeline import FusionPipeline

    return FusionPipeline.create(body_model=body_model, precision="auto", srn_rate=srn_rate, srn_tolerance_s=0.02)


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
        fewer_srn = _pipeline(body_model, srn_rate=10.0)
        cases = (  # case, params, batch, workers, pipeline, target
            (f"replay, default outputs (body, {default}), {REPLAY_WORKERS} fusion workers", {}, REPLAY_BATCH,
             REPLAY_WORKERS, pipeline, TARGET_DEFAULT),
            (f"replay, default outputs (body, {default}), 1 fusion worker", {}, REPLAY_BATCH, 1, pipeline, ""),
            (f"replay, fused_body only (mesh_rate = marker_rate = 0), {REPLAY_WORKERS} fusion workers", FUSED_ONLY,
             REPLAY_BATCH, REPLAY_WORKERS, pipeline, TARGET_FUSED),
            (f"replay, default outputs, srn_rate 10 Hz (not the default), {REPLAY_WORKERS} fusion workers", {},
             REPLAY_BATCH, REPLAY_WORKERS, fewer_srn, ""),
            ("replay, fused_body only, one set at a time (batch_size 1, as the live node)", FUSED_ONLY, 1, 1,
             pipeline, ""))
        replay_bag(bag, Path(tmp) / "warmup_srn.mcap", pipeline=fewer_srn, params=dict(FUSED_ONLY))
        # best of `rounds`, the cases interleaved: on a shared machine noise only ever adds time
        rounds = 2 if quick else 3
        best = [(float("inf"), 0.0)] * len(cases)
        for r in range(rounds):
            for i, (_, params, batch, workers, pipe, _) in enumerate(cases):
                t0, cpu0 = time.perf_counter(), time.process_time()
                result = replay_bag(bag, Path(tmp) / f"out{r}_{i}.mcap", pipeline=pipe, params=dict(params),
                                    batch_size=batch, workers=workers)
                best[i] = min(best[i], (time.perf_counter() - t0, time.process_time() - cpu0))
        for (case, _, _, _, pipe, target), (wall, cpu) in zip(cases, best):
            rows.append(BenchRow("replay", case, wall, "s", baseline=result.bag_s, baseline_name="real time",
                                 target=target, note=f"{note}; networks {pipe.precision}; {result.fused} sets; whole "
                                                     f"replay_bag call, best of {rounds}; CPU {cpu:.2f} s"))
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
                             baseline_name="real time", note=f"{note}; {len(sets)} sets"))
        t0 = time.perf_counter()
        for views, reference, stamp in ordered:
            pipeline.fuse(views, reference, stamp)
        rows.append(BenchRow("replay", "FusionPipeline.fuse alone, one set at a time, same sets",
                             time.perf_counter() - t0, "s", baseline=bag_s, baseline_name="real time",
                             note=f"{note}; {len(sets)} sets"))
    return rows
