"""Live == offline: `bag play` into a real fusion_node process with `bag record` of its output gives the
same fused sets and parameters (within 1e-5) as `muc-ros replay` of the same bag."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from compare import FUSED_ATOL

from muc_ros.bag import convert as C
from muc_ros.bag.io import BagReader
from muc_ros.core.replay import replay_bag
from muc_ros.ros.probe import ProcessGroup
from muc_ros.sim.sim_bag import write_sim_bag

pytestmark = pytest.mark.graph

CAMERAS = ("cam0", "cam1", "cam2")


@pytest.fixture
def params(tmp_path) -> dict:
    """The same parameters for the live node and the replay: JRN + SRN with a seeded checkpoint.

    max_wait is generous so that a slow machine does not turn a late view into a partial set live
    but not offline; the deep queues, without load shedding, keep views that arrive while the node is busy.
    """
    import torch

    from muc_ros.fusion.model import ModelConfig, MucFusion, save_checkpoint

    torch.manual_seed(0)
    checkpoint = tmp_path / "fusion.pt"
    save_checkpoint(str(checkpoint), MucFusion(ModelConfig()), {"note": "equivalence test"}, "done", 0)
    # float32 networks: bf16 (network_precision auto, on CPUs with AMX) rounds per batch, and replay
    # batches sets where the node fuses them one at a time
    return {"fusion_mode": "jrn+srn", "fusion_checkpoint": str(checkpoint), "max_wait": 1.0, "qos.depth": 100,
            "max_queue_delay": 30.0, "fusion_queue": 100, "view_topics": [f"{c}/view_estimate" for c in CAMERAS],
            "network_precision": "float32"}


def _ros_args(params: dict) -> list:
    args = ["--ros-args"]
    for name, value in params.items():
        text = "[" + ", ".join(value) + "]" if isinstance(value, list) else str(value)
        args += ["-p", f"{name}:={text}"]
    return args


def _bodies(path):
    with BagReader(path) as r:
        return [C.fused_from_msg(r.deserialize(m)) for m in r.messages(["/fused_body"])]


def test_bag_play_into_live_node_equals_offline_replay(tmp_path, ros_domain_env, params):
    bag = tmp_path / "sim.mcap"
    write_sim_bag(bag, num_cameras=len(CAMERAS), seconds=1.0, fps=10, seed=4, images=False)
    offline = _bodies(replay_bag(bag, tmp_path / "offline.mcap", params=params).output)
    assert len(offline) == 10

    with ProcessGroup(tmp_path) as g:
        g.start("node", [sys.executable, "-m", "muc_ros.ros.fusion_node"] + _ros_args(params), ros_domain_env)
        g.start("recorder", [sys.executable, "-m", "muc_ros.cli.main", "bag", "record", "/fused_body", "-o",
                             str(tmp_path / "live"), "--max-messages", str(len(offline))], ros_domain_env)
        # the recorder subscribes once it has seen the node's publisher: only then may the views flow
        g.wait_for("recorder", "recording /fused_body", 90)
        player = subprocess.run([sys.executable, "-m", "muc_ros.cli.main", "bag", "play", str(bag), "--quiet",
                                 "--topics", *[f"/{c}/view_estimate" for c in CAMERAS],
                                 "--wait-for-subscribers", "60", "--delay", "1"],
                                env=ros_domain_env, capture_output=True, text=True, timeout=120)
        assert player.returncode == 0, player.stdout + player.stderr
        try:
            g.procs["recorder"].wait(timeout=30)  # it stops by itself after len(offline) messages
        except subprocess.TimeoutExpired:
            pass
        logs = {name: g.output(name) for name in ("recorder", "node")}
        assert g.stop("recorder") == 0, logs
        g.stop("node")
    live = _bodies(tmp_path / "live")
    assert [b.stamp_ns for b in live] == [b.stamp_ns for b in offline], logs
    for a, b in zip(live, offline):
        assert a.camera_ids == b.camera_ids and a.view_stamps_ns == b.view_stamps_ns
        assert a.reference_camera_id == b.reference_camera_id and a.frame_id == b.frame_id
        for name in C.SMPLX_FIELDS:
            np.testing.assert_allclose(getattr(a.params, name), getattr(b.params, name), atol=FUSED_ATOL, err_msg=name)
        np.testing.assert_allclose(a.joint_weights, b.joint_weights, atol=FUSED_ATOL)
        np.testing.assert_allclose(a.betas_weights, b.betas_weights, atol=FUSED_ATOL)
        assert a.fusion_mode == b.fusion_mode == "jrn+srn"
