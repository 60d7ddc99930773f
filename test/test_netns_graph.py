"""Encoders on one host, fusion on another: two network namespaces joined by a veth pair this test
makes (addresses from TEST-NET-1, 192.0.2.0/24, only inside them), DDS over UDP between them.

Host "cameras": `muc-ros bag play` of a simulated recording (images + ground truth) and
`muc-ros run --only encoder_node` (two encoder nodes). Host "fusion": `muc-ros run --only fusion_node`
with the ROS4HRI outputs on, a fused-body recorder and a TF / HRI probe. Shared memory is off
(FASTDDS_BUILTIN_TRANSPORTS=UDPv4), so every view crosses the veth; its byte counter shows it.
Needs root for `ip netns`; skips, saying why, where that is not permitted.
"""

from __future__ import annotations

import os
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, List

import pytest
import yaml

from muc_ros.cli.main import main as muc_ros
from muc_ros.ros.probe import ProcessGroup, read_jsonl
from test_ros_graph import FUSION, PY

pytestmark = pytest.mark.graph

CAMS = ["cam0", "cam1"]
SUBNET = "192.0.2.{}/24"  # TEST-NET-1 (RFC 5737): never routed anywhere


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


def _netns_refusal() -> str:
    """'' when this process may make network namespaces, else why not."""
    if os.geteuid() != 0:
        return "ip netns needs root"
    probe = f"muc_probe_{os.getpid()}"
    made = _ip("netns", "add", probe)
    if made.returncode != 0:
        return f"ip netns add is not permitted here: {made.stderr.strip() or made.returncode}"
    _ip("netns", "del", probe)
    return ""


@contextmanager
def two_hosts() -> Iterator[List[str]]:
    """Namespaces [cameras, fusion] joined by a veth pair, 192.0.2.1 and .2, multicast routed on it
    (Fast DDS discovers over multicast); both removed (with the veth) whatever happens."""
    tag = os.getpid() % 100000
    names = [f"muc_cam_{tag}", f"muc_fus_{tag}"]
    links = [f"mucc{tag}", f"mucf{tag}"]
    try:
        steps = [["netns", "add", names[0]], ["netns", "add", names[1]],
                 ["link", "add", links[0], "type", "veth", "peer", "name", links[1]]]
        for k in (0, 1):
            steps += [["link", "set", links[k], "netns", names[k]],
                      ["-n", names[k], "addr", "add", SUBNET.format(k + 1), "dev", links[k]],
                      ["-n", names[k], "link", "set", "lo", "up"], ["-n", names[k], "link", "set", links[k], "up"],
                      ["-n", names[k], "route", "add", "224.0.0.0/4", "dev", links[k]]]
        for step in steps:
            done = _ip(*step)
            assert done.returncode == 0, f"ip {' '.join(step)}: {done.stderr}"
        yield names
    finally:
        for name in names:
            _ip("netns", "del", name)


def _rx_bytes(namespace: str) -> int:
    link = _ip("-n", namespace, "-j", "-s", "link", "show", "type", "veth")
    return sum(entry["stats64"]["rx"]["bytes"] for entry in yaml.safe_load(link.stdout))


def _rig_config(folder: Path) -> Path:
    params = {**FUSION, "view_topics": [f"{c}/view_estimate" for c in CAMS], "camera_ids": CAMS,
              "reference_camera": "cam0", "min_views": 1, "hri.enabled": True}
    rig = {f"/{c}/encoder_node": {"ros__parameters": {"camera_id": c, "backend": "simulated"}} for c in CAMS}
    rig["/fusion_node"] = {"ros__parameters": params}
    path = folder / "rig.yaml"
    path.write_text(yaml.safe_dump(rig))
    return path


def _wait_until(condition, timeout_s: float, describe) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"not reached in {timeout_s} s:\n{describe()}"
        time.sleep(0.2)


def test_encoders_in_one_namespace_fusion_in_another(tmp_path, ros_domain_env):
    refusal = _netns_refusal()
    if refusal:
        pytest.skip(refusal)
    assert muc_ros(["sim", "--cameras", "2", "--seconds", "2", "--fps", "10", "--image-size", "64x48",
                    "--out", str(tmp_path / "rec"), "--quiet"]) == 0
    config = _rig_config(tmp_path)
    env = {**ros_domain_env, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}  # another host: not localhost only
    run = [PY, "-m", "muc_ros.cli.main", "run", "--config", str(config), "--only"]
    bodies = tmp_path / "bodies.jsonl"
    with two_hosts() as (cameras, fusion), ProcessGroup(tmp_path) as g:
        def on(host: str, name: str, cmd: List[str]) -> None:
            g.start(name, ["ip", "netns", "exec", host, *cmd], env)

        on(fusion, "fusion", [*run, "fusion_node"])
        on(fusion, "recorder", [PY, "-m", "muc_ros.ros.probe", "record", "--log", str(bodies)])
        on(fusion, "hri", [PY, "-m", "muc_ros.ros.probe", "hri", "--log", str(tmp_path / "hri.jsonl")])
        on(cameras, "encoders", [*run, "encoder_node"])
        for name, text in (("fusion", "fusing 2 views"), ("recorder", "recorder up"), ("hri", "hri probe up"),
                           ("encoders", "camera 'cam1': encoder 'simulated'")):
            g.wait_for(name, text, 120)
        rx_before = _rx_bytes(fusion)
        on(cameras, "player", [PY, "-m", "muc_ros.cli.main", "bag", "play", str(tmp_path / "rec"), "--loop", "--quiet",
                               "--topics", "/cam0/image", "/cam1/image", "/ground_truth", "--wait-for-subscribers", "30"])
        # discovery across the link takes a moment: loop the 2 s recording until bodies come through
        _wait_until(lambda: sum("camera_ids" in r for r in read_jsonl(bodies)) >= 15, 90,
                    lambda: g.output("fusion") + g.output("encoders") + g.output("player"))
        for name in ("player", "encoders", "hri", "recorder", "fusion"):
            assert g.stop(name) in (0, -2), g.output(name)
        crossed = _rx_bytes(fusion) - rx_before
    fused = [r for r in read_jsonl(bodies) if "camera_ids" in r]
    assert any(sorted(r["camera_ids"]) == CAMS for r in fused), "sets with both hosts' cameras"
    assert crossed > 100_000, f"only {crossed} bytes came over the veth"
    records = read_jsonl(tmp_path / "hri.jsonl")
    assert {"tf_types": ["tf2_msgs/msg/TFMessage"]} in records
    transforms = [r for r in records if "tf" in r]
    assert transforms and {r["parent"] for r in transforms} == {"cam0_optical_frame"}
    assert any(r.get("tracked") == [transforms[0]["tf"].removeprefix("body_")] for r in records)
    assert any("joint_states" in r for r in records)
