"""Read rosbag2 bags with rosbags and write rosbag2 MCAP with the mcap library; no rclpy.

A bag is either a rosbag2 directory (metadata.yaml + .mcap, or .db3 when reading) or a single .mcap
file. Writing goes to a hidden temporary name beside the target and is renamed into place only when
the writer closes cleanly, so a crash or an error never leaves a half-written bag under the target
name. Every error is a BagError naming the file and, where it applies, the byte offset or message.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterable, Iterator, List, Optional, Sequence

import yaml
from mcap.records import Footer
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys.store import Typestore

from muc_ros import __version__
from muc_ros.bag.errors import BagError
from muc_ros.bag.outputs import check_output, check_replaceable
from muc_ros.bag.typestore import UnknownMessageType, ensure_type, message_definition, muc_typestore
from muc_ros.bag.zstd_level import ROSBAG2_ZSTD_LEVEL, compression_level

_INFINITE = QosTime(sec=2147483647, nsec=4294967295)


def make_qos(reliable: bool = True, transient_local: bool = False, depth: int = 10) -> Qos:
    """A rosbag2 QoS profile (keep-last history, no deadline or lifespan, automatic liveliness)."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=_INFINITE,
        lifespan=_INFINITE,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_INFINITE,
        avoid_ros_namespace_conventions=False,
    )


DEFAULT_QOS = make_qos()
#: the smallest split size rosbag2's MCAP storage accepts (MCAPStorage::get_minimum_split_file_size), bytes
MIN_SPLIT_BYTES = 1024


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: its type, message count and offered QoS profiles."""

    name: str
    msgtype: str
    count: int
    qos: List[Qos]


@dataclass(frozen=True)
class BagMessage:
    """One serialized message: log time (ns since the epoch, the bag clock) and its CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


class BagReader:
    """Read a rosbag2 directory, a .mcap or a .db3 file. Use as a context manager.

    verify: check every byte of the bag on opening (muc_ros.bag.verify: CRCs, sizes, indexes and
    statistics against the data; about the cost of reading the bag once), so damage is reported with
    its byte offset before anything is done with the messages; `verified` holds the result. Without
    it, only each MCAP file's magic, footer and summary (CRC included) are checked.
    """

    def __init__(self, path: os.PathLike | str, verify: bool = False):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"{self.path}: no such file or directory")
        if self.path.is_dir() and not (self.path / "metadata.yaml").is_file():
            content = "it is empty" if not any(self.path.iterdir()) else "it holds no metadata.yaml"
            raise BagError(f"{self.path}: not a rosbag2 bag: a directory, and {content} "
                           f"(a bag is a directory with metadata.yaml, or a single .mcap or .db3 file)")
        try:
            self._reader = Reader(self.path)
        except Exception as exc:  # noqa: BLE001 -- rosbags' parser meets untrusted files: any failure is the file's
            raise BagError(f"{self.path}: not a rosbag2 bag ({_describe(exc)})") from None
        self._verify = verify
        self.verified = None  # muc_ros.bag.verify.BagCheck once verified
        self._open = False

    def __enter__(self) -> "BagReader":
        from muc_ros.bag.verify import verify_bag, verify_summary

        if self._verify:
            self.verified = verify_bag(self.path)
        else:
            verify_summary(self.path)
        try:
            self._reader.open()
        except Exception as exc:  # noqa: BLE001 -- as above
            raise BagError(f"{self.path}: cannot open bag: {_describe(exc)}{_mcap_damage(self.path)}") from None
        self._open = True
        return self

    def __exit__(self, *exc) -> None:
        if self._open:
            self._reader.close()
            self._open = False

    @property
    def topics(self) -> List[TopicSummary]:
        """Topics sorted by name."""
        out = []
        for name, info in sorted(self._reader.topics.items()):
            conns = info.connections
            qos = [q for c in conns for q in getattr(c.ext, "offered_qos_profiles", [])]
            out.append(TopicSummary(name=name, msgtype=info.msgtype or conns[0].msgtype, count=info.msgcount, qos=qos))
        return out

    @property
    def ros_distro(self) -> Optional[str]:
        """metadata.yaml's ros_distro (None where the bag does not say, e.g. a lone .mcap file)."""
        return self._reader.ros_distro

    @property
    def message_count(self) -> int:
        return int(self._reader.message_count)

    @property
    def start_ns(self) -> int:
        """Log time of the first message (0 for an empty bag)."""
        return int(self._reader.start_time) if self.message_count else 0

    @property
    def end_ns(self) -> int:
        """Log time of the last message (0 for an empty bag)."""
        return max(self.start_ns, int(self._reader.end_time) - 1) if self.message_count else 0

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns

    def messages(self, topics: Optional[Iterable[str]] = None, start_ns: Optional[int] = None,
                 stop_ns: Optional[int] = None) -> Iterator[BagMessage]:
        """Messages in log-time order, optionally only `topics` and log times in [start_ns, stop_ns)."""
        wanted = None if topics is None else set(topics)
        conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None and not conns:
            return
        expected = sum(c.msgcount for c in conns) if start_ns is None and stop_ns is None else None
        index, last_ns = 0, None
        stream = self._reader.messages(connections=conns, start=start_ns, stop=stop_ns)
        while True:
            try:
                conn, log_ns, data = next(stream)
            except StopIteration:
                if expected is not None and index != expected:
                    last = f", the last at log time {last_ns} ns" if last_ns is not None else ""
                    raise BagError(f"{self.path}: corrupt bag: its index lists {expected} messages, "
                                   f"{index} could be read{last}") from None
                return
            except Exception as exc:  # rosbags raises ReaderError, zstd/lz4 errors, struct errors ...
                after = f" after message {index} (log time {last_ns} ns)" if last_ns is not None else ""
                raise BagError(f"{self.path}: corrupt or truncated bag{after}: {_describe(exc)}") from None
            index, last_ns = index + 1, log_ns
            yield BagMessage(topic=conn.topic, msgtype=conn.msgtype, log_time_ns=int(log_ns), data=bytes(data))

    def deserialize(self, message: BagMessage, store: Optional[Typestore] = None):
        """CDR bytes -> rosbags message object of the (default: muc) type store."""
        store = store or muc_typestore()
        try:
            msgtype = ensure_type(store, message.msgtype)
        except UnknownMessageType as exc:
            raise BagError(f"{self.path}: topic {message.topic}: {exc}") from None
        try:
            return store.deserialize_cdr(message.data, msgtype)
        except Exception as exc:
            raise BagError(f"{self.path}: topic {message.topic}, message at log time {message.log_time_ns} ns: "
                           f"cannot decode {msgtype}: {_describe(exc)}") from None


def _mcap_damage(path: Path) -> str:
    """Where an unreadable MCAP file stops making sense: ' (file is N bytes; ... byte K)' or ''."""
    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    for file in files:
        if file.suffix != ".mcap" or not file.is_file():
            continue
        size, good_end = file.stat().st_size, 0
        with open(file, "rb") as stream:
            try:
                for record in StreamReader(stream, skip_magic=False).records:
                    good_end = stream.tell()
                    if isinstance(record, Footer):
                        return ""
            except Exception as exc:
                return (f" ({file.name} is {size} bytes; the last complete MCAP record ends at byte {good_end}, "
                        f"then {_describe(exc)}: truncated or corrupt)")
        return f" ({file.name} is {size} bytes and ends without an MCAP footer after byte {good_end}: truncated)"
    return ""


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class BagWriter:
    """Write a rosbag2 MCAP bag: a directory (metadata.yaml + <name>.mcap) or, for a '.mcap' path, one file.

    Split bags (directories only): with max_file_bytes or max_file_duration_ns the bag is written as
    <name>_0.mcap, <name>_1.mcap, ... listed in one metadata.yaml, as rosbag2's SequentialWriter
    splits (`ros2 bag record -b / -d`): a new file starts before a message when the current file
    has reached max_file_bytes on disk or the message lies more than max_file_duration_ns after the
    file's first message. Every file holds every topic's schema and channel.

    The file is what rosbag2's MCAP storage writes: profile 'ros2', schemas `ros2msg` with the full
    concatenated definition (nested types included), channels with `offered_qos_profiles` and
    `topic_type_hash` (RIHS01) metadata, zstd chunks at level 1 (as rosbag2 writes them), CRCs of
    every chunk, of the data section and of the summary (so any damage is detected: bag.verify),
    and a 'rosbag2' metadata record. Use as a context manager: a clean exit renames the temporary
    output into place, an exception removes it.

    inputs: the files and bags the output is made from; an output that is, contains or lies in one
    of them is refused (muc_ros.bag.outputs.check_output), and overwrite replaces only a bag.
    chunk_size: bytes of messages per chunk before it is compressed (rosbag2's default, 1 MiB).
    """

    def __init__(self, path: os.PathLike | str, store: Optional[Typestore] = None, overwrite: bool = False,
                 compress: bool = True, max_file_bytes: Optional[int] = None,
                 max_file_duration_ns: Optional[int] = None, inputs: Sequence[os.PathLike | str] = (),
                 chunk_size: int = 1024 * 1024):
        self.path = Path(path)
        self.store = store or muc_typestore()
        self.single_file = self.path.suffix == ".mcap"
        check_output(self.path, inputs, option="output")  # OutputOverlapError: a bad argument, not a bad bag
        if overwrite:
            check_replaceable(self.path, option="output")
        self._split = max_file_bytes is not None or max_file_duration_ns is not None
        if self._split and self.single_file:
            raise BagError(f"{self.path}: a split bag is a directory (several .mcap files and one metadata.yaml); "
                           "give a directory name, not a .mcap file")
        if max_file_bytes is not None and max_file_bytes < MIN_SPLIT_BYTES:
            raise BagError(f"{self.path}: split size {max_file_bytes} bytes is below the smallest, "
                           f"{MIN_SPLIT_BYTES} bytes (rosbag2's MCAP storage minimum)")
        self.max_file_bytes, self.max_file_duration_ns = max_file_bytes, max_file_duration_ns
        if os.path.lexists(self.path) and not overwrite:
            raise BagError(f"{self.path}: exists already (remove it or choose another output)")
        if not self.path.parent.is_dir():
            raise BagError(f"{self.path}: parent directory {self.path.parent} does not exist")
        if not os.access(self.path.parent, os.W_OK | os.X_OK):
            raise BagError(f"{self.path}: cannot write into {self.path.parent}: permission denied")
        self._tmp_root = self.path.parent / f".{self.path.name}.partial-{os.getpid()}"
        self._bag_name = self.path.stem if self.single_file else self.path.name
        self._overwrite = overwrite
        self._compression = CompressionType.ZSTD if compress else CompressionType.NONE
        self._chunk_size = int(chunk_size)
        self._stream = None
        self._mcap: Optional[McapWriter] = None
        self._schemas: Dict[str, int] = {}
        self._topics: Dict[str, _TopicOut] = {}
        self._start_ns: Optional[int] = None
        self._end_ns = 0
        self._files: List[_FileOut] = []

    @property
    def files(self) -> List[str]:
        """Names of the bag's .mcap files so far, in order."""
        return [f.name for f in self._files]

    @property
    def counts(self) -> Dict[str, int]:
        """Messages written so far, per topic."""
        return {name: t.count for name, t in self._topics.items()}

    def __enter__(self) -> "BagWriter":
        shutil.rmtree(self._tmp_root, ignore_errors=True)
        try:
            self._tmp_root.mkdir()
            self._open_file()
        except OSError as exc:  # a read-only directory or file system, a full disk
            shutil.rmtree(self._tmp_root, ignore_errors=True)
            raise BagError(f"{self.path}: cannot write into {self.path.parent}: {_describe(exc)}") from None
        return self

    def _open_file(self) -> None:
        """Start the next .mcap file (<name>.mcap, or <name>_<k>.mcap when splitting) with every topic."""
        name = f"{self._bag_name}_{len(self._files)}.mcap" if self._split else f"{self._bag_name}.mcap"
        self._files.append(_FileOut(name))
        self._stream = open(self._tmp_root / name, "wb")
        self._mcap = McapWriter(self._stream, chunk_size=self._chunk_size, compression=self._compression,
                                enable_crcs=True, enable_data_crcs=True)
        self._mcap.start(profile="ros2", library=f"muc_ros {__version__}")
        self._schemas = {}
        for topic, out in self._topics.items():
            out.channel = self._register(topic, out)

    def _register(self, topic: str, out: "_TopicOut") -> int:
        """Schema (once per type) and channel of `topic` in the current file; the channel id."""
        if out.msgtype not in self._schemas:
            self._schemas[out.msgtype] = self._mcap.register_schema(name=out.msgtype, encoding="ros2msg",
                                                                    data=out.msgdef.encode("utf-8"))
        qos_yaml = yaml.safe_dump(dump_qos_v9(list(out.qos)), sort_keys=True)
        return self._mcap.register_channel(topic=topic, message_encoding="cdr", schema_id=self._schemas[out.msgtype],
                                           metadata={"offered_qos_profiles": qos_yaml, "topic_type_hash": out.rihs01})

    def _finish_file(self) -> None:
        """Close the current file with its 'rosbag2' metadata record (the bag so far, as rosbag2 writes it)."""
        mcap, stream = self._mcap, self._stream
        self._mcap = self._stream = None
        try:
            mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(self._metadata(), sort_keys=False)})
            with compression_level(ROSBAG2_ZSTD_LEVEL):
                mcap.finish()
        finally:
            stream.close()

    def _due_split(self, t: int) -> bool:
        current = self._files[-1]
        if self.max_file_bytes is not None and self._stream.tell() >= self.max_file_bytes:
            return True
        return (self.max_file_duration_ns is not None and current.start_ns is not None
                and t - current.start_ns > self.max_file_duration_ns)

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = (DEFAULT_QOS,),
                  msgdef: Optional[str] = None, rihs01: Optional[str] = None) -> None:
        """Declare a topic. Without msgdef/rihs01 the definition comes from the type store."""
        assert self._mcap is not None, "BagWriter used outside its 'with' block"
        if topic in self._topics:
            raise BagError(f"{self.path}: topic {topic} added twice")
        if msgdef is None or rihs01 is None:
            try:
                msgtype = ensure_type(self.store, msgtype)
            except UnknownMessageType as exc:
                raise BagError(f"{self.path}: topic {topic}: {exc}") from None
            msgdef, rihs01 = message_definition(self.store, msgtype)
        out = _TopicOut(-1, msgtype, list(qos), rihs01, msgdef)
        out.channel = self._register(topic, out)
        self._topics[topic] = out

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append serialized CDR bytes at `log_time_ns` (the bag clock, ns since the epoch)."""
        assert self._mcap is not None, "BagWriter used outside its 'with' block"
        out = self._topics.get(topic)
        if out is None:
            raise BagError(f"{self.path}: topic {topic} was not added before writing")
        t = int(log_time_ns)
        try:
            if self._split and self._files[-1].count and self._due_split(t):
                self._finish_file()
                self._open_file()  # re-registers every channel, `out.channel` included
            with compression_level(ROSBAG2_ZSTD_LEVEL):  # a full chunk is compressed inside add_message
                self._mcap.add_message(channel_id=out.channel, log_time=t, publish_time=t, sequence=out.count,
                                       data=bytes(data))
        except OSError as exc:
            raise BagError(f"{self.path}: writing failed: {_describe(exc)}") from None
        out.count += 1
        self._start_ns = t if self._start_ns is None else min(self._start_ns, t)
        self._end_ns = max(self._end_ns, t)
        self._files[-1].add(t)

    def write_msg(self, topic: str, log_time_ns: int, msg) -> None:
        """Serialize a rosbags message of this writer's store and append it."""
        self.write(topic, log_time_ns, self.store.serialize_cdr(msg, msg.__msgtype__))

    def __exit__(self, exc_type, exc, tb) -> None:
        stream = self._stream
        try:
            if exc_type is None:
                self._finish_file()
                if not self.single_file:
                    (self._tmp_root / "metadata.yaml").write_text(
                        yaml.safe_dump({"rosbag2_bagfile_information": self._metadata()}, sort_keys=False),
                        encoding="utf-8")
                self._move_into_place()
        except OSError as exc:
            raise BagError(f"{self.path}: could not finish writing, nothing written: {_describe(exc)}") from None
        finally:
            self._mcap = self._stream = None
            if stream is not None and not stream.closed:
                stream.close()
            shutil.rmtree(self._tmp_root, ignore_errors=True)

    def _metadata(self) -> dict:
        """rosbag2 (version 9) bag information, as metadata.yaml holds it."""
        start = self._start_ns or 0
        duration = self._end_ns - start if self._start_ns is not None else 0
        count = sum(t.count for t in self._topics.values())
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": name, "type": t.msgtype, "serialization_format": "cdr",
                                    "offered_qos_profiles": dump_qos_v9(t.qos), "type_description_hash": t.rihs01},
                 "message_count": t.count}
                for name, t in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.name for f in self._files],
            "files": [{"path": f.name, "starting_time": {"nanoseconds_since_epoch": f.start_ns or 0},
                       "duration": {"nanoseconds": f.end_ns - (f.start_ns or 0)}, "message_count": f.count}
                      for f in self._files],
            "custom_data": {},
            "ros_distro": "jazzy",
        }

    def _move_into_place(self) -> None:
        source = self._tmp_root / f"{self._bag_name}.mcap" if self.single_file else self._tmp_root
        if self._overwrite and self.path.exists():
            if self.path.is_dir():
                shutil.rmtree(self.path)
            else:
                self.path.unlink()
        os.replace(source, self.path)


@dataclass
class _TopicOut:
    channel: int  # in the current file
    msgtype: str
    qos: List[Qos]
    rihs01: str
    msgdef: str
    count: int = 0


@dataclass
class _FileOut:
    """One .mcap file of the bag: its name, the log times of its first and last message, its count."""

    name: str
    start_ns: Optional[int] = None
    end_ns: int = 0
    count: int = 0

    def add(self, t: int) -> None:
        self.start_ns = t if self.start_ns is None else min(self.start_ns, t)
        self.end_ns = max(self.end_ns, t)
        self.count += 1
