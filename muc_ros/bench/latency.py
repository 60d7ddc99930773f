"""End-to-end latency across real processes: 4 synthetic cameras at 30 Hz -> fusion node -> recorder.

Latency of a set = FusedBody receipt - publish time of the set's last ViewEstimate (the set cannot
be complete earlier), wall clock of one machine. Two fusion nodes listen to the same cameras in the
same run: ours (min_period 0.02 s: a complete set goes out at once) and, as the baseline, the same
node with min_period 0, which waits for the next frame like message_filters' ApproximateTime.
Fusion mode "average" (the probe's views carry no encoder tokens); the networks' own compute
time is the fusion benchmark's. Also: the fusion node's CPU share and whether a backlog grows.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np
import yaml

from muc_ros.eval.timing import BenchRow
from muc_ros.ros.probe import ProcessGroup, read_jsonl

CAMS = ["cam0", "cam1", "cam2", "cam3"]
TOPICS = [f"/{c}/view_estimate" for c in CAMS]
COMMON = {"view_topics": TOPICS, "min_views": 2, "fusion_mode": "average", "mesh_rate": 0.0, "marker_rate": 0.0,
          "diagnostics_period": 0.5}


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat", encoding="utf-8") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _latencies_ms(bodies: List[dict], published: Dict[Tuple[str, int], int]) -> np.ndarray:
    out = []
    for b in bodies:
        if "camera_ids" in b:
            last = max(published[(c, s)] for c, s in zip(b["camera_ids"], b["view_stamps_ns"]))
            out.append((b["receive_ns"] - last) / 1e6)
    return np.asarray(out)


def measure(seconds: float, folder: Path) -> dict:
    """Run the graph for `seconds` of camera time; returns latencies (ms), CPU share, counts."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(200 + os.getpid() % 30), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    config = folder / "fusion.yaml"
    config.write_text(yaml.safe_dump({
        "/fusion_node": {"ros__parameters": {**COMMON, "view_topics": list(TOPICS), "min_period": 0.02}},
        "/baseline/fusion_node": {"ros__parameters": {**COMMON, "view_topics": list(TOPICS), "min_period": 0.0}},
    }))
    py = sys.executable
    with ProcessGroup(folder) as g:
        for ns in ("/", "/baseline"):
            tag = ns.strip("/") or "ours"
            g.start(f"fusion_{tag}", [py, "-m", "muc_ros.ros.fusion_node", "--ros-args", "-r", f"__ns:={ns}",
                                      "--params-file", str(config)], env)
            g.start(f"recorder_{tag}", [py, "-m", "muc_ros.ros.probe", "record", "--topic",
                                        f"{ns.rstrip('/')}/fused_body", "--node", f"{ns.rstrip('/')}/fusion_node",
                                        "--log", str(folder / f"bodies_{tag}.jsonl")], env)
        for tag in ("ours", "baseline"):
            g.wait_for(f"fusion_{tag}", "fusing 4 views", 120)
            g.wait_for(f"recorder_{tag}", "recorder up", 60)
        go = folder / "go"
        for i, cam in enumerate(CAMS):
            g.start(cam, [py, "-m", "muc_ros.ros.probe", "views", "--camera", cam, "--seconds", str(seconds),
                          "--seed", str(i), "--start-file", str(go), "--log", str(folder / f"{cam}.jsonl")], env)
        for cam in CAMS:
            g.wait_for(cam, "ready", 60)
        pid = g.procs["fusion_ours"].pid
        cpu0, wall0 = _cpu_seconds(pid), time.monotonic()
        (folder / "go.tmp").write_text(repr(time.time() + 0.3))
        (folder / "go.tmp").rename(go)
        for cam in CAMS:
            g.procs[cam].wait(seconds + 60)
        cpu_share = (_cpu_seconds(pid) - cpu0) / (time.monotonic() - wall0)
        time.sleep(1.0)
        for name in list(g.procs):
            g.stop(name)
    published = {(cam, r["stamp_ns"]): r["publish_ns"] for cam in CAMS for r in read_jsonl(folder / f"{cam}.jsonl")}
    result = {"cpu_share": cpu_share, "frames": len(read_jsonl(folder / "cam0.jsonl"))}
    for tag in ("ours", "baseline"):
        records = read_jsonl(folder / f"bodies_{tag}.jsonl")
        result[tag] = _latencies_ms(records, published)
        pending = [int(r["values"]["pending_views"]) for r in records if r.get("diagnostics", "").endswith(": output")]
        result[f"{tag}_pending"] = pending[-1] if pending else -1
    return result


def run(quick: bool) -> List[BenchRow]:
    seconds = 4.0 if quick else 20.0
    with tempfile.TemporaryDirectory(prefix="muc_latency_") as tmp:
        r = measure(seconds, Path(tmp))
    ours, base = r["ours"], r["baseline"]
    half = len(ours) // 2
    note = (f"{len(ours)} / {r['frames']} frames fused in {seconds:g} s; 8 processes on this machine; "
            f"fusion mode average; torch threads per node: {os.environ.get('MUC_ROS_TORCH_THREADS', '1')}")
    rows = []
    for q in (50, 95):
        rows.append(BenchRow("latency", f"4 cameras at 30 Hz: last view publish -> FusedBody, p{q}",
                             float(np.percentile(ours, q)), "ms", baseline=float(np.percentile(base, q)),
                             baseline_name="same node, min_period 0 (message_filters waits a frame)",
                             target="< 33 ms (one frame)", note=note))
    rows.append(BenchRow("latency", "fusion node CPU share (4 cameras at 30 Hz)", 100 * r["cpu_share"], "% of a core",
                         target="< 100 % (keeps up)", note="utime + stime of the process over the camera run"))
    rows.append(BenchRow("latency", "backlog: p50 latency, second half of the run", float(np.median(ours[half:])), "ms",
                         baseline=float(np.median(ours[:half])), baseline_name="first half",
                         target="ratio ~1 (no growth)",
                         note=f"views pending in the synchroniser at the end: {r['ours_pending']}"))
    return rows
