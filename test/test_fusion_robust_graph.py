"""The live fusion node against bad traffic, across real processes: undecodable and oversized views on
a topic, a bag played in a loop (stamps going back every pass)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_ros_graph import start_fusion_and_recorder

from muc_ros.bag import convert as C
from muc_ros.bag.io import BagWriter
from muc_ros.geometry.types import SmplxParams, ViewEstimate
from muc_ros.ros.probe import ProcessGroup, read_jsonl

pytestmark = pytest.mark.graph

PY = sys.executable
PROCS = Path(__file__).parent / "procs"
CAMS = ["cam0", "cam1", "cam2", "cam3"]
S = 1_000_000_000


def _last_status(records, name: str) -> dict:
    return [r for r in records if r.get("diagnostics") == f"/fusion_node: {name}"][-1]["values"]


def test_undecodable_and_oversized_views_are_counted_and_warned_without_rmw_noise(tmp_path, ros_domain_env):
    with ProcessGroup(tmp_path) as g:
        start_fusion_and_recorder(g, ros_domain_env, view_topics=["cam0/view_estimate"], min_views=1,
                                  max_message_size=65536)  # no stale drops: FUSION's max_queue_delay
        g.wait_for("fusion", "fusing 1 views", 60)
        g.wait_for("recorder", "recorder up", 30)
        g.start("raw", [PY, str(PROCS / "raw_views.py"), "--bad", "3", "--good", "30", "--big-bytes", "200000"],
                ros_domain_env)
        assert g.wait("raw", 60) == 0, g.output("raw")
        time.sleep(1.5)  # the diagnostics period after the last view
        assert g.stop("fusion") == 0, g.output("fusion")
        g.stop("recorder")
        node_output = g.output("fusion")
    records = read_jsonl(tmp_path / "bodies.jsonl")
    drops = _last_status(records, "drops")
    assert int(drops["drops.undecodable"]) >= 6 and drops["drops.oversized"] == "3", drops
    assert sum("camera_ids" in r for r in records) >= 25, "the good views after the bad ones were not fused"
    assert "sequence size exceeds" not in node_output and "Traceback" not in node_output
    warned = [line for line in node_output.splitlines() if "do not decode as a muc_msgs/msg/ViewEstimate" in line]
    assert 1 <= len(warned) <= 2 and "on 'cam0/view_estimate'" in warned[0], node_output  # once per period per topic


def _two_second_bag(path: Path) -> None:
    """4 cameras at 10 Hz for 2 s (20 sets), stamped in 2020 (the past of any clock), log time = stamp."""
    start = 1_577_836_800 * S
    with BagWriter(path) as w:
        for cam in CAMS:
            w.add_topic(f"/{cam}/view_estimate", "muc_msgs/msg/ViewEstimate")
        for i in range(20):
            for cam in CAMS:
                v = ViewEstimate(stamp_ns=start + i * S // 10, camera_id=cam, frame_id=f"{cam}_optical_frame",
                                 params=SmplxParams(transl=np.array([0.0, 0.0, 3.0], np.float32)))
                w.write_msg(f"/{cam}/view_estimate", v.stamp_ns, C.view_to_msg(v))


def test_bag_play_loop_into_the_live_node_fuses_every_pass(tmp_path, ros_domain_env):
    """`bag play --loop` of a 2 s bag (20 sets) for 10 s: every pass is fused, each loop one time jump."""
    bag = tmp_path / "two_seconds.mcap"
    _two_second_bag(bag)
    with ProcessGroup(tmp_path) as g:
        start_fusion_and_recorder(g, ros_domain_env)
        g.wait_for("fusion", "fusing 4 views", 60)
        g.wait_for("recorder", "recorder up", 30)
        g.start("play", [PY, "-m", "muc_ros.cli.main", "bag", "play", str(bag), "--loop", "--quiet",
                         "--wait-for-subscribers", "15"], ros_domain_env)
        deadline = time.monotonic() + 60
        while not any("camera_ids" in r for r in read_jsonl(tmp_path / "bodies.jsonl")):
            assert time.monotonic() < deadline and g.procs["play"].poll() is None, g.output("play")
            time.sleep(0.1)
        time.sleep(10.5)
        assert g.stop("play") == 0, g.output("play")
        time.sleep(1.0)
        assert g.stop("fusion") == 0, g.output("fusion")
        g.stop("recorder")
    records = read_jsonl(tmp_path / "bodies.jsonl")
    bodies = [r for r in records if "camera_ids" in r]
    first = bodies[0]["receive_ns"]
    in_ten_seconds = [b for b in bodies if b["receive_ns"] < first + 10 * S]
    assert len(in_ten_seconds) >= 40, f"{len(in_ten_seconds)} fused bodies in 10 s of a looped 2 s bag"
    output = _last_status(records, "output")
    assert int(output["time_jumps"]) >= 3 and "went back" in output["last_time_jump"], output
