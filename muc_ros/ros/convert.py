"""Messages <-> muc_ros.geometry.types at the ROS edge.

One converter serves bags and the live graph: muc_ros.bag.convert maps the types to message objects
field for field, and its `*_from_msg` functions read rclpy messages as well (same attribute names).
Outgoing messages are serialised to CDR with the rosbags type store, which reads the same installed
.msg definitions rclpy uses, and handed to Publisher.publish() as bytes: arrays travel as whole
buffers instead of element by element through rclpy's Python message classes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, List, Type

from muc_ros.bag import convert as bag_convert
from muc_ros.bag import images as bag_images
from muc_ros.bag.typestore import muc_typestore
from muc_ros.core.diagnostics import StatusReport
from muc_ros.geometry.types import BodyGroundTruth, BodyMesh, FusedBody, ViewEstimate

if TYPE_CHECKING:  # its rotations import torch: the probes and the encoder's message path go without
    from muc_ros.core.human_outputs import HumanOutputs

# reading rclpy messages (validated; raise InvalidInput naming the field)
view_from_msg = bag_convert.view_from_msg
view_from_cdr = bag_convert.view_from_cdr
from_cdr = bag_convert.from_cdr
fused_from_msg = bag_convert.fused_from_msg
mesh_from_msg = bag_convert.mesh_from_msg
ground_truth_from_msg = bag_convert.ground_truth_from_msg
stamp_to_ns = bag_convert.stamp_to_ns

_WRITERS: Dict[type, tuple] = {
    ViewEstimate: (bag_convert.view_to_msg, "muc_msgs/msg/ViewEstimate"),
    FusedBody: (bag_convert.fused_to_msg, "muc_msgs/msg/FusedBody"),
    BodyMesh: (bag_convert.mesh_to_msg, "muc_msgs/msg/BodyMesh"),
    BodyGroundTruth: (bag_convert.ground_truth_to_msg, "muc_msgs/msg/BodyGroundTruth"),
}


def to_cdr(value: Any) -> bytes:
    """A ViewEstimate, FusedBody, BodyMesh or BodyGroundTruth as serialised CDR, ready for publish()."""
    try:
        to_msg, typename = _WRITERS[type(value)]
    except KeyError:
        known = ", ".join(t.__name__ for t in _WRITERS)
        raise TypeError(f"no message for {type(value).__name__} (have {known})") from None
    return bytes(muc_typestore().serialize_cdr(to_msg(value), typename))


def image_cdr(stamp_ns: int, frame_id: str, pixels) -> bytes:
    """(H, W, 3) uint8 RGB -> serialised sensor_msgs/Image (rgb8)."""
    return bytes(muc_typestore().serialize_cdr(bag_images.image_to_msg(stamp_ns, frame_id, pixels),
                                               "sensor_msgs/msg/Image"))


def to_rclpy(value: Any, msg_class: Type) -> Any:
    """The rclpy message object of `value` (tests and tools; nodes publish the bytes)."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(to_cdr(value), msg_class)


def diagnostics_msg(reports: List[StatusReport], stamp):
    """diagnostic_msgs/DiagnosticArray of the reports; stamp: builtin_interfaces/Time."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp = stamp
    for r in reports:
        msg.status.append(DiagnosticStatus(
            level=bytes([r.level]), name=r.name, message=r.message, hardware_id=r.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in r.values.items()]))
    return msg


def time_msg(stamp_ns: int):
    """builtin_interfaces/Time of a stamp in ns."""
    from builtin_interfaces.msg import Time

    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def tf_msg(out: HumanOutputs):
    """tf2_msgs/TFMessage holding body_<id> in its parent frame (REP-155)."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = time_msg(out.stamp_ns), out.parent, out.child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = map(float, out.translation)
    w, x, y, z = map(float, out.rotation_wxyz)
    t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = x, y, z, w
    return TFMessage(transforms=[t])


def joint_state_msg(out: HumanOutputs):
    """sensor_msgs/JointState of the body's human_description joints (radians)."""
    from sensor_msgs.msg import JointState

    msg = JointState(name=list(out.joint_names), position=[float(v) for v in out.joint_positions])
    msg.header.stamp, msg.header.frame_id = time_msg(out.stamp_ns), out.child
    return msg


def ids_msg(ids: List[str], stamp_ns: int, frame_id: str):
    """hri_msgs/IdsList (REP-155 /humans/bodies/tracked)."""
    from hri_msgs.msg import IdsList

    msg = IdsList(ids=list(ids))
    msg.header.stamp, msg.header.frame_id = time_msg(stamp_ns), frame_id
    return msg
