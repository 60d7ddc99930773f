"""Damaged bags: 42 kinds of damage (truncations, flipped bytes in chunks, indexes and summary, size
fields, zeroed regions, bad magic), each refused by `bag info --verify`, `replay` and `bag play` with
exit 1, the file and a byte offset named, nothing written; the bag intact passes."""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from typing import Callable, Dict, List

import pytest
from test_bag_io import GT_TOPIC, VIEW_TOPIC, _ground_truth, _view

from muc_ros.bag import convert as C
from muc_ros.bag.io import BagError, BagReader, BagWriter
from muc_ros.bag.verify import verify_bag
from muc_ros.cli.main import main

HEAD = struct.Struct("<BQ")
CHUNK, MESSAGE_INDEX, DATA_END, FOOTER = 0x06, 0x07, 0x0F, 0x02


@dataclass
class Layout:
    """Where the records of the intact file are: (offset, opcode, length) each, and the summary start."""

    data: bytes
    records: List[tuple]
    summary_start: int

    @property
    def size(self) -> int:
        return len(self.data)

    def of(self, opcode: int) -> List[tuple]:
        return [r for r in self.records if r[1] == opcode]

    def chunk(self, i: int) -> tuple:
        return self.of(CHUNK)[i]

    def chunk_data(self, i: int) -> tuple:
        """(start, length) of chunk i's compressed bytes."""
        at, _, _ = self.chunk(i)
        body = at + 9
        name_len = struct.unpack_from("<I", self.data, body + 28)[0]
        data_len_at = body + 32 + name_len
        return data_len_at + 8, struct.unpack_from("<Q", self.data, data_len_at)[0]

    @classmethod
    def of_file(cls, data: bytes) -> "Layout":
        records, at = [], 8
        while at < len(data) - 8:
            opcode, length = HEAD.unpack_from(data, at)
            records.append((at, opcode, length))
            at += 9 + length
        summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]
        return cls(data, records, summary_start)

    def summary(self) -> List[tuple]:
        return [r for r in self.records if self.summary_start <= r[0] and r[1] != FOOTER]


def _flip(at: int, mask: int = 0xFF) -> Callable[[bytearray, Layout], None]:
    def damage(data: bytearray, layout: Layout) -> None:
        data[at(layout) if callable(at) else at] ^= mask
    return damage


def _set(at: Callable[[Layout], int], fmt: str, change: Callable[[int], int]) -> Callable[[bytearray, Layout], None]:
    def damage(data: bytearray, layout: Layout) -> None:
        where = at(layout)
        struct.pack_into(fmt, data, where, change(struct.unpack_from(fmt, data, where)[0]))
    return damage


def _zero(at: Callable[[Layout], int], count: Callable[[Layout], int]) -> Callable[[bytearray, Layout], None]:
    def damage(data: bytearray, layout: Layout) -> None:
        start = at(layout)
        data[start:start + count(layout)] = bytes(count(layout))
    return damage


def _cut(keep: Callable[[Layout], int]) -> Callable[[bytearray, Layout], None]:
    def damage(data: bytearray, layout: Layout) -> None:
        del data[keep(layout):]
    return damage


def _index_after(chunk: int) -> Callable[[Layout], tuple]:
    """The first message index record after chunk `chunk`."""
    return lambda L: next(r for r in L.records if r[1] == MESSAGE_INDEX and r[0] > L.chunk(chunk)[0])


def _summary_record(opcode: int) -> Callable[[Layout], tuple]:
    return lambda L: next(r for r in L.summary() if r[1] == opcode)


FOOTER_AT = lambda L: L.size - 8 - 29  # noqa: E731
DAMAGE: Dict[str, Callable[[bytearray, Layout], None]] = {
    # truncations
    "cut to the magic": _cut(lambda L: 8),
    "cut in the header": _cut(lambda L: L.records[0][0] + 5),
    "cut in the first chunk": _cut(lambda L: L.chunk(0)[0] + L.chunk(0)[2] // 2),
    "cut after the first chunk's indexes": _cut(lambda L: L.chunk(1)[0]),
    "cut before the data end": _cut(lambda L: L.of(DATA_END)[0][0]),
    "cut in the summary": _cut(lambda L: L.summary_start + 20),
    "cut off the closing magic": _cut(lambda L: L.size - 8),
    "cut off the last byte": _cut(lambda L: L.size - 1),
    # flipped bytes in chunks
    "flip in chunk 0's data": _flip(lambda L: L.chunk_data(0)[0] + L.chunk_data(0)[1] // 2),
    "flip in the last chunk's data": _flip(lambda L: L.chunk_data(-1)[0]),
    "flip in a middle chunk's last byte": _flip(lambda L: sum(L.chunk_data(2)) - 1),
    "flip in chunk 1's start time": _flip(lambda L: L.chunk(1)[0] + 9 + 2, 0x01),
    "flip in chunk 0's CRC": _flip(lambda L: L.chunk(0)[0] + 9 + 24, 0x10),
    "chunk compression zstd -> zstx": _flip(lambda L: L.chunk(0)[0] + 9 + 32 + 3, ord("d") ^ ord("x")),
    "flip in the last chunk's end time": _flip(lambda L: L.chunk(-1)[0] + 9 + 8, 0x80),
    "flip in chunk 1's compression length": _flip(lambda L: L.chunk(1)[0] + 9 + 28, 0x02),
    # size fields
    "chunk record length + 1": _set(lambda L: L.chunk(1)[0] + 1, "<Q", lambda v: v + 1),
    "chunk record length - 1": _set(lambda L: L.chunk(1)[0] + 1, "<Q", lambda v: v - 1),
    "chunk uncompressed size + 1": _set(lambda L: L.chunk(0)[0] + 9 + 16, "<Q", lambda v: v + 1),
    "chunk compressed size + 1": _set(lambda L: L.chunk_data(0)[0] - 8, "<Q", lambda v: v + 1),
    "message index length + 1": _set(lambda L: _index_after(0)(L)[0] + 1, "<Q", lambda v: v + 1),
    "header length + 1000": _set(lambda L: L.records[0][0] + 1, "<Q", lambda v: v + 1000),
    # flipped bytes in the summary and footer
    "flip in the summary schema": _flip(lambda L: L.summary()[0][0] + 30),
    "flip in a chunk index offset": _flip(lambda L: _summary_record(0x08)(L)[0] + 9 + 16, 0x04),
    "flip in the statistics' message count": _flip(lambda L: _summary_record(0x0B)(L)[0] + 9, 0x01),
    "flip in a summary channel's topic": _flip(lambda L: _summary_record(0x04)(L)[0] + 9 + 4 + 4 + 2),
    "flip in a summary offset": _flip(lambda L: _summary_record(0x0E)(L)[0] + 9 + 1, 0x08),
    "flip in the footer's summary start": _flip(lambda L: FOOTER_AT(L) + 9, 0x01),
    "flip in the footer's summary CRC": _flip(lambda L: FOOTER_AT(L) + 9 + 16),
    "flip in the metadata index": _flip(lambda L: _summary_record(0x0D)(L)[0] + 9, 0x01),
    # zeroed regions
    "zeros in chunk 0's data": _zero(lambda L: L.chunk_data(0)[0] + 16, lambda L: 64),
    "zeros over chunk 1's header": _zero(lambda L: L.chunk(1)[0] + 9, lambda L: 28),
    "zeros over chunk 0's message indexes": _zero(lambda L: _index_after(0)(L)[0],
                                                  lambda L: L.chunk(1)[0] - _index_after(0)(L)[0]),
    "zeros over the summary's start": _zero(lambda L: L.summary_start, lambda L: 64),
    "zeros over the data end": _zero(lambda L: L.of(DATA_END)[0][0], lambda L: 13),
    "zeros over the footer": _zero(FOOTER_AT, lambda L: 29),
    # bad magic
    "bad first magic byte": _flip(0, 0x01),
    "bad last magic byte": _flip(lambda L: L.size - 1, 0x01),
    "magic version MCAP1": _flip(5, ord("0") ^ ord("1")),
    # message index entries
    "flip in a message index offset": _flip(lambda L: _index_after(0)(L)[0] + 9 + 6 + 8, 0x01),
    "flip in a message index time": _flip(lambda L: _index_after(0)(L)[0] + 9 + 6, 0x01),
    "message index channel id": _set(lambda L: _index_after(0)(L)[0] + 9, "<H", lambda v: v + 7),
}


@pytest.fixture(scope="module")
def intact(tmp_path_factory) -> bytes:
    """A bag of 40 ViewEstimates and ground truths in small chunks (several chunks, all record kinds)."""
    path = tmp_path_factory.mktemp("intact") / "intact.mcap"
    with BagWriter(path, chunk_size=16 * 1024) as w:
        w.add_topic(VIEW_TOPIC, "muc_msgs/msg/ViewEstimate")
        w.add_topic(GT_TOPIC, "muc_msgs/msg/BodyGroundTruth")
        for i in range(40):
            view = _view(i)
            w.write_msg(VIEW_TOPIC, view.stamp_ns, C.view_to_msg(view))
            w.write_msg(GT_TOPIC, view.stamp_ns, C.ground_truth_to_msg(_ground_truth(i)))
    return path.read_bytes()


def _without_data_crc(data: bytes) -> bytes:
    """The same file with its data-section CRC left out (0), as writers without data CRCs (rosbag2) leave it."""
    out = bytearray(data)
    at = Layout.of_file(data).of(DATA_END)[0][0]
    out[at + 9:at + 13] = bytes(4)
    return bytes(out)


def test_there_are_42_kinds_and_the_intact_bag_passes(tmp_path, intact, capsys):
    assert len(DAMAGE) == 42
    layout = Layout.of_file(intact)
    assert len(layout.of(CHUNK)) >= 4 and layout.summary_start > 0
    for name, data in (("intact.mcap", intact), ("no_data_crc.mcap", _without_data_crc(intact))):
        (tmp_path / name).write_bytes(data)
        check = verify_bag(tmp_path / name)
        assert (check.chunks, check.messages) == (len(layout.of(CHUNK)), 80)
        assert main(["bag", "info", "--verify", str(tmp_path / name)]) == 0
        assert f"{len(layout.of(CHUNK))} chunks, 80 messages" in capsys.readouterr().out


def _damaged(tmp_path, data: bytes, name: str):
    buffer = bytearray(data)
    DAMAGE[name](buffer, Layout.of_file(data))
    assert bytes(buffer) != data, f"{name}: the damage changed nothing"
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(buffer))
    return path


def _refused(capsys, argv: List[str], path) -> str:
    assert main(argv) == 1, f"{' '.join(argv[:2])} accepted the damaged bag"
    err = capsys.readouterr().err
    assert str(path) in err and "Traceback" not in err
    return err


@pytest.mark.parametrize("name", list(DAMAGE))
def test_every_command_refuses_the_damaged_bag(tmp_path, intact, capsys, name):
    path = _damaged(tmp_path, intact, name)
    err = _refused(capsys, ["bag", "info", "--verify", str(path)], path)
    assert re.search(r"at byte \d+", err), err
    _refused(capsys, ["replay", str(path), "--out", str(tmp_path / "out.mcap"), "--quiet"], path)
    _refused(capsys, ["bag", "play", str(path), "--quiet"], path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["damaged.mcap"], "replay left output behind"


@pytest.mark.parametrize("name", list(DAMAGE))
def test_damage_is_found_without_the_data_section_crc(tmp_path, intact, name):
    """Files whose writer left the data CRC out: the per-record checks alone find every kind of damage."""
    path = _damaged(tmp_path, _without_data_crc(intact), name)
    with pytest.raises(BagError, match=re.escape(str(path)) + r".*byte \d+"):
        verify_bag(path)


def test_plain_info_checks_the_summary_and_says_it_read_only_that(tmp_path, intact, capsys):
    path = tmp_path / "bag.mcap"
    path.write_bytes(intact)
    assert main(["bag", "info", str(path)]) == 0
    assert "Verified:          summary only" in capsys.readouterr().out
    damaged = _damaged(tmp_path, intact, "flip in the statistics' message count")
    assert main(["bag", "info", str(damaged)]) == 1
    assert "fails its CRC" in capsys.readouterr().err
    damaged = _damaged(tmp_path, intact, "flip in chunk 0's data")
    assert main(["bag", "info", str(damaged)]) == 0, "plain info reads no chunk"
    with pytest.raises(BagError, match="chunk data fails its CRC"):
        with BagReader(damaged, verify=True):
            pass


@pytest.mark.parametrize("case", ["magic only", "empty directory", "directory named x.mcap"])
def test_files_that_are_no_bag_give_a_message_from_every_command(tmp_path, capsys, case):
    path = tmp_path / ("x.mcap" if case != "empty directory" else "empty")
    if case == "magic only":
        path.write_bytes(b"\x89MCAP0\r\n")
    else:
        path.mkdir()
    for argv in (["bag", "info", str(path)], ["bag", "info", "--verify", str(path)],
                 ["replay", str(path), "--out", str(tmp_path / "out.mcap"), "--quiet"], ["bag", "play", str(path), "--quiet"]):
        err = _refused(capsys, argv, path)
        assert ("not a rosbag2 bag" in err) if case != "magic only" else ("truncated" in err), err
    assert not (tmp_path / "out.mcap").exists()
