"""ros2 bag flags across real processes: play --clock HZ with the clock QoS and --remap into record with
a regex, an exclusion and -d splitting."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from muc_ros.bag import convert as C
from muc_ros.bag.io import BagReader
from muc_ros.bag.typestore import muc_typestore
from test_bag_graph import START_NS, _input_bag, _record_and_play

pytestmark = pytest.mark.graph


def test_play_clock_at_a_rate_and_remap_into_a_split_filtered_recording(tmp_path, ros_domain_env):
    _input_bag(tmp_path / "in.mcap")  # 20 frames at 20 Hz on /cam0 and /cam1/view_estimate: 0.95 s
    out = tmp_path / "rec"
    _record_and_play(ros_domain_env, tmp_path / "in.mcap", out,
                     ["--clock", "100", "--remap", "/cam0/view_estimate:=/renamed", "--ros-args", "-r",
                      "__node:=renamed_player"], timeout_s=60, record_args=["-e", "^/(clock|renamed)", "-x", "cam1",
                                                                            "-d", "0.4", "--quiet"])
    with BagReader(out) as reader:
        topics = {t.name: t for t in reader.topics}
        recorded = {}
        for m in reader.messages():
            recorded.setdefault(m.topic, []).append(m)
    # -e takes /clock and /renamed; /cam1/... matches neither; the player's /rosout etc. are not taken
    assert set(topics) == {"/clock", "/renamed"}
    assert len(recorded["/renamed"]) == 20
    store = muc_typestore()
    betas = [C.view_from_msg(store.deserialize_cdr(m.data, m.msgtype)).params.betas[0] for m in recorded["/renamed"]]
    assert betas == [float(i) for i in range(20)]
    clock = np.array([C.stamp_to_ns(store.deserialize_cdr(m.data, m.msgtype).clock) for m in recorded["/clock"]])
    assert len(clock) >= 30, f"{len(clock)} /clock messages in ~1 s at 100 Hz"
    assert np.all(np.diff(clock) >= 0) and clock[0] >= START_NS and clock[-1] <= START_NS + 2_000_000_000
    steps = np.diff(clock[clock > START_NS]) / 1e6
    assert np.median(steps) < 25, f"/clock advances {np.median(steps)} ms of bag time a tick, expected ~10"
    qos = topics["/clock"].qos[0]
    assert qos.reliability.name == "BEST_EFFORT"  # rclcpp::ClockQoS (discovery does not carry the depth)
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert len(info["relative_file_paths"]) >= 2, info["relative_file_paths"]
    assert sum(f["message_count"] for f in info["files"]) == info["message_count"] == len(clock) + 20
