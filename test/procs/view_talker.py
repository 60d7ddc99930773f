"""Test process: publish one filled muc_msgs/ViewEstimate on `view_estimate` every 50 ms until killed."""

import sys

import rclpy
from muc_msgs.msg import ViewEstimate


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("view_talker")
    pub = node.create_publisher(ViewEstimate, "view_estimate", 10)
    msg = ViewEstimate()
    msg.header.frame_id = "cam0_optical_frame"
    msg.header.stamp.sec = 42
    msg.camera_id = "cam0"
    msg.params.betas = [0.5] * 10
    msg.task_tokens = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    msg.task_tokens_shape = [2, 3]
    msg.encoder_name = "talker"
    node.create_timer(0.05, lambda: pub.publish(msg))
    print("talker up", flush=True)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    sys.exit(main())
