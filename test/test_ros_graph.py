"""The nodes across real OS processes on loopback DDS: 4 simulated cameras -> fusion node -> recorder.

Each test has a ROS domain of its own (conftest.ros_domain_env) and kills every process it started.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List

import pytest
import yaml

from muc_ros.core.fusion_core import FusionSettings
from muc_ros.core.params import FUSION_PARAMS, validate_fusion
from muc_ros.ros.probe import ProcessGroup, read_jsonl
from muc_ros.sync import ApproximateTimeSynchronizer

pytestmark = pytest.mark.graph

CAMS = ["cam0", "cam1", "cam2", "cam3"]
FUSION = {
    "view_topics": [f"{c}/view_estimate" for c in CAMS], "min_views": 2, "slop": 0.02, "max_wait": 0.1,
    "min_period": 0.02, "fusion_mode": "average", "mesh_rate": 0.0, "marker_rate": 0.0, "diagnostics_period": 0.5,
    # deep queues, no load shedding: a process stalled for a moment on this 2-core machine must not lose views
    "qos.depth": 100, "queue_size": 100, "max_queue_delay": 30.0, "fusion_queue": 100,
}
PY = sys.executable


def fusion_config(tmp: Path, tag: str = "", **overrides) -> Path:
    path = tmp / f"fusion{tag}.yaml"
    path.write_text(yaml.safe_dump({"/fusion_node": {"ros__parameters": {**FUSION, **overrides}}}))
    return path


def start_fusion_and_recorder(g: ProcessGroup, env: dict, tag: str = "", **overrides) -> None:
    g.start(f"fusion{tag}", [PY, "-m", "muc_ros.ros.fusion_node", "--ros-args", "--params-file",
                             str(fusion_config(g.folder, tag, **overrides))], env)
    g.start(f"recorder{tag}", [PY, "-m", "muc_ros.ros.probe", "record", "--log", str(g.folder / f"bodies{tag}.jsonl")],
            env)


def start_cameras(g: ProcessGroup, env: dict, seconds: float, extra=lambda cam: []) -> float:
    """Start the 4 camera probes (extra(cam): more probe arguments), wait until each sees the fusion node,
    then start them together."""
    go = g.folder / "go"
    for i, cam in enumerate(CAMS):
        g.start(cam, [PY, "-m", "muc_ros.ros.probe", "views", "--camera", cam, "--seconds", str(seconds),
                      "--jitter-ms", "3", "--seed", str(i), "--start-file", str(go),
                      "--log", str(g.folder / f"{cam}.jsonl"), *extra(cam)], env)
    for cam in CAMS:
        g.wait_for(cam, f"{cam} ready", 60)
    start_at = time.time() + 0.5
    (g.folder / "go.tmp").write_text(repr(start_at))
    (g.folder / "go.tmp").rename(go)
    return start_at


def offline_sets(tmp: Path, **overrides) -> List[Dict[str, int]]:
    """What the synchroniser makes of the published stamps, fed in publish order on the publish clock."""
    settings = FusionSettings.from_params(validate_fusion({**{s.name: s.default for s in FUSION_PARAMS}, **FUSION,
                                                           **overrides}))
    sets = []
    sync = ApproximateTimeSynchronizer(
        CAMS, settings.slop_ns, settings.queue_size, settings.min_views, settings.max_wait_ns,
        lambda s: sets.append(dict(s.stamps_ns)), inter_message_lower_bound_ns=settings.min_period_ns)
    events = sorted((r["publish_ns"], cam, r["stamp_ns"]) for cam in CAMS for r in read_jsonl(tmp / f"{cam}.jsonl"))
    for publish_ns, cam, stamp in events:
        sync.add(cam, stamp, None, publish_ns)
    sync.tick(events[-1][0] + 10**9)
    return sets


def received_sets(bodies: List[dict]) -> List[Dict[str, int]]:
    return [dict(zip(b["camera_ids"], b["view_stamps_ns"])) for b in bodies if "camera_ids" in b]


def test_four_cameras_fused_as_the_synchroniser_says_and_other_domain_gets_nothing(tmp_path, ros_domain_env,
                                                                                   other_ros_domain_env):
    other_env = other_ros_domain_env
    # max_wait far beyond any stall of a process on this 2-core machine: a stalled fusion node would
    # otherwise fuse the views it has taken so far as a partial set, which depends on timing, not stamps
    with ProcessGroup(tmp_path) as g:
        start_fusion_and_recorder(g, ros_domain_env, max_wait=5.0)
        start_fusion_and_recorder(g, other_env, tag="_other")
        g.wait_for("fusion", "fusing 4 views", 60)
        g.wait_for("fusion_other", "fusing 4 views", 60)
        g.wait_for("recorder", "recorder up", 30)
        start_cameras(g, ros_domain_env, seconds=5.5)
        for cam in CAMS:
            assert g.wait(cam, 40) == 0, g.output(cam)
        time.sleep(1.0)
        assert g.stop("fusion") == 0, g.output("fusion")
        assert g.stop("fusion_other") == 0
        g.stop("recorder")
        g.stop("recorder_other")
    expected = offline_sets(tmp_path, max_wait=5.0)
    bodies = [b for b in read_jsonl(tmp_path / "bodies.jsonl") if "camera_ids" in b]
    assert len(expected) == int(5.5 * 30)
    assert all(len(s) == 4 for s in expected)
    # every set the synchroniser makes of the published stamps, in the same order, none lost or altered
    assert received_sets(bodies) == expected
    assert all(b["stamp_ns"] == b["view_stamps_ns"][b["camera_ids"].index("cam0")] for b in bodies)
    assert all(b["frame_id"] == "cam0_optical_frame" for b in bodies)
    assert received_sets(read_jsonl(tmp_path / "bodies_other.jsonl")) == []


def test_camera_killed_half_way_fusion_goes_on_with_three_views(tmp_path, ros_domain_env):
    with ProcessGroup(tmp_path) as g:
        start_fusion_and_recorder(g, ros_domain_env)
        g.wait_for("fusion", "fusing 4 views", 60)
        g.wait_for("recorder", "recorder up", 30)
        start_at = start_cameras(g, ros_domain_env, seconds=6.0)
        time.sleep(max(0.0, start_at + 3.0 - time.time()))
        g.procs["cam3"].kill()
        for cam in CAMS[:3]:
            assert g.wait(cam, 40) == 0, g.output(cam)
        time.sleep(1.0)
        assert g.stop("fusion") == 0, g.output("fusion")
        g.stop("recorder")
    records = read_jsonl(tmp_path / "bodies.jsonl")
    sets = received_sets(records)
    # the kill may land between cam3's last publish and its log line: that view can still be fused
    logged = [r["stamp_ns"] for r in read_jsonl(tmp_path / "cam3.jsonl")]
    last_cam3 = max(logged + [s["cam3"] for s in sets if "cam3" in s])
    before = [s for s in sets if max(s.values()) <= last_cam3]
    after = [s for s in sets if min(s.values()) > last_cam3 + 20_000_000]
    frames_after = sum(r["stamp_ns"] > last_cam3 + 20_000_000 for r in read_jsonl(tmp_path / "cam1.jsonl"))
    # a loaded machine may stall a camera for a moment (a partial set then); most sets are full
    assert len(before) >= 45 and sum(len(s) == 4 for s in before) >= 0.8 * len(before)
    assert frames_after >= 60 and len(after) >= 0.8 * frames_after
    assert all("cam3" not in s and len(s) >= 2 for s in after)
    assert sum(len(s) == 3 for s in after) >= 0.8 * len(after)
    for cam in CAMS:  # no view used twice
        used = [s[cam] for s in sets if cam in s]
        assert len(used) == len(set(used))
    diagnostics = [r for r in records if r.get("diagnostics") == "/fusion_node: output"]
    assert int(diagnostics[-1]["values"]["partial_sets"]) == sum(len(s) < 4 for s in sets)
    inputs = [r for r in records if r.get("diagnostics") == "/fusion_node: inputs"]
    assert inputs[-1]["level"] == 1 and "cam3/view_estimate" in inputs[-1]["message"]


def test_encoder_node_pairs_images_with_ground_truth_and_survives_bad_input(tmp_path, ros_domain_env):
    frames = 10
    source = Path(__file__).parent / "procs" / "ros_image_source.py"
    with ProcessGroup(tmp_path) as g:
        g.start("encoder", [PY, "-m", "muc_ros.ros.encoder_node", "--ros-args", "-r", "__ns:=/cam0",
                            "-p", "camera_id:=cam0", "-p", "backend:=simulated"], ros_domain_env)
        g.wait_for("encoder", "encoder 'simulated'", 60)
        g.start("source", [PY, str(source), str(tmp_path / "views.jsonl"), str(frames)], ros_domain_env)
        assert g.wait("source", 60) == 0, g.output("source")
        assert g.procs["encoder"].poll() is None, g.output("encoder")
        assert g.stop("encoder") == 0, g.output("encoder")
    views = read_jsonl(tmp_path / "views.jsonl")
    start = 1_767_225_600 * 1_000_000_000
    assert [v["stamp_ns"] for v in views] == [start + k * 100_000_000 for k in range(1, frames + 1)]
    assert all(v["frame_id"] == "cam0_optical_frame" and v["camera_id"] == "cam0" for v in views)
    log = g.output("encoder")
    assert "32FC1" in log and "NaN" in log  # the bad messages were reported, and the node kept going
    assert "no CameraInfo on '/cam0/camera_info'" in log  # said once, then the assumed field of view
    assert "do not decode as a sensor_msgs/msg/Image" in log and "sequence size exceeds" not in log


def test_bringup_starts_every_node_and_stops_cleanly_on_sigterm(tmp_path, ros_domain_env):
    config = tmp_path / "muc.yaml"
    text = (Path(__file__).resolve().parents[1] / "muc_ros" / "config" / "muc.yaml").read_text()
    config.write_text(text.replace("fusion_mode: jrn+srn ", "fusion_mode: average "))
    with ProcessGroup(tmp_path) as g:
        # --ros-args go to every node; __ns puts the rig under /robot1, the file's entries rewritten to match
        proc = g.start("run", [PY, "-m", "muc_ros.cli.main", "run", "--config", str(config), "--ros-args", "-r",
                               "__ns:=/robot1", "-p", "use_sim_time:=false"], ros_domain_env)
        g.wait_for("run", "fusing 4 views", 90)
        assert "encoder_node in /robot1/cam0" in g.output("run") and "fusion_node in /robot1 " in g.output("run")
        for cam in CAMS:  # each camera_id comes from its own /robot1/camN/encoder_node entry
            assert f"camera '{cam}': encoder 'simulated'" in g.output("run")
        proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(30)
        except subprocess.TimeoutExpired:
            pytest.fail(f"muc-ros run still running 30 s after SIGTERM:\n{g.output('run')}")
        assert code == 0, g.output("run")
