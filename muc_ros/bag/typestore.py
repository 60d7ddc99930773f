"""The rosbags type store used by every bag tool: ROS 2 Jazzy's standard types plus muc_msgs.

muc_msgs' .msg files are read from the installed interface package (`<prefix>/share/muc_msgs/msg`,
the definitions rclpy serialises with) and, failing that, from the source tree
(`muc_msgs/msg`). Types of other packages that the Jazzy store lacks are loaded on demand
from `share/<package>/msg/<Type>.msg` under AMENT_PREFIX_PATH, as rosbag2 does when it records.
"""

from __future__ import annotations

import os
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import List, Optional

from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

MUC_PACKAGE = "muc_msgs"
SOURCE_MSG_DIR = Path(__file__).resolve().parents[2] / MUC_PACKAGE / "msg"

_TYPE_NAME = re.compile(r"^[A-Za-z][\w]*/(msg/)?[A-Za-z][\w]*$")


class UnknownMessageType(ValueError):
    """A message type whose definition is neither in the store nor in any share/ directory."""


def share_prefixes() -> List[Path]:
    """Install prefixes to search for share/<package>/msg: AMENT_PREFIX_PATH, then this interpreter's."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    unique: List[Path] = []
    for prefix in prefixes:
        if prefix not in unique:
            unique.append(prefix)
    return unique


def find_msg_file(package: str, name: str) -> Optional[Path]:
    """The installed `<prefix>/share/<package>/msg/<name>.msg` file, or None."""
    for prefix in share_prefixes():
        path = prefix / "share" / package / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    return None


def muc_msg_dir() -> Path:
    """Directory holding muc_msgs' .msg files: the installed package's, else the source tree's."""
    for prefix in share_prefixes():
        path = prefix / "share" / MUC_PACKAGE / "msg"
        if any(path.glob("*.msg")):
            return path
    if any(SOURCE_MSG_DIR.glob("*.msg")):
        return SOURCE_MSG_DIR
    searched = ", ".join(str(p / "share" / MUC_PACKAGE / "msg") for p in share_prefixes())
    raise FileNotFoundError(f"no muc_msgs .msg files found in {searched} nor in {SOURCE_MSG_DIR}")


def build_typestore(msg_dir: Optional[Path] = None) -> Typestore:
    """A fresh Jazzy type store with every .msg of `msg_dir` (default: muc_msg_dir()) registered."""
    msg_dir = Path(msg_dir) if msg_dir is not None else muc_msg_dir()
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(msg_dir.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{MUC_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


@lru_cache(maxsize=1)
def muc_typestore() -> Typestore:
    """The shared store (built once per process). Do not register conflicting types into it."""
    return build_typestore()


def normalise_type_name(msgtype: str) -> str:
    """'pkg/Type' or 'pkg/msg/Type' -> 'pkg/msg/Type'; ValueError for anything else."""
    if not _TYPE_NAME.match(msgtype):
        raise UnknownMessageType(f"'{msgtype}' is not a ROS message type name (expected 'package/msg/Type')")
    package, *_, name = msgtype.split("/")
    return f"{package}/msg/{name}"


def ensure_type(store: Typestore, msgtype: str) -> str:
    """Make `msgtype` (and the types it nests) known to `store`; return its 'pkg/msg/Type' name.

    Raises UnknownMessageType naming the type and the directories searched when no definition exists.
    """
    msgtype = normalise_type_name(msgtype)
    pending = [msgtype]
    while pending:
        name = pending.pop()
        if name in store.fielddefs:
            continue
        package, _, short = name.split("/")
        path = find_msg_file(package, short)
        if path is None:
            searched = ", ".join(str(p / "share" / package / "msg") for p in share_prefixes())
            raise UnknownMessageType(f"unknown message type '{name}': no {short}.msg in {searched}")
        types = get_types_from_msg(path.read_text(encoding="utf-8"), name)
        missing = [dep for dep in _nested_type_names(types) if dep not in store.fielddefs and dep not in types]
        if missing:
            pending.append(name)
            pending.extend(missing)
            continue
        store.register(types)
    return msgtype


def _nested_type_names(types: dict) -> List[str]:
    """Names of message types referenced by the fields of parsed `types` (rosbags parse trees)."""
    names: List[str] = []

    def visit(node) -> None:
        if isinstance(node, tuple):
            if len(node) == 2 and node[0] == Nodetype.NAME:
                names.append(node[1])
            for child in node:
                visit(child)

    for _consts, fields in types.values():
        for _name, desc in fields:
            visit(desc)
    return names


def message_definition(store: Typestore, msgtype: str) -> tuple[str, str]:
    """(full concatenated ros2msg definition, RIHS01 hash) of a known type, as rosbag2 stores them."""
    msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
    return msgdef, store.hash_rihs01(msgtype)
