"""`muc-ros bag info|play|record` without a ROS graph: bags written by rosbags itself, unknown types,
and the errors play and record report before they join the graph."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from muc_ros.bag.info import describe_bag
from muc_ros.bag.io import BagError, BagReader, BagWriter
from muc_ros.cli.main import main

CUSTOM_DEF = "float64 value\nstring label\n"
CUSTOM_HASH = "RIHS01_" + "ab" * 32


def _rosbags_bag(path, plugin: StoragePlugin) -> None:
    """A bag as rosbags itself writes it (plain Jazzy types)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types["std_msgs/msg/String"]
    Imu = store.types["sensor_msgs/msg/Imu"]
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    Quaternion, Vector3 = store.types["geometry_msgs/msg/Quaternion"], store.types["geometry_msgs/msg/Vector3"]
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        chatter = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        imu = writer.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=store)
        for i in range(5):
            t = 1_000_000_000 + i * 100_000_000
            writer.write(chatter, t, store.serialize_cdr(String(data=f"hello {i}"), "std_msgs/msg/String"))
            msg = Imu(header=Header(stamp=Time(sec=1, nanosec=i), frame_id="imu"),
                      orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.zeros(9),
                      angular_velocity=Vector3(x=0.0, y=0.0, z=float(i)), angular_velocity_covariance=np.zeros(9),
                      linear_acceleration=Vector3(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=np.zeros(9))
            writer.write(imu, t, store.serialize_cdr(msg, "sensor_msgs/msg/Imu"))


@pytest.mark.parametrize("plugin", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_info_reads_bags_rosbags_wrote(tmp_path, plugin, capsys):
    _rosbags_bag(tmp_path / "rb", plugin)
    assert main(["bag", "info", str(tmp_path / "rb")]) == 0
    text = capsys.readouterr().out
    assert "Messages:          10" in text and "Duration:          0.400 s" in text
    assert "/chatter  std_msgs/msg/String" in text and "/imu      sensor_msgs/msg/Imu" in text
    assert f"Storage id:        {plugin.name.lower()}" in text
    with BagReader(tmp_path / "rb") as r:
        imu = [r.deserialize(m) for m in r.messages(["/imu"])]
    assert [m.angular_velocity.z for m in imu] == [0.0, 1.0, 2.0, 3.0, 4.0]


def _custom_bag(path) -> None:
    with BagWriter(path) as w:
        w.add_topic("/thing", "other_pkg/msg/Thing", msgdef=CUSTOM_DEF, rihs01=CUSTOM_HASH)
        w.write("/thing", 5, b"\x00\x01\x00\x00" + b"\x00" * 16)


def test_unknown_type_is_listed_and_named_when_decoding(tmp_path):
    _custom_bag(tmp_path / "c.mcap")
    assert any("/thing  other_pkg/msg/Thing        1 msgs" in line for line in describe_bag(tmp_path / "c.mcap"))
    with BagReader(tmp_path / "c.mcap") as r:
        message = next(r.messages())
        with pytest.raises(BagError, match="c.mcap: topic /thing: unknown message type 'other_pkg/msg/Thing'"):
            r.deserialize(message)


def test_play_refuses_unknown_topics_and_uninstalled_types(tmp_path, capsys):
    _custom_bag(tmp_path / "c.mcap")
    assert main(["bag", "play", str(tmp_path / "c.mcap"), "--topics", "/nope", "--quiet"]) == 1
    assert "no topic /nope in the bag (has /thing)" in capsys.readouterr().err
    assert main(["bag", "play", str(tmp_path / "c.mcap"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert f"{tmp_path / 'c.mcap'}: topic /thing: message type other_pkg/msg/Thing is not installed for rclpy" in err
    assert main(["bag", "play", str(tmp_path / "missing.mcap")]) == 1
    assert "missing.mcap: no such file or directory" in capsys.readouterr().err


def test_record_refuses_bad_output_and_needs_topics(tmp_path, capsys):
    (tmp_path / "taken").mkdir()
    assert main(["bag", "record", "-a", "-o", str(tmp_path / "taken")]) == 1
    assert "taken: exists already" in capsys.readouterr().err
    assert main(["bag", "record", "-o", str(tmp_path / "x")]) == 2
    assert "name the topics to record (--topics), a --regex, or -a/--all" in capsys.readouterr().err


def test_info_errors_name_the_file(tmp_path, capsys):
    (tmp_path / "cut.mcap").write_bytes(b"\x89MCAP0\r\n\x01\x02")
    assert main(["bag", "info", str(tmp_path / "cut.mcap")]) == 1
    err = capsys.readouterr().err
    assert "cut.mcap: damaged at byte 0" in err and "truncated" in err
    assert main(["bag", "info", str(tmp_path / "nothing")]) == 1
    assert "nothing: no such file or directory" in capsys.readouterr().err


@pytest.mark.parametrize("plugin", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_verify_accepts_bags_rosbags_wrote(tmp_path, plugin, capsys):
    """Another writer's files (rosbags' own MCAP writer, sqlite3) pass every check of `info --verify`."""
    _rosbags_bag(tmp_path / "rb", plugin)
    assert main(["bag", "info", "--verify", str(tmp_path / "rb")]) == 0
    assert "10 messages" in capsys.readouterr().out
