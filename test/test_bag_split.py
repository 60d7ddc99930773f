"""Split bags (`muc-ros bag record -d / -b`): several MCAP files in one rosbag2 directory, as rosbag2 writes them."""

from __future__ import annotations

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from muc_ros.bag.io import MIN_SPLIT_BYTES, BagError, BagReader, BagWriter

NS = 1_000_000_000
T0 = 1_767_225_600 * NS
TOPIC, TYPE = "/chatter", "std_msgs/msg/String"


def _string_cdr(text: str) -> bytes:
    data = text.encode() + b"\0"
    return b"\x00\x01\x00\x00" + len(data).to_bytes(4, "little") + data


def _write(path, times_ns, payload: str = "hi", **split) -> BagWriter:
    with BagWriter(path, **split) as writer:
        writer.add_topic(TOPIC, TYPE)
        writer.add_topic("/other", TYPE)
        for k, t in enumerate(times_ns):
            writer.write(TOPIC, t, _string_cdr(f"{payload}{k}"))
    return writer


def test_duration_split_follows_rosbag2s_rule_and_one_metadata_lists_the_files(tmp_path):
    bag = tmp_path / "run"
    _write(bag, [T0 + k * NS // 10 for k in range(30)], max_file_duration_ns=NS)  # 3 s at 10 Hz, 1 s files
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == ["run_0.mcap", "run_1.mcap", "run_2.mcap"]
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run_0.mcap", "run_1.mcap", "run_2.mcap"]
    # a file ends once a message lies more than 1 s after the file's first one (SequentialWriter)
    assert [f["message_count"] for f in info["files"]] == [11, 11, 8]
    assert [f["starting_time"]["nanoseconds_since_epoch"] for f in info["files"]] == [T0, T0 + 11 * NS // 10,
                                                                                      T0 + 22 * NS // 10]
    assert info["files"][0]["duration"]["nanoseconds"] == NS
    assert info["message_count"] == 30 and info["duration"]["nanoseconds"] == 29 * NS // 10
    for name in info["relative_file_paths"]:  # each file stands alone with every topic's schema and channel
        with open(bag / name, "rb") as stream:
            summary = make_reader(stream).get_summary()
        assert {c.topic for c in summary.channels.values()} == {TOPIC, "/other"}


def test_split_bag_reads_back_whole_with_rosbags_and_bag_info(tmp_path):
    bag = tmp_path / "run"
    times = [T0 + k * NS // 10 for k in range(30)]
    _write(bag, times, max_file_duration_ns=NS)
    with Reader(bag) as reader:
        assert [t for _, t, _ in reader.messages()] == times
    with BagReader(bag) as reader:
        assert reader.message_count == 30
        assert [m.data for m in reader.messages([TOPIC])][-1] == _string_cdr("hi29")


def test_size_split_starts_a_file_once_the_current_one_reaches_the_size(tmp_path):
    bag = tmp_path / "big"
    limit = 200_000
    writer = _write(bag, [T0 + k * NS // 100 for k in range(120)], payload="x" * 20_000, max_file_bytes=limit,
                    compress=False)
    sizes = [(bag / name).stat().st_size for name in writer.files]
    assert len(sizes) > 2
    assert all(size >= limit for size in sizes[:-1])
    with BagReader(bag) as reader:
        assert reader.message_count == 120


def test_no_split_keeps_the_single_file_name(tmp_path):
    assert _write(tmp_path / "plain", [T0, T0 + NS]).files == ["plain.mcap"]


def test_split_refuses_a_single_file_output_and_a_tiny_size(tmp_path):
    with pytest.raises(BagError, match="a split bag is a directory"):
        BagWriter(tmp_path / "x.mcap", max_file_duration_ns=NS)
    with pytest.raises(BagError, match=f"below the smallest, {MIN_SPLIT_BYTES} bytes"):
        BagWriter(tmp_path / "x", max_file_bytes=100)
