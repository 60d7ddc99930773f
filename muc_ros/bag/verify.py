"""Check every byte of a bag's MCAP files: CRCs, sizes, indexes and statistics against the data.

rosbags reads an MCAP through its summary (chunk indexes, statistics) and decompresses only the
chunks it needs, so damage to the summary or to a size field can go unnoticed, and `bag info`
reads nothing else. verify_bag() reads each file once, front to back, with the mcap library's own
StreamReader (its CRC checks of every chunk and of the data section) and cross-checks what the
library leaves to the application, as `mcap doctor` does:

- the file's magic at both ends, and the footer's summary CRC;
- every record's declared length against the bytes its fields take;
- each chunk: its CRC, its uncompressed size, message start / end times, and the records inside;
- each chunk's message indexes against the messages the chunk holds (log time and offset);
- the summary: chunk indexes (offset, length, sizes, compression, times, message index offsets),
  summary offsets, metadata indexes, channels and schemas, statistics (counts per channel, times);
- for a bag directory, the message counts of metadata.yaml against the files.

Cost: one sequential read and one CRC32 pass over the file. A file with a data-section CRC (the
project writes one; rosbag2 does not) is vouched for by it, so its chunks are decompressed only to
locate damage once a check failed; otherwise every chunk is decompressed once and its own CRC
checked (about the work of reading the bag once). It runs before replay and play start, and on
`bag info --verify`.
Any problem raises BagError naming the file and the byte offset where the data stops making sense.
"""

from __future__ import annotations

import os
import sqlite3
import struct
import zlib
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message, MessageIndex, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.stream_reader import CRCValidationError, StreamReader, get_chunk_data_stream

from muc_ros.bag.errors import BagError

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<BQHIQ")  # opcode, length, channel id, sequence, log time
_FOOTER_SIZE = 9 + 20  # opcode + length + summary_start, summary_offset_start, summary_crc
#: what the mcap library's record parsers raise on bytes that are no valid record
_PARSE_ERRORS = (McapError, struct.error, UnicodeDecodeError, ValueError, OverflowError, MemoryError)


@dataclass
class FileCheck:
    """What verify found in one MCAP file."""

    path: Path
    size: int
    chunks: int = 0
    messages: int = 0
    crcs: int = 0  # CRCs that were present and matched (chunks, data section, summary)
    topic_counts: Counter = field(default_factory=Counter)


@dataclass
class BagCheck:
    """verify_bag's result: one FileCheck per data file."""

    path: Path
    files: List[FileCheck]

    @property
    def messages(self) -> int:
        return sum(f.messages for f in self.files)

    @property
    def chunks(self) -> int:
        return sum(f.chunks for f in self.files)

    def summary_line(self) -> str:
        return (f"{len(self.files)} file(s), {self.chunks} chunks, {self.messages} messages: CRCs ({sum(f.crcs for f in self.files)}), "
                "sizes, message indexes, chunk indexes and statistics match the data")


class _Damage(Exception):
    """A problem at a byte offset of the file being checked."""

    def __init__(self, offset: int, text: str):
        super().__init__(text)
        self.offset, self.text = offset, text


def verify_bag(path: os.PathLike | str) -> BagCheck:
    """Check every data file of the bag at `path` (directory, .mcap or .db3); BagError on damage."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    files = _data_files(path)
    checks = [_verify_file(f) for f in files]
    if path.is_dir():
        _check_metadata(path, checks)
    return BagCheck(path=path, files=checks)


def verify_summary(path: os.PathLike | str) -> None:
    """The cheap part of verify_bag for every MCAP file of the bag: both magics, the footer, the
    summary section's CRC and records (reads only the end of each file); BagError on damage."""
    path = Path(path)
    for file in _data_files(path):
        if file.suffix == ".mcap":
            size = file.stat().st_size
            try:
                with open(file, "rb") as stream:
                    _Summary.read(stream, size, FileCheck(path=file, size=size))
            except _Damage as damage:
                raise BagError(f"{file}: damaged at byte {damage.offset} (file is {size} bytes): {damage.text}") from None


def _data_files(path: Path) -> List[Path]:
    if path.is_file():
        return [path]
    listed = _metadata(path).get("relative_file_paths") if (path / "metadata.yaml").is_file() else None
    if listed:
        files = [path / name for name in listed]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{path}/metadata.yaml: lists {', '.join(missing)}, which does not exist")
        return files
    files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3") and p.is_file())
    if not files:
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml, no .mcap or .db3 file in it)")
    return files


def _metadata(path: Path) -> dict:
    try:
        data = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        return dict(data["rosbag2_bagfile_information"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise BagError(f"{path}/metadata.yaml: unreadable or not rosbag2 bag information ({exc})") from None


def _check_metadata(path: Path, checks: List[FileCheck]) -> None:
    """metadata.yaml's per-topic message counts against the MCAP files' statistics."""
    if not (path / "metadata.yaml").is_file() or not all(c.path.suffix == ".mcap" for c in checks):
        return
    info = _metadata(path)
    found: Counter = sum((c.topic_counts for c in checks), Counter())
    for entry in info.get("topics_with_message_count") or []:
        try:
            name, count = entry["topic_metadata"]["name"], int(entry["message_count"])
        except (KeyError, TypeError, ValueError):
            raise BagError(f"{path}/metadata.yaml: a topic entry without name or message_count: {entry}") from None
        if count != found.get(name, 0):
            raise BagError(f"{path}/metadata.yaml: topic {name} has message_count {count}, "
                           f"the files hold {found.get(name, 0)}")
    total = info.get("message_count")
    if total is not None and int(total) != sum(c.messages for c in checks):
        raise BagError(f"{path}/metadata.yaml: message_count {total}, the files hold {sum(c.messages for c in checks)}")


def _verify_file(path: Path) -> FileCheck:
    if path.suffix == ".db3":
        return _verify_sqlite(path)
    size = path.stat().st_size
    check = FileCheck(path=path, size=size)
    try:
        with open(path, "rb") as stream:
            summary = _Summary.read(stream, size, check)
            if not _has_data_crc(stream, summary):
                _scan_data(stream, size, summary, check, inflate=True)
                return check
            try:  # the data-section CRC vouches for every byte: the chunks need not be decompressed
                _scan_data(stream, size, summary, check, inflate=False)
            except _Damage:  # find the damaged record with every check (a file may also just lack indexes)
                check = FileCheck(path=path, size=size, crcs=check.crcs)
                _scan_data(stream, size, summary, check, inflate=True)
    except _Damage as damage:
        raise BagError(f"{path}: damaged at byte {damage.offset} (file is {size} bytes): {damage.text}") from None
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc}") from None
    return check


def _has_data_crc(stream, summary: "_Summary") -> bool:
    """Whether the data end record (just before the summary) carries a data-section CRC."""
    if not summary.start or summary.start < len(MAGIC) + 13:
        return False
    stream.seek(summary.start - 13)
    opcode, length, crc = struct.unpack("<BQI", stream.read(13))
    return opcode == Opcode.DATA_END and length == 4 and crc != 0


def _verify_sqlite(path: Path) -> FileCheck:
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            result = db.execute("PRAGMA quick_check").fetchone()[0]
            count = db.execute("SELECT COUNT(*) FROM messages").fetchone()[0]
    except sqlite3.Error as exc:
        raise BagError(f"{path}: not a readable sqlite3 bag: {exc}") from None
    if result != "ok":
        raise BagError(f"{path}: sqlite3 integrity check failed: {result}")
    return FileCheck(path=path, size=path.stat().st_size, messages=int(count))


def _name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"unknown record (opcode 0x{opcode:02x})"


class _Summary:
    """The footer and summary section, read first (from the end of the file) and CRC-checked."""

    def __init__(self) -> None:
        self.start = 0  # 0: the file has no summary section
        self.chunk_indexes: Dict[int, ChunkIndex] = {}
        self.channels: Dict[int, Channel] = {}
        self.schemas: Dict[int, Schema] = {}
        self.statistics: Optional[Statistics] = None
        self.metadata_indexes: Dict[int, MetadataIndex] = {}

    @classmethod
    def read(cls, stream, size: int, check: FileCheck) -> "_Summary":
        if size == 0:
            raise _Damage(0, "the file is empty")
        head = stream.read(len(MAGIC))
        if head != MAGIC:
            raise _Damage(0, f"not an MCAP file: it starts with {head!r}, expected the magic {MAGIC!r}")
        least = len(MAGIC) * 2 + _FOOTER_SIZE
        if size < least:
            raise _Damage(0, f"truncated: an MCAP file takes at least {least} bytes (magic, footer, closing magic)")
        stream.seek(size - len(MAGIC))
        if stream.read(len(MAGIC)) != MAGIC:
            raise _Damage(size - len(MAGIC), "the closing magic is missing: " + _truncation(stream, size))
        footer_at = size - len(MAGIC) - _FOOTER_SIZE
        stream.seek(footer_at)
        opcode, length = _RECORD_HEAD.unpack(stream.read(9))
        if opcode != Opcode.FOOTER or length != 20:
            raise _Damage(footer_at, f"expected the footer here, found {_name(opcode)} of length {length}: "
                          + _truncation(stream, size))
        footer = Footer.read(ReadDataStream(stream))
        summary = cls()
        if footer.summary_start == 0:
            return summary
        if not len(MAGIC) < footer.summary_start <= footer_at:
            raise _Damage(footer_at, f"the footer's summary start {footer.summary_start} lies outside the file")
        if footer.summary_offset_start and not footer.summary_start <= footer.summary_offset_start <= footer_at:
            raise _Damage(footer_at, f"the footer's summary offset start {footer.summary_offset_start} lies outside "
                                     "the summary section")
        stream.seek(footer.summary_start)
        section = stream.read(footer_at - footer.summary_start)
        if footer.summary_crc:
            stream.seek(footer_at)
            crc = zlib.crc32(stream.read(9 + 16), zlib.crc32(section))
            if crc != footer.summary_crc:
                raise _Damage(footer.summary_start, f"the summary section (bytes {footer.summary_start} to {footer_at}) "
                                                    f"fails its CRC (footer says {footer.summary_crc:#010x}, "
                                                    f"computed {crc:#010x})")
            check.crcs += 1
        summary.start = footer.summary_start
        summary._parse(section, footer)
        return summary

    def _parse(self, section: bytes, footer: Footer) -> None:
        offsets: List[Tuple[int, int]] = []  # (file offset, opcode) of every summary record
        groups: List[SummaryOffset] = []
        for at, opcode, body in _records(section, self.start):
            record = _parse_body(opcode, body, at)
            offsets.append((at, opcode))
            if isinstance(record, ChunkIndex):
                self.chunk_indexes[record.chunk_start_offset] = record
            elif isinstance(record, Channel):
                self.channels[record.id] = record
            elif isinstance(record, Schema):
                self.schemas[record.id] = record
            elif isinstance(record, Statistics):
                self.statistics = record
            elif isinstance(record, MetadataIndex):
                self.metadata_indexes[record.offset] = record
            elif isinstance(record, SummaryOffset):
                groups.append(record)
            elif isinstance(record, (Footer, Message, Chunk, MessageIndex, DataEnd, Header)):
                raise _Damage(at, f"{_name(opcode)} record in the summary section")
        for group in groups:
            inside = [op for at, op in offsets if group.group_start <= at < group.group_start + group.group_length]
            if any(op != group.group_opcode for op in inside) or bool(inside) != bool(group.group_length):
                raise _Damage(group.group_start, f"the summary offset for {_name(group.group_opcode)} records "
                                                 f"(bytes {group.group_start}+{group.group_length}) does not match the "
                                                 f"records there")


def _truncation(stream, size: int) -> str:
    """Where the chain of records from the header on breaks: for a truncated file, where it was cut."""
    at, last = len(MAGIC), None
    while at + 9 <= size:
        stream.seek(at)
        opcode, length = _RECORD_HEAD.unpack(stream.read(9))
        if at + 9 + length > size:
            return (f"truncated or corrupt: the last complete MCAP record ends at byte {at}, then a "
                    f"{_name(opcode)} record declares {length} bytes and {size - at - 9} follow")
        at, last = at + 9 + length, opcode
        if last == Opcode.FOOTER:
            return f"the footer ends at byte {at}, then {size - at} bytes follow instead of the closing magic"
    return f"truncated: the last complete MCAP record ends at byte {at}, the file at byte {size}"


def _records(data: bytes, base: int):
    """(file offset, opcode, body view) of each record in `data` (which starts at file offset `base`)."""
    data = memoryview(data)
    at, end = 0, len(data)
    while at < end:
        if at + 9 > end:
            raise _Damage(base + at, "a record header runs past the end of its section")
        opcode, length = _RECORD_HEAD.unpack_from(data, at)
        if at + 9 + length > end:
            raise _Damage(base + at, f"{_name(opcode)} record of length {length} runs past the end of its section "
                                     f"({end - at - 9} bytes left)")
        yield base + at, opcode, data[at + 9: at + 9 + length]
        at += 9 + length


_PARSERS = {Opcode.CHANNEL: Channel.read, Opcode.SCHEMA: Schema.read, Opcode.CHUNK_INDEX: ChunkIndex.read,
            Opcode.STATISTICS: Statistics.read, Opcode.METADATA_INDEX: MetadataIndex.read,
            Opcode.SUMMARY_OFFSET: SummaryOffset.read, Opcode.FOOTER: Footer.read, Opcode.DATA_END: DataEnd.read,
            Opcode.HEADER: Header.read}


def _parse_body(opcode: int, body: bytes, at: int):
    """A record from its body with the mcap library's parser; its fields must fit the body."""
    parser = _PARSERS.get(opcode)
    if parser is None:
        return None  # attachment indexes and records of later MCAP versions: not checked
    stream = ReadDataStream(BytesIO(body))
    try:
        record = parser(stream)
    except _PARSE_ERRORS as exc:
        raise _Damage(at, f"{_name(opcode)} record does not parse: {type(exc).__name__} {exc}") from None
    if stream.count > len(body):
        raise _Damage(at, f"{_name(opcode)} record's fields take {stream.count} bytes, its length says {len(body)}")
    return record


class _Tally:
    """Messages counted per channel, and the first and last log time, ns."""

    def __init__(self) -> None:
        self.counts: Counter = Counter()
        self.low: Optional[int] = None
        self.high: Optional[int] = None

    def add(self, channel: int, log_time: int) -> None:
        self.counts[channel] += 1
        self.low = log_time if self.low is None or log_time < self.low else self.low
        self.high = log_time if self.high is None or log_time > self.high else self.high


class _ChunkContent:
    """What one chunk holds: per channel the (log time, offset) of its messages."""

    def __init__(self, at: int, chunk: Chunk, end: int, index: Optional[ChunkIndex], inflated: bool):
        self.at, self.chunk, self.end, self.index, self.inflated = at, chunk, end, index, inflated
        self.messages: Dict[int, List[Tuple[int, int]]] = defaultdict(list)
        self.indexed: Dict[int, int] = {}  # channel id -> file offset of its message index record


def _scan_data(stream, size: int, summary: _Summary, check: FileCheck, inflate: bool) -> None:
    """Stream the data section with the mcap StreamReader (CRCs validated) and check it record by record.

    inflate: decompress every chunk and check it (CRC, size, content against its message indexes);
    without it, messages are counted from the message indexes (for files whose data CRC matches)."""
    stream.seek(0)
    reader = StreamReader(stream, emit_chunks=True, validate_crcs=True, record_size_limit=size)
    records = iter(reader.records)
    fd = stream.fileno()
    channels: Dict[int, Channel] = {}
    schemas: Dict[int, Schema] = {}
    tally = _Tally()
    current: Optional[_ChunkContent] = None
    first = True
    metadata_seen = 0
    while True:
        at = len(MAGIC) if first else stream.tell()  # the first next() reads the magic too
        try:
            record = next(records)
        except StopIteration:
            raise _Damage(at, "the file ends before its data end record") from None
        except CRCValidationError as exc:
            raise _Damage(at, f"the data section (bytes 8 to {at}) fails its CRC: some byte in it changed "
                              f"(data end says {exc.expected:#010x}, computed {exc.actual:#010x})") from None
        except _PARSE_ERRORS as exc:
            raise _Damage(at, f"record does not parse: {type(exc).__name__} {exc}") from None
        if first and not isinstance(record, Header):
            raise _Damage(at, f"expected the header record, found {type(record).__name__}")
        first = False
        opcode, length = _RECORD_HEAD.unpack(os.pread(fd, 9, at))
        if stream.tell() != at + 9 + length:
            raise _Damage(at, f"{_name(opcode)} record's fields take {stream.tell() - at - 9} bytes, its length "
                              f"says {length}")
        if current is not None and not isinstance(record, MessageIndex):
            _close_chunk(current)
            current = None
        if isinstance(record, Chunk):
            current = _read_chunk(at, record, stream.tell(), summary, channels, schemas, tally, inflate)
            check.chunks += 1
            check.crcs += record.uncompressed_crc != 0
        elif isinstance(record, MessageIndex):
            _check_message_index(at, record, current, tally)
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Message):
            if record.channel_id not in channels:
                raise _Damage(at, f"message on channel {record.channel_id}, which no channel record declared")
            tally.add(record.channel_id, record.log_time)
        elif isinstance(record, Metadata):
            index = summary.metadata_indexes.get(at)
            if summary.metadata_indexes and (index is None or index.length != 9 + length or index.name != record.name):
                raise _Damage(at, f"metadata record '{record.name}' is not where the summary's metadata index says")
            metadata_seen += 1
        elif isinstance(record, DataEnd):
            check.crcs += record.data_section_crc != 0
            if summary.start and stream.tell() != summary.start:
                raise _Damage(stream.tell(), f"the summary section should start at byte {summary.start} (footer), "
                                             f"the data section ends at byte {stream.tell()}")
            break
        elif isinstance(record, Footer):
            raise _Damage(at, "footer before the data end record")
    if current is not None:
        _close_chunk(current)
    _check_summary(summary, channels, schemas, tally, check, metadata_seen)
    check.messages = sum(tally.counts.values())
    topics = {**{c: ch.topic for c, ch in summary.channels.items()}, **{c: ch.topic for c, ch in channels.items()}}
    check.topic_counts = Counter({topics.get(c, f"channel {c}"): n for c, n in tally.counts.items()})


def _read_chunk(at: int, chunk: Chunk, end: int, summary: _Summary, channels: Dict[int, Channel],
                schemas: Dict[int, Schema], tally: _Tally, inflate: bool) -> _ChunkContent:
    index = summary.chunk_indexes.get(at)
    if summary.chunk_indexes and index is None:
        raise _Damage(at, "chunk missing from the summary's chunk indexes")
    if index is not None:
        for name, expected, actual in (("length", index.chunk_length, end - at),
                                       ("compression", index.compression, chunk.compression),
                                       ("compressed size", index.compressed_size, len(chunk.data)),
                                       ("uncompressed size", index.uncompressed_size, chunk.uncompressed_size),
                                       ("message start time", index.message_start_time, chunk.message_start_time),
                                       ("message end time", index.message_end_time, chunk.message_end_time)):
            if expected != actual:
                raise _Damage(at, f"chunk {name} {actual!r}, its chunk index says {expected!r}")
    content = _ChunkContent(at, chunk, end, index, inflated=inflate)
    if not inflate:
        return content
    try:
        data_stream, data_size = get_chunk_data_stream(chunk, validate_crc=True)
    except CRCValidationError as exc:
        raise _Damage(at, f"chunk data fails its CRC (chunk says {exc.expected:#010x}, computed {exc.actual:#010x})") from None
    except Exception as exc:  # zstd / lz4 errors, unknown compression
        raise _Damage(at, f"chunk does not decompress ({chunk.compression}): {type(exc).__name__} {exc}") from None
    if data_size != chunk.uncompressed_size:
        raise _Damage(at, f"chunk holds {data_size} bytes uncompressed, its header says {chunk.uncompressed_size}")
    data = data_stream.read(data_size) if data_size else b""
    low, high = None, None
    for inner_at, opcode, body in _records(data, 0):
        where = f"record at byte {inner_at} of the chunk's data"
        if opcode == Opcode.MESSAGE:
            if len(body) < 22:
                raise _Damage(at, f"{where}: message record of {len(body)} bytes, shorter than its header")
            _, _, channel, _, log_time = _MESSAGE_HEAD.unpack_from(data, inner_at)
            if channel not in channels:
                raise _Damage(at, f"{where}: message on channel {channel}, which no channel record declared")
            content.messages[channel].append((log_time, inner_at))
            tally.add(channel, log_time)
            low = log_time if low is None else min(low, log_time)
            high = log_time if high is None else max(high, log_time)
        elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
            record = _parse_body(opcode, body, at)
            (channels if opcode == Opcode.CHANNEL else schemas)[record.id] = record
        else:
            raise _Damage(at, f"{where}: {_name(opcode)} is not allowed inside a chunk")
    if low is not None and (low, high) != (chunk.message_start_time, chunk.message_end_time):
        raise _Damage(at, f"chunk says its messages span log times {chunk.message_start_time}..{chunk.message_end_time}, "
                          f"they span {low}..{high}")
    return content


def _check_message_index(at: int, record: MessageIndex, chunk: Optional[_ChunkContent], tally: _Tally) -> None:
    if chunk is None:
        raise _Damage(at, "message index record that follows no chunk")
    if chunk.index is not None and chunk.index.message_index_offsets.get(record.channel_id) != at:
        raise _Damage(at, f"message index of channel {record.channel_id} is not where the chunk index says "
                          f"({chunk.index.message_index_offsets.get(record.channel_id)})")
    if not chunk.inflated:  # its entries stand for the chunk's messages
        for log_time, offset in record.records:
            if offset >= chunk.chunk.uncompressed_size or not chunk.chunk.message_start_time <= log_time <= \
                    chunk.chunk.message_end_time:
                raise _Damage(at, f"message index of channel {record.channel_id} points outside its chunk")
            tally.add(record.channel_id, log_time)
    elif sorted(record.records) != sorted(chunk.messages.get(record.channel_id, [])):
        raise _Damage(at, f"message index of channel {record.channel_id} lists {len(record.records)} messages that do "
                          f"not match the {len(chunk.messages.get(record.channel_id, []))} the chunk at byte "
                          f"{chunk.at} holds (log times or offsets differ)")
    chunk.indexed[record.channel_id] = at


def _close_chunk(chunk: _ChunkContent) -> None:
    """After a chunk's message indexes: every channel in it indexed, when the file indexes at all."""
    if not chunk.inflated or (not chunk.indexed and (chunk.index is None or not chunk.index.message_index_offsets)):
        return  # content unknown (not inflated), or a file written without message indexes
    missing = sorted(set(chunk.messages) - set(chunk.indexed))
    if missing:
        raise _Damage(chunk.end, f"the chunk at byte {chunk.at} has messages on channel(s) {missing} without a "
                                 "message index")
    if chunk.index is not None:
        listed = set(chunk.index.message_index_offsets)
        if listed != set(chunk.indexed):
            raise _Damage(chunk.at, f"the chunk index lists message indexes for channels {sorted(listed)}, "
                                    f"found {sorted(chunk.indexed)}")


def _check_summary(summary: _Summary, channels: Dict[int, Channel], schemas: Dict[int, Schema], tally: _Tally,
                   check: FileCheck, metadata_seen: int) -> None:
    at = summary.start
    # a channel or schema without messages may be missing from the data section (the mcap writer
    # keeps them in the chunk it never writes), but one that is there must equal the summary's copy
    for cid, channel in summary.channels.items():
        if channels.get(cid, channel) != channel:
            raise _Damage(at, f"summary channel {cid} ({channel.topic}) differs from the data section's")
    for sid, schema in summary.schemas.items():
        if schemas.get(sid, schema) != schema:
            raise _Damage(at, f"summary schema {sid} ({schema.name}) differs from the data section's")
    if len(summary.chunk_indexes) not in (0, check.chunks):
        raise _Damage(at, f"the summary indexes {len(summary.chunk_indexes)} chunks, the data section holds {check.chunks}")
    stats = summary.statistics
    if stats is None:
        return
    counts = tally.counts
    found = {"message count": (stats.message_count, sum(counts.values())),
             "chunk count": (stats.chunk_count, check.chunks),
             "channel count": (stats.channel_count, len(set(channels) | set(summary.channels))),
             "schema count": (stats.schema_count, len(set(schemas) | set(summary.schemas))),
             "metadata count": (stats.metadata_count, metadata_seen)}
    if tally.low is not None:
        found["message start time"] = (stats.message_start_time, tally.low)
        found["message end time"] = (stats.message_end_time, tally.high)
    for name, (expected, actual) in found.items():
        if expected != actual:
            raise _Damage(at, f"statistics say {name} {expected}, the data section holds {actual}")
    per_channel = {c: n for c, n in stats.channel_message_counts.items() if n}
    if stats.channel_message_counts and per_channel != dict(counts):
        wrong = sorted(c for c in set(per_channel) | set(counts) if per_channel.get(c, 0) != counts.get(c, 0))
        raise _Damage(at, f"statistics' message counts of channel(s) {wrong} differ from the data section's")
