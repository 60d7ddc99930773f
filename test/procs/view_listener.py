"""Test process: wait for one muc_msgs/ViewEstimate on `view_estimate`, print it, exit 0 (exit 3 on timeout)."""

import sys
import time

import rclpy
from muc_msgs.msg import ViewEstimate


def main(timeout_s: float) -> int:
    rclpy.init()
    node = rclpy.create_node("view_listener")
    got = []
    node.create_subscription(ViewEstimate, "view_estimate", got.append, 10)
    deadline = time.monotonic() + timeout_s
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if not got:
        print(f"no ViewEstimate within {timeout_s} s", flush=True)
        return 3
    m = got[0]
    print(f"got camera_id={m.camera_id} stamp={m.header.stamp.sec} tokens={list(m.task_tokens_shape)} "
          f"betas0={m.params.betas[0]:.2f} encoder={m.encoder_name}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(float(sys.argv[1])))
