"""The live fusion node under load, across real processes (slow: soaks and load scenarios).

The node runs with its own queue and load-shedding defaults (not the deep queues of the other graph
tests). Latency of a fused body: its arrival at the recorder minus the publish time of the newest of
its views (one host clock). Every claim is a ratio against the clean phase of the same run.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np
import pytest
from test_ros_graph import CAMS, start_cameras, start_fusion_and_recorder

from muc_ros.core.params import FUSION_PARAMS
from muc_ros.ros.probe import ProcessGroup, read_jsonl

pytestmark = [pytest.mark.graph, pytest.mark.slow]
S = 1_000_000_000
NODE_DEFAULTS = {s.name: s.default for s in FUSION_PARAMS if s.name in ("qos.depth", "queue_size", "max_queue_delay",
                                                                        "fusion_queue")}


def _run(tmp: Path, env: dict, seconds: float, extra=lambda cam: [], sample_rss_at: Tuple[float, ...] = (),
         during=lambda g, start_at: None, **overrides):
    """Cameras at 30 Hz for `seconds` into the node (overrides: its parameters; during(g, start_at): more
    processes once the cameras start); returns (start_ns, bodies, cameras' logs, RSS samples in kB at the
    sample_rss_at seconds)."""
    rss: List[int] = []
    with ProcessGroup(tmp) as g:
        start_fusion_and_recorder(g, env, **{**NODE_DEFAULTS, **overrides})
        g.wait_for("fusion", "fusing 4 views", 60)
        g.wait_for("recorder", "recorder up", 30)
        start_at = start_cameras(g, env, seconds, extra)
        during(g, start_at)
        for at in sample_rss_at:
            time.sleep(max(0.0, start_at + at - time.time()))
            rss.append(_rss_kb(g.procs["fusion"].pid))
        for cam in CAMS:
            assert g.wait(cam, seconds + 60) == 0, g.output(cam)
        time.sleep(1.5)
        assert g.stop("fusion") == 0, g.output("fusion")
        g.stop("recorder")
    logs = {cam: read_jsonl(tmp / f"{cam}.jsonl") for cam in CAMS}
    bodies = [b for b in read_jsonl(tmp / "bodies.jsonl") if "camera_ids" in b]
    return int(start_at * S), bodies, logs, rss


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError(f"no VmRSS for process {pid}")


def _latencies_ms(bodies, logs) -> List[Tuple[int, float]]:
    """(stamp of the set, latency ms) per fused body."""
    published: Dict[Tuple[str, int], int] = {(cam, r["stamp_ns"]): r["publish_ns"] for cam, rs in logs.items() for r in rs}
    out = []
    for b in bodies:
        last = max(published[(cam, stamp)] for cam, stamp in zip(b["camera_ids"], b["view_stamps_ns"]))
        out.append((b["stamp_ns"], (b["receive_ns"] - last) / 1e6))
    return out


def _p95(values) -> float:
    return float(np.percentile(np.asarray(values), 95))


def test_soak_clean_4_cameras_at_30_hz_for_240_s(tmp_path, ros_domain_env):
    start_ns, bodies, logs, rss = _run(tmp_path, ros_domain_env, 240.0, sample_rss_at=(30.0, 235.0))
    full = [b for b in bodies if len(b["camera_ids"]) == 4]
    latencies = [ms for _, ms in _latencies_ms(bodies, logs)]
    print(f"soak: {len(full)}/{len(logs['cam0'])} full sets fused, latency p50 {np.median(latencies):.1f} ms, "
          f"p95 {_p95(latencies):.1f} ms, RSS {rss[0]} -> {rss[1]} kB ({100 * (rss[1] / rss[0] - 1):+.1f} %)")
    assert len(logs["cam0"]) == 7200 and len(full) >= 0.99 * 7200
    assert rss[1] <= 1.05 * rss[0], f"RSS grew from {rss[0]} to {rss[1]} kB"


def test_50_mb_views_once_a_second_are_dropped_undecoded_and_leave_nothing_behind(tmp_path, ros_domain_env):
    """From 5 s to 15 s another process publishes a 50 MB view on cam0's topic every second: each one that
    reaches the node is dropped undecoded (oversized), the node's memory stops growing once DDS has sized
    its sample pool for them (RSS after 5 of them vs at the end), and from 1 s after the flow the regular
    sets are fused as before it. (While it flows, DDS itself carries 50 MB/s: what that costs the other
    sets depends on the machine; it is printed, not asserted.)"""
    def big_views(g: ProcessGroup, start_at: float) -> None:
        time.sleep(max(0.0, start_at + 5.0 - time.time()))
        g.start("big", [sys.executable, str(Path(__file__).parent / "procs" / "raw_views.py"), "--bad", "0",
                        "--good", "0", "--big-bytes", "50000000", "--big-every", "1", "--big-seconds", "10"], env)

    env = ros_domain_env
    start_ns, bodies, logs, rss = _run(tmp_path, env, 25.0, during=big_views, sample_rss_at=(4.5, 10.5, 24.0))
    drops = [r for r in read_jsonl(tmp_path / "bodies.jsonl") if r.get("diagnostics") == "/fusion_node: drops"]
    oversized = int(drops[-1]["values"].get("drops.oversized", 0))
    fused = {b["stamp_ns"] for b in bodies}
    frames = [r["stamp_ns"] for r in logs["cam0"]]  # a body carries its reference (cam0) view's stamp
    lat = _latencies_ms(bodies, logs)

    def share(lo_s, hi_s):
        inside = [s for s in frames if start_ns + lo_s * S <= s < start_ns + hi_s * S]
        return sum(s in fused for s in inside) / len(inside)

    def p95(lo_s, hi_s):
        return _p95([ms for s, ms in lat if start_ns + lo_s * S <= s < start_ns + hi_s * S])

    print(f"50 MB views: {oversized} reached the node, dropped undecoded; regular sets fused {100 * share(1, 5):.1f} % "
          f"before, {100 * share(5.5, 15):.1f} % during, {100 * share(16, 25):.1f} % after; latency p95 "
          f"{p95(1, 5):.1f} / {p95(5.5, 15):.1f} / {p95(16, 25):.1f} ms; RSS {rss[0]} / {rss[1]} / {rss[2]} kB")
    assert oversized >= 1, "no 50 MB view reached the node"
    assert rss[2] <= 1.05 * rss[1] + 20_000, "the node's memory kept growing with the big views"
    assert share(16, 25) >= 0.95 and p95(16, 25) <= 1.5 * p95(1, 5) + 20.0


def test_after_a_10x_burst_on_every_camera_latency_is_back_within_a_second(tmp_path, ros_domain_env):
    """Every camera sends 10x its rate for 2 s (from 5 s on): the node sheds what it cannot fuse, and from
    1 s after the burst the latency is that of before it."""
    burst = ["--burst-at", "5.0", "--burst-seconds", "2.0", "--burst-factor", "10"]
    start_ns, bodies, logs, _ = _run(tmp_path, ros_domain_env, 14.0, extra=lambda cam: burst)
    lat = _latencies_ms(bodies, logs)
    before = [ms for s, ms in lat if start_ns + S <= s < start_ns + 5 * S]
    tail = [ms for s, ms in lat if s >= start_ns + 8 * S]
    tail_frames = [r["stamp_ns"] for r in logs["cam1"] if r["stamp_ns"] >= start_ns + 8 * S]
    print(f"10x burst: latency p95 {_p95(before):.1f} ms before, {_p95(tail):.1f} ms from 1 s after it; "
          f"{len(tail)}/{len(tail_frames)} sets fused in the tail")
    assert _p95(tail) <= 1.5 * _p95(before) + 20.0
    assert len(tail) >= 0.95 * len(tail_frames)
