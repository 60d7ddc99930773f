"""A ViewEstimate published by one OS process arrives in another over real DDS on loopback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import REPO_ROOT

PROCS = REPO_ROOT / "test" / "procs"

pytestmark = pytest.mark.graph


def _exchange(talker_env: dict, listener_env: dict, timeout_s: float) -> subprocess.CompletedProcess:
    talker = subprocess.Popen([sys.executable, str(PROCS / "view_talker.py")], env=talker_env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        return subprocess.run([sys.executable, str(PROCS / "view_listener.py"), str(timeout_s)], env=listener_env,
                              capture_output=True, text=True, timeout=timeout_s + 20)
    finally:
        talker.kill()
        talker.wait(timeout=10)


def test_view_estimate_crosses_processes(ros_domain_env):
    result = _exchange(ros_domain_env, ros_domain_env, timeout_s=15.0)
    assert result.returncode == 0, (
        f"listener in ROS_DOMAIN_ID={ros_domain_env['ROS_DOMAIN_ID']} got no ViewEstimate from the talker "
        f"process within 15 s (DDS discovery on loopback failed?):\n{result.stdout}\n{result.stderr}"
    )
    assert "camera_id=cam0 stamp=42 tokens=[2, 3] betas0=0.50 encoder=talker" in result.stdout


def test_other_domain_receives_nothing(ros_domain_env, other_ros_domain_env):
    result = _exchange(ros_domain_env, other_ros_domain_env, timeout_s=3.0)
    assert result.returncode == 3, f"a listener in another ROS domain received a message:\n{result.stdout}"
