"""Test process: publish cam0 images + ground truth (same stamps) and record the encoder's view_estimate.

    python ros_image_source.py LOG FRAMES    (JSON lines: one per ViewEstimate received)

Before the good frames it sends bad ones the encoder must drop: an unsupported encoding, an image
cut in half (bytes that do not decode) and a ground truth with NaN in it.
"""

import json
import sys
import time

import numpy as np
import rclpy
from muc_msgs.msg import BodyGroundTruth as BodyGroundTruthMsg
from muc_msgs.msg import ViewEstimate as ViewEstimateMsg
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image

from muc_ros.geometry.types import BodyGroundTruth, SmplxParams
from muc_ros.ros import convert

START_NS = 1_767_225_600 * 1_000_000_000


def truth(stamp_ns: int, transl_z: float = 3.0) -> BodyGroundTruth:
    params = SmplxParams(transl=np.array([0.0, 0.0, transl_z], np.float32))
    return BodyGroundTruth(stamp_ns=stamp_ns, frame_id="world", world_params=params, camera_ids=["cam0"],
                           camera_params=[params], camera_poses=np.eye(4)[None])


def main() -> None:
    log_path, frames = sys.argv[1], int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("image_source", namespace="/cam0")
    pub_image = node.create_publisher(Image, "image", qos_profile_sensor_data)
    pub_truth = node.create_publisher(BodyGroundTruthMsg, "ground_truth", QoSProfile(depth=10))
    received = []
    node.create_subscription(ViewEstimateMsg, "view_estimate", lambda m: received.append(m), QoSProfile(depth=50))
    deadline = time.monotonic() + 60
    while (pub_image.get_subscription_count() < 1 or pub_truth.get_subscription_count() < 1
           or node.count_publishers("view_estimate") < 1) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    pixels = np.full((48, 64, 3), 128, np.uint8)
    bad = convert.image_cdr(START_NS, "cam0_optical_frame", pixels)
    bad_msg = deserialize_message(bad, Image)
    bad_msg.encoding = "32FC1"  # a depth image: not readable as a camera image
    pub_image.publish(bad_msg)
    pub_image.publish(bad[:len(bad) // 2])
    nan_truth = convert.to_rclpy(truth(START_NS), BodyGroundTruthMsg)
    nan_truth.world_params.body_pose[0] = float("nan")
    pub_truth.publish(nan_truth)
    for k in range(1, frames + 1):
        stamp = START_NS + k * 100_000_000
        pub_truth.publish(convert.to_cdr(truth(stamp)))
        pub_image.publish(convert.image_cdr(stamp, "cam0_optical_frame", pixels))
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
    end = time.monotonic() + 5
    while len(received) < frames and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    with open(log_path, "w") as out:
        for m in received:
            out.write(json.dumps({"stamp_ns": convert.stamp_to_ns(m.header.stamp), "frame_id": m.header.frame_id,
                                  "camera_id": m.camera_id, "encoder_name": m.encoder_name}) + "\n")
    rclpy.shutdown()


if __name__ == "__main__":
    main()
