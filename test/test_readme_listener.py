"""The README's subscriber example, run as written, receives FusedBody messages played from a bag."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from muc_ros.bag import convert as C
from muc_ros.bag.io import BagWriter
from muc_ros.geometry.types import FusedBody, SmplxParams

pytestmark = pytest.mark.graph

README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
START_NS = 1_767_225_600 * 1_000_000_000


def _listener_source() -> str:
    section = README.split("### 3. Subscribe", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def _body(i: int) -> FusedBody:
    params = SmplxParams(body_pose=np.arange(63, dtype=np.float32) / 100,
                         betas=np.linspace(0.5, 1.4, 10, dtype=np.float32))
    return FusedBody(stamp_ns=START_NS + i * 33_333_333, frame_id="cam0_optical_frame", params=params,
                     reference_camera_id="cam0", camera_ids=["cam0", "cam1", "cam2"],
                     view_stamps_ns=[START_NS + i * 33_333_333] * 3, joint_weights=np.full((3, 52), 1 / 3, np.float32),
                     betas_weights=np.full((3, 10), 1 / 3, np.float32),
                     expression_weights=np.full((3, 10), 1 / 3, np.float32), fusion_mode="jrn+srn")


def test_readme_listener_logs_the_played_bodies(tmp_path, ros_domain_env):
    script = tmp_path / "body_listener.py"
    script.write_text(_listener_source())
    bag = tmp_path / "bodies.mcap"
    with BagWriter(bag) as writer:
        writer.add_topic("/fused_body", "muc_msgs/msg/FusedBody")
        for i in range(5):
            writer.write_msg("/fused_body", START_NS + i * 33_333_333, C.fused_to_msg(_body(i)))
    listener = subprocess.Popen([sys.executable, str(script)], env=ros_domain_env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    try:
        play = subprocess.run([sys.executable, "-m", "muc_ros.cli.main", "bag", "play", str(bag), "--quiet",
                               "--wait-for-subscribers", "30", "--delay", "0.5"],
                              env=ros_domain_env, capture_output=True, text=True, timeout=60)
        assert play.returncode == 0, play.stdout + play.stderr
        time.sleep(1.0)
    finally:
        listener.kill()
        log, _ = listener.communicate(timeout=10)
    pose, betas = _body(0).params.body_pose.reshape(21, 3), _body(0).params.betas
    line = f"3 views, left knee {pose[3]}, betas {betas[:3]}"
    assert log.count(line) == 5, log
