"""Test process: publish rgb8 images on `image` until one muc_msgs/ViewEstimate arrives on
`view_estimate`; print it and exit 0 (exit 3 on timeout). argv: timeout_s [--ros-args ...]."""

import sys
import time

import numpy as np
import rclpy
from muc_msgs.msg import ViewEstimate
from sensor_msgs.msg import Image


def main(timeout_s: float) -> int:
    rclpy.init(args=sys.argv)
    node = rclpy.create_node("smplerx_probe")
    got = []
    node.create_subscription(ViewEstimate, "view_estimate", got.append, 10)
    pub = node.create_publisher(Image, "image", 10)
    pixels = np.random.default_rng(0).integers(0, 255, size=(240, 320, 3), dtype=np.uint8)
    deadline = time.monotonic() + timeout_s
    stamp, next_pub = 1, 0.0
    while not got and time.monotonic() < deadline:
        if time.monotonic() >= next_pub:
            msg = Image(height=240, width=320, encoding="rgb8", step=320 * 3, data=pixels.tobytes())
            msg.header.stamp.sec, msg.header.frame_id = stamp, "cam0_optical"
            pub.publish(msg)
            stamp, next_pub = stamp + 1, time.monotonic() + 0.5
        rclpy.spin_once(node, timeout_sec=0.05)
    if not got:
        print(f"no ViewEstimate within {timeout_s} s", flush=True)
        return 3
    m = got[0]
    print(f"got camera_id={m.camera_id} frame={m.header.frame_id} stamp_sec={m.header.stamp.sec} "
          f"tokens={list(m.task_tokens_shape)} hand_tokens={list(m.hand_tokens_shape)} encoder={m.encoder_name} "
          f"size={m.image_width}x{m.image_height}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(float(sys.argv[1])))
