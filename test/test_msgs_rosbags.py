"""The .msg files load into rosbags' type system, and rosbags and rclpy agree on their CDR bytes."""

from __future__ import annotations

import numpy as np
from rclpy.serialization import deserialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from conftest import MSG_DIR


def _typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"muc_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def test_every_message_registers():
    store = _typestore()
    for path in MSG_DIR.glob("*.msg"):
        assert f"muc_msgs/msg/{path.stem}" in store.types


def test_rosbags_cdr_decodes_in_rclpy():
    from muc_msgs.msg import ViewEstimate

    store = _typestore()
    T = store.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]

    def arr(n, scale=1.0):
        return (np.arange(n, dtype=np.float32) * scale).astype(np.float32)

    params = T["muc_msgs/msg/SmplxParams"](
        global_orient=arr(3, 0.1), body_pose=arr(63, 0.01), left_hand_pose=arr(45, 0.02),
        right_hand_pose=arr(45, -0.02), jaw_pose=arr(3, 0.3), leye_pose=arr(3), reye_pose=arr(3),
        betas=arr(10, 0.5), expression=arr(10, -0.5), transl=np.array([0.1, 0.2, 3.0], np.float32),
    )
    msg = T["muc_msgs/msg/ViewEstimate"](
        header=Header(stamp=Time(sec=7, nanosec=500), frame_id="cam1_optical_frame"),
        camera_id="cam1", params=params, camera_estimate=arr(3, 2.0),
        task_tokens=arr(12), task_tokens_shape=np.array([3, 4], np.uint32),
        hand_tokens=arr(4), hand_tokens_shape=np.array([2, 2], np.uint32),
        body_box=arr(4, 10.0), left_hand_box=arr(4, 1.0), right_hand_box=arr(4, 2.0), face_box=arr(4, 3.0),
        image_width=640, image_height=480, joint_confidence=arr(55, 0.01),
        encoder_name="simulated", encoder_version="1",
    )
    data = store.serialize_cdr(msg, "muc_msgs/msg/ViewEstimate")
    back = deserialize_message(bytes(data), ViewEstimate)
    assert back.header.stamp.sec == 7 and back.header.stamp.nanosec == 500
    assert back.camera_id == "cam1" and back.image_width == 640
    np.testing.assert_array_equal(np.asarray(back.params.body_pose), params.body_pose)
    np.testing.assert_array_equal(np.asarray(back.params.betas), params.betas)
    np.testing.assert_array_equal(np.asarray(back.task_tokens_shape), [3, 4])
    np.testing.assert_array_equal(np.asarray(back.joint_confidence), msg.joint_confidence)
    assert back.encoder_version == "1"
