"""TF and ROS4HRI outputs of the fusion node across real processes: /tf offered as tf2_msgs/msg/TFMessage
with body_<id> in the reference camera's frame, /humans/bodies/tracked, joint states, and a reference
camera that goes silent (its sets say so; the TF frame holds)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from muc_ros.geometry.hri import M, human_joint_names
from muc_ros.geometry.rotations import matrix_to_quaternion_np
from muc_ros.ros.probe import ProcessGroup, read_jsonl
from test_ros_graph import PY, fusion_config

# slow: test_netns_graph.py runs the same outputs in the default suite; this one adds the silent reference camera
pytestmark = [pytest.mark.graph, pytest.mark.slow]


def wait_until(condition, timeout_s: float, describe) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"not reached in {timeout_s} s:\n{describe()}"
        time.sleep(0.1)


def _cam1_only(folder) -> list:
    return [r for r in read_jsonl(folder / "bodies.jsonl") if r.get("camera_ids") == ["cam1"]]


def _counted_without_reference(folder) -> int:
    counts = [int(r["values"]["sets_without_reference"]) for r in read_jsonl(folder / "bodies.jsonl")
              if "sets_without_reference" in r.get("values", {})]
    return counts[-1] if counts else -1


def test_tf_and_hri_outputs_hold_the_reference_frame(tmp_path, ros_domain_env):
    config = fusion_config(tmp_path, view_topics=["cam0/view_estimate", "cam1/view_estimate"],
                           camera_ids=["cam0", "cam1"], reference_camera="cam0", min_views=1, **{"hri.enabled": True})
    with ProcessGroup(tmp_path) as g:
        g.start("fusion", [PY, "-m", "muc_ros.ros.fusion_node", "--ros-args", "--params-file", str(config)],
                ros_domain_env)
        g.start("hri", [PY, "-m", "muc_ros.ros.probe", "hri", "--log", str(tmp_path / "hri.jsonl")], ros_domain_env)
        g.start("recorder", [PY, "-m", "muc_ros.ros.probe", "record", "--log", str(tmp_path / "bodies.jsonl")],
                ros_domain_env)
        g.wait_for("fusion", "fusing 2 views", 90)
        g.wait_for("hri", "hri probe up", 60)
        g.wait_for("recorder", "recorder up", 60)
        # cam0 (the reference) stops after 3 s, cam1 goes on for 1 s more
        for cam, seconds in (("cam0", 3.0), ("cam1", 4.0)):
            g.start(cam, [PY, "-m", "muc_ros.ros.probe", "views", "--camera", cam, "--rate", "20", "--seconds",
                          str(seconds), "--log", str(tmp_path / f"{cam}.jsonl")], ros_domain_env)
        for cam in ("cam0", "cam1"):
            assert g.wait(cam, 60) == 0, g.output(cam)
        wait_until(lambda: _counted_without_reference(tmp_path) == len(_cam1_only(tmp_path)) > 0, 15,
                   lambda: g.output("fusion"))  # diagnostics after the last sets
        for name in ("hri", "recorder", "fusion"):
            assert g.stop(name) == 0, g.output(name)
    records = read_jsonl(tmp_path / "hri.jsonl")
    bodies = [r for r in read_jsonl(tmp_path / "bodies.jsonl") if "frame_id" in r]
    assert {"tf_types": ["tf2_msgs/msg/TFMessage"]} in records
    transforms = [r for r in records if "tf" in r]
    assert transforms, g.output("fusion")
    body_id = transforms[0]["tf"].removeprefix("body_")
    assert {r["tf"] for r in transforms} == {f"body_{body_id}"} and len(body_id) == 5
    assert {r["parent"] for r in transforms} == {"cam0_optical_frame"}, "TF stays in the reference camera's frame"
    # the probe's views: zero pose, 3 m ahead of the camera; body axes (x forward, z up) = M in that frame
    np.testing.assert_allclose(transforms[-1]["rotation_wxyz"], matrix_to_quaternion_np(M), atol=1e-6)
    assert 2.8 < transforms[-1]["translation"][2] < 3.2
    # sets after cam0 stopped: fused in cam1's frame, said so in the message, and counted
    later = _cam1_only(tmp_path)
    assert later and all(b["frame_id"] == "cam1_optical_frame" for b in later)
    with_reference = [b for b in bodies if "cam0" in b["camera_ids"]]
    assert len(transforms) == len(with_reference), "one transform per set that has the reference camera"
    assert _counted_without_reference(tmp_path) == len(later)
    tracked = [r["tracked"] for r in records if "tracked" in r]
    assert [body_id] in tracked
    joints = [r for r in records if "joint_states" in r]
    assert joints and {r["joint_states"] for r in joints} == {f"/humans/bodies/{body_id}/joint_states"}
    assert joints[-1]["names"] == human_joint_names(body_id)
    assert joints[-1]["position"][5] == pytest.approx(np.pi / 2, abs=1e-6)  # l_p_shoulder: SMPL-X's T-pose
