"""Offline replay speed: a 4-camera, 30 Hz ViewEstimate bag through `muc-ros replay` (fusion only).

The baseline is real time (the bag's duration): ratio = bag seconds / wall seconds is the
multiple of real time (target >= 5x). Measured alongside, on the same synchronised sets: the
fusion pipeline alone (FusionPipeline.fuse per set, no bag, no synchroniser, no outputs), which
bounds what replay can reach, and replay without mesh and markers (mesh_rate = marker_rate = 0).
"""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import List

import torch

from muc_ros.bench import BenchRow

CAMERAS = 4
FPS = 30.0
TARGET = ">= 5x real time"


def _pipeline(body_model):
    """The default pipeline (jrn+srn with the shipped checkpoint)."""
    from muc_ros.fusion.pipeline import FusionPipeline

    return FusionPipeline.create(body_model=body_model)


def run(quick: bool) -> List[BenchRow]:
    from muc_ros.bag import convert as C
    from muc_ros.bag.io import BagReader
    from muc_ros.bag.replay import replay_bag
    from muc_ros.bag.sim_bag import write_sim_bag
    from muc_ros.body import load_body_model

    threads = torch.get_num_threads()
    seconds = 1.0 if quick else 10.0
    body_model = load_body_model()
    pipeline = _pipeline(body_model)
    note = f"{CAMERAS} cams x {FPS:g} Hz, {seconds:g} s bag, mode {pipeline.mode}, torch threads {threads}"
    rows: List[BenchRow] = []
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "views.mcap"
        write_sim_bag(bag, num_cameras=CAMERAS, seconds=seconds, fps=FPS, seed=0, images=False, body_model=body_model)
        replay_bag(bag, Path(tmp) / "warmup.mcap", pipeline=pipeline,
                   params={"marker_rate": 0.0, "mesh_rate": 0.0, "view_topics": ["cam0/view_estimate"]})
        for case, params in (("replay, default outputs (body, mesh 15 Hz, markers 10 Hz)", {}),
                             ("replay, fused_body only (mesh_rate = marker_rate = 0)",
                              {"marker_rate": 0.0, "mesh_rate": 0.0})):
            t0 = time.perf_counter()
            result = replay_bag(bag, Path(tmp) / f"out{len(rows)}.mcap", pipeline=pipeline, params=params)
            wall = time.perf_counter() - t0
            rows.append(BenchRow("replay", case, wall, "s", baseline=result.bag_s, baseline_name="real time",
                                 target=TARGET, note=f"{note}; {result.fused} sets"))
        with BagReader(bag) as reader:
            sets = defaultdict(list)
            for m in reader.messages([f"/cam{i}/view_estimate" for i in range(CAMERAS)]):
                view = C.view_from_msg(reader.deserialize(m))
                sets[view.stamp_ns].append(view)
            bag_s = reader.duration_ns / 1e9
        t0 = time.perf_counter()
        for stamp, views in sorted(sets.items()):
            pipeline.fuse(views, "cam0", stamp)
        rows.append(BenchRow("replay", "FusionPipeline.fuse alone, same sets (the ceiling)", time.perf_counter() - t0,
                             "s", baseline=bag_s, baseline_name="real time", target=TARGET,
                             note=f"{note}; {len(sets)} sets"))
    return rows
