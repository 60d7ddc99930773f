"""visualization_msgs/MarkerArray as CDR bytes, built with numpy (no rclpy).

rclpy's Publisher.publish() accepts already-serialised bytes. Building the message the plain way
costs one Python object per point (62,724 geometry_msgs/Point for the SMPL-X mesh, ~0.5 s); here
the point and colour arrays are copied as whole buffers. Encoding: XCDR1 little endian
(encapsulation 00 01 00 00), primitives aligned to their size from the start of the payload, as
rmw_fastrtps writes it. The layout follows visualization_msgs/msg/Marker.msg (ROS 2 Jazzy).
"""

from __future__ import annotations

import struct
from typing import List, Sequence

import numpy as np

from muc_ros.geometry.types import NS_PER_S
from muc_ros.viz.markers import MarkerSpec

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian, options 0


class CdrWriter:
    """Append-only little-endian CDR writer; alignment is relative to the payload start."""

    def __init__(self) -> None:
        self._chunks: List[bytes | memoryview] = [_ENCAPSULATION]
        self._pos = 0

    def _put(self, data: "bytes | memoryview") -> None:
        self._chunks.append(data)
        self._pos += len(data)

    def align(self, size: int) -> None:
        pad = -self._pos % size
        if pad:
            self._put(b"\x00" * pad)

    def pack(self, fmt: str, *values, alignment: int) -> None:
        self.align(alignment)
        self._put(struct.pack("<" + fmt, *values))

    def uint32(self, value: int) -> None:
        self.pack("I", value, alignment=4)

    def int32(self, value: int) -> None:
        self.pack("i", value, alignment=4)

    def boolean(self, value: bool) -> None:
        self._put(b"\x01" if value else b"\x00")

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.uint32(len(data))
        self._put(data)

    def time(self, stamp_ns: int) -> None:
        """builtin_interfaces/Time or Duration: int32 sec, uint32 nanosec."""
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        self.pack("iI", sec, nanosec, alignment=4)

    def sequence(self, array: np.ndarray, dtype: str) -> None:
        """A sequence of structs of one primitive type: array (N, k) -> uint32 N, then the values."""
        array = np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<"))
        self.uint32(len(array))
        if len(array):
            self.align(array.dtype.itemsize)
            self._put(memoryview(array).cast("B"))  # no copy until getvalue()

    def getvalue(self) -> bytes:
        return b"".join(self._chunks)


def _write_marker(w: CdrWriter, m: MarkerSpec) -> None:
    w.time(m.stamp_ns)                                   # header.stamp
    w.string(m.frame_id)                                 # header.frame_id
    w.string(m.ns)
    w.pack("iii", m.id, m.type, m.action, alignment=4)
    w.pack("7d", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, alignment=8)  # pose: identity
    w.pack("3d", *m.scale, alignment=8)
    w.pack("4f", *m.color, alignment=4)
    w.time(m.lifetime_ns)
    w.boolean(m.frame_locked)
    w.sequence(np.asarray(m.points).reshape(-1, 3), "f8")
    w.sequence(np.asarray(m.colors).reshape(-1, 4), "f4")
    w.string("")                                         # texture_resource
    w.time(0)                                            # texture.header.stamp
    w.string("")                                         # texture.header.frame_id
    w.string("")                                         # texture.format
    w.uint32(0)                                          # texture.data
    w.uint32(0)                                          # uv_coordinates
    w.string("")                                         # text
    w.string("")                                         # mesh_resource
    w.string("")                                         # mesh_file.filename
    w.uint32(0)                                          # mesh_file.data
    w.boolean(False)                                     # mesh_use_embedded_materials


def marker_array_cdr(markers: Sequence[MarkerSpec]) -> bytes:
    """Serialised visualization_msgs/MarkerArray holding `markers`, ready for Publisher.publish()."""
    w = CdrWriter()
    w.uint32(len(markers))
    for m in markers:
        _write_marker(w, m)
    return w.getvalue()
