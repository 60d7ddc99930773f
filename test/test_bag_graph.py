"""`muc-ros bag play` into `muc-ros bag record` across real processes: bytes, timing, QoS, filters."""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml

from muc_ros.bag import convert as C
from muc_ros.bag.io import BagReader, BagWriter, make_qos
from muc_ros.bag.typestore import muc_typestore
from muc_ros.geometry.types import SmplxParams, ViewEstimate

pytestmark = pytest.mark.graph

CLI = [sys.executable, "-m", "muc_ros.cli.main", "bag"]
PERIOD_NS = 50_000_000
START_NS = 1_767_225_600 * 1_000_000_000


def _view(camera: str, i: int) -> ViewEstimate:
    params = SmplxParams(betas=np.full(10, i, np.float32))
    return ViewEstimate(stamp_ns=START_NS + i * PERIOD_NS, camera_id=camera, frame_id=f"{camera}_optical_frame",
                        params=params, task_tokens=np.full((2, 3), i, np.float32))


def _input_bag(path) -> None:
    with BagWriter(path) as w:
        w.add_topic("/cam0/view_estimate", "muc_msgs/msg/ViewEstimate")
        w.add_topic("/cam1/view_estimate", "muc_msgs/msg/ViewEstimate", qos=[make_qos(reliable=False)])
        for i in range(20):
            for cam in ("cam0", "cam1"):
                v = _view(cam, i)
                w.write_msg(f"/{cam}/view_estimate", v.stamp_ns, C.view_to_msg(v))


def _record_and_play(env, bag, out, play_args, timeout_s=40, record_args=("-a", "--quiet")):
    recorder = subprocess.Popen(CLI + ["record", *record_args, "-o", str(out)], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        player = subprocess.run(CLI + ["play", str(bag), "--quiet", "--wait-for-subscribers", "15"] + play_args,
                                env=env, capture_output=True, text=True, timeout=timeout_s)
        assert player.returncode == 0, player.stdout + player.stderr
        recorder.send_signal(signal.SIGINT)
        log, _ = recorder.communicate(timeout=20)
        assert recorder.returncode == 0, log
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait(timeout=10)


def _by_topic(path):
    with BagReader(path) as r:
        out = {}
        for m in r.messages():
            out.setdefault(m.topic, []).append(m)
        return out, {t.name: t for t in r.topics}


def test_play_into_record_keeps_bytes_timing_and_qos(tmp_path, ros_domain_env):
    _input_bag(tmp_path / "in.mcap")
    _record_and_play(ros_domain_env, tmp_path / "in.mcap", tmp_path / "rec", ["--clock-topics-all"])
    played, _ = _by_topic(tmp_path / "in.mcap")
    recorded, topics = _by_topic(tmp_path / "rec")
    assert set(recorded) == {"/cam0/view_estimate", "/cam1/view_estimate", "/clock"}
    store = muc_typestore()
    clock = [C.stamp_to_ns(store.deserialize_cdr(m.data, m.msgtype).clock) for m in recorded.pop("/clock")]
    assert clock == sorted(m.log_time_ns for msgs in played.values() for m in msgs), "/clock = bag time of each message"
    for topic, messages in played.items():
        assert len(recorded[topic]) == len(messages), topic
        for sent, got in zip(messages, recorded[topic]):
            # DDS pads the serialized payload to a multiple of 4 bytes; the message bytes are unchanged
            assert got.data[:len(sent.data)] == sent.data and got.data[len(sent.data):] == b"\0" * (-len(sent.data) % 4)
    gaps = np.diff([m.log_time_ns for m in recorded["/cam0/view_estimate"]]) / 1e6
    assert abs(np.median(gaps) - 50.0) < 5.0, f"recorded gaps {gaps} ms, expected ~50 ms"
    assert topics["/cam1/view_estimate"].qos[0].reliability.name == "BEST_EFFORT"
    assert topics["/cam0/view_estimate"].qos[0].reliability.name == "RELIABLE"
    meta = yaml.safe_load((tmp_path / "rec" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    names = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in meta["topics_with_message_count"]}
    assert names["/cam1/view_estimate"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert names["/cam0/view_estimate"]["type_description_hash"].startswith("RIHS01_")


def test_play_topic_filter_window_and_rate(tmp_path, ros_domain_env):
    _input_bag(tmp_path / "in.mcap")
    _record_and_play(ros_domain_env, tmp_path / "in.mcap", tmp_path / "rec.mcap",
                     ["--topics", "/cam0/view_estimate", "--start", "0.2", "--duration", "0.5", "--rate", "2"])
    recorded, _ = _by_topic(tmp_path / "rec.mcap")
    assert list(recorded) == ["/cam0/view_estimate"]
    store = muc_typestore()
    betas = [C.view_from_msg(store.deserialize_cdr(m.data, m.msgtype)).params.betas[0]
             for m in recorded["/cam0/view_estimate"]]
    assert betas == [float(i) for i in range(4, 14)], "expected frames 4..13 (0.2 s to 0.7 s at 20 Hz)"
    gaps = np.diff([m.log_time_ns for m in recorded["/cam0/view_estimate"]]) / 1e6
    assert abs(np.median(gaps) - 25.0) < 5.0, f"recorded gaps {gaps} ms, expected ~25 ms at rate 2"
