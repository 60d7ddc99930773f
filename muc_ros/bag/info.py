"""`ros2 bag info`-style summary of a bag: files, duration, start/end, topics with types and counts."""

from __future__ import annotations

import os
from datetime import datetime, timezone
from pathlib import Path
from typing import List

from muc_ros.bag.io import BagReader
from muc_ros.geometry.types import NS_PER_S


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _human_bytes(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.1f} {unit}" if unit != "B" else f"{n} B"
        value /= 1024
    return f"{n} B"


def _stamp(ns: int) -> str:
    sec, nsec = divmod(int(ns), NS_PER_S)
    when = datetime.fromtimestamp(sec, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S")
    return f"{when}.{nsec // 1_000_000:03d} UTC ({sec}.{nsec:09d})"


def ros_distro(path: Path, reader: BagReader) -> str:
    """The ROS distribution the bag was written under, as `ros2 bag info` prints it ('unknown' if unsaid).

    A directory has it in metadata.yaml (rosbags reads it); a lone .mcap file in its 'rosbag2'
    metadata record, which rosbag2's MCAP storage writes into every file."""
    distro = reader.ros_distro
    if not distro and path.is_file() and path.suffix == ".mcap":
        import yaml
        from mcap.reader import make_reader

        with open(path, "rb") as stream:
            for record in make_reader(stream).iter_metadata():
                if record.name == "rosbag2":
                    info = yaml.safe_load(record.metadata.get("serialized_metadata", "")) or {}
                    distro = info.get("ros_distro") or info.get("rosbag2_bagfile_information", {}).get("ros_distro")
    return distro or "unknown"


def bag_files(path: Path) -> List[str]:
    """The bag's storage files in order: the path itself, or those metadata.yaml lists (a split bag has several)."""
    if path.is_dir() and (path / "metadata.yaml").is_file():
        import yaml

        info = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        names = (info or {}).get("rosbag2_bagfile_information", {}).get("relative_file_paths") or []
        return [str(path / Path(name).name) for name in names] or [str(path)]
    return [str(path)]


def describe_bag(path: os.PathLike | str, verify: bool = False) -> List[str]:
    """Lines describing the bag at `path` (raises BagError when it cannot be read).

    verify: check every byte first (muc_ros.bag.verify; BagError naming the file and byte offset of
    any damage); without it only the summary is read, and the lines say so.
    """
    path = Path(path)
    with BagReader(path, verify=verify) as reader:
        topics = reader.topics
        files = bag_files(path)
        lines = [
            f"Files:             {files[0]}",
            *(f"                   {f}" for f in files[1:]),
            f"Bag size:          {_human_bytes(_size(path))}",
            f"Storage id:        {'sqlite3' if path.suffix == '.db3' or any(path.glob('*.db3')) else 'mcap'}",
            f"ROS Distro:        {ros_distro(path, reader)}",
            f"Duration:          {reader.duration_ns / 1e9:.3f} s",
            f"Start:             {_stamp(reader.start_ns) if reader.message_count else '-'}",
            f"End:               {_stamp(reader.end_ns) if reader.message_count else '-'}",
            f"Messages:          {reader.message_count}",
            f"Topics:            {len(topics)}",
            "Verified:          " + (reader.verified.summary_line() if reader.verified is not None else
                                     "summary only: magic, footer and summary CRC (--verify reads every chunk)"),
        ]
        width = max((len(t.name) for t in topics), default=0)
        type_width = max((len(t.msgtype) for t in topics), default=0)
        for t in topics:
            rate = ""
            if t.count > 1 and reader.duration_ns > 0:
                rate = f"  ~{(t.count - 1) / (reader.duration_ns / 1e9):.1f} Hz"
            qos = ""
            if t.qos:
                q = t.qos[0]
                qos = f"  qos: {q.reliability.name.lower()}/{q.durability.name.lower()}/depth {q.depth}"
            lines.append(f"  {t.name:<{width}}  {t.msgtype:<{type_width}}  {t.count:>7} msgs{rate}{qos}")
    return lines
