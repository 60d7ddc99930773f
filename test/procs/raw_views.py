"""Test process: publish damaged and oversized serialized ViewEstimates, then good ones, on cam0/view_estimate.

    python raw_views.py --bad 3 --good 30 --big-bytes 200000
    python raw_views.py --bad 0 --good 0 --big-bytes 50000000 --big-every 1 --big-seconds 15

Per round (--bad rounds): a view cut in half, one whose task_tokens length says 0x7FFFFFF0, one whose
body_pose holds 62 floats, and one valid view of --big-bytes (tokens). Then --good valid views at 10 Hz
stamped with the wall clock. With --big-every: a valid view of --big-bytes every that many seconds for
--big-seconds (serialized once; a publisher of depth 1). Prints "raw views done" and exits.
"""

import argparse
import struct
import sys
import time

import numpy as np
import rclpy
from muc_msgs.msg import ViewEstimate as ViewEstimateMsg
from rclpy.duration import Duration
from rclpy.qos import QoSProfile

from muc_ros.geometry.types import SmplxParams, ViewEstimate
from muc_ros.ros import convert

MARK = 1234.5


def view_bytes(stamp_ns: int, tokens: int = 7) -> bytes:
    params = SmplxParams(body_pose=np.full(63, 0.25, np.float32), transl=np.array([0.0, 0.0, 3.0], np.float32))
    return convert.to_cdr(ViewEstimate(stamp_ns=stamp_ns, camera_id="cam0", frame_id="cam0_optical_frame",
                                       params=params, task_tokens=np.full((1, tokens), MARK, np.float32)))


def damaged(stamp_ns: int):
    good = view_bytes(stamp_ns)
    length_at = good.index(struct.pack("<I", 7) + struct.pack("<f", MARK))
    huge = good[:length_at] + struct.pack("<I", 0x7FFFFFF0) + good[length_at + 4:]
    pose_at = good.index(struct.pack("<f", 0.25) * 63)
    short_pose = good[:pose_at] + good[pose_at + 4:]
    return [good[:len(good) // 2], huge, short_pose]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--bad", type=int, default=3)
    parser.add_argument("--good", type=int, default=30)
    parser.add_argument("--big-bytes", type=int, default=200_000)
    parser.add_argument("--big-every", type=float, default=0.0)
    parser.add_argument("--big-seconds", type=float, default=0.0)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node("raw_views")
    pub = node.create_publisher(ViewEstimateMsg, "cam0/view_estimate", QoSProfile(depth=100))
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    for _ in range(args.bad):
        for payload in damaged(time.time_ns()) + [view_bytes(time.time_ns(), tokens=args.big_bytes // 4)]:
            pub.publish(payload)
            time.sleep(0.05)
    for _ in range(args.good):
        pub.publish(view_bytes(time.time_ns()))
        time.sleep(0.1)
    if args.big_every:
        big_pub = node.create_publisher(ViewEstimateMsg, "cam0/view_estimate", QoSProfile(depth=1))
        big = view_bytes(time.time_ns(), tokens=args.big_bytes // 4)
        print(f"publishing {len(big)} bytes every {args.big_every} s", flush=True)
        end = time.monotonic() + args.big_seconds
        while time.monotonic() < end:
            big_pub.publish(big)
            time.sleep(args.big_every)
    pub.wait_for_all_acked(Duration(seconds=2))
    print("raw views done", flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
