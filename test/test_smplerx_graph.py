"""The encoder node process runs the SMPLer-X backend on a checkpoint file (random s32 weights in
the official layout) and publishes ViewEstimates over real DDS; without a checkpoint it refuses."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from conftest import REPO_ROOT
from muc_ros.encoder.smplerx import build_model, save_checkpoint

PROCS = REPO_ROOT / "test" / "procs"

pytestmark = pytest.mark.graph


def encoder_node(env: dict, *params: str) -> list:
    args = [sys.executable, "-m", "muc_ros.ros.encoder_node", "--ros-args", "-r", "__ns:=/cam0",
            "-p", "camera_id:=cam0", "-p", "backend:=smplerx"]
    for p in params:
        args += ["-p", p]
    return args


def test_encoder_node_publishes_with_a_smplerx_checkpoint(ros_domain_env, tmp_path):
    torch.manual_seed(0)
    ckpt = tmp_path / "smpler_x_s32.pth.tar"
    save_checkpoint(build_model("s32"), str(ckpt))
    env = dict(ros_domain_env, OMP_NUM_THREADS="1")
    node = subprocess.Popen(encoder_node(env, f"checkpoint:={ckpt}"), env=env, cwd=str(REPO_ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        probe = subprocess.run([sys.executable, str(PROCS / "smplerx_probe.py"), "40",
                                "--ros-args", "-r", "__ns:=/cam0"], env=env,
                               capture_output=True, text=True, timeout=70, cwd=str(REPO_ROOT))
    finally:
        node.kill()
        node_log = node.communicate(timeout=10)[0]
    assert probe.returncode == 0, f"no ViewEstimate from the encoder node:\n{probe.stdout}\n{probe.stderr}\n{node_log}"
    assert ("camera_id=cam0 frame=cam0_optical" in probe.stdout and "tokens=[31, 384]" in probe.stdout
            and "hand_tokens=[40, 512] encoder=smplerx_s32 size=320x240" in probe.stdout), probe.stdout


def test_encoder_node_refuses_without_a_checkpoint(ros_domain_env):
    result = subprocess.run(encoder_node(ros_domain_env), env=ros_domain_env, capture_output=True, text=True,
                            timeout=60, cwd=str(REPO_ROOT))
    assert result.returncode == 2, result.stdout + result.stderr
    assert "needs an official checkpoint" in result.stderr and "smpler_x_" in result.stderr
