"""Test process: change the fusion node's slop live and show that the next sets follow it.

Publishes pairs of ViewEstimates on cam0/view_estimate and cam1/view_estimate whose stamps are 40 ms
apart, first with the node's slop of 20 ms (no set can form), then after set_parameters slop 0.06
(every pair is a set). Also asks describe_parameters for the ranges and tries refused changes (out
of range, wrong type, against another parameter, read-only).
Prints one JSON line: the results of both set_parameters calls, the descriptor, and the cam0 stamps
of the fused bodies of each phase.
"""

import json
import sys
import time

import numpy as np
import rclpy
from muc_msgs.msg import FusedBody, ViewEstimate as ViewEstimateMsg
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, SetParameters
from rclpy.qos import QoSProfile

from muc_ros.geometry.types import SmplxParams, ViewEstimate
from muc_ros.ros import convert

OFFSET_NS = 40_000_000
PERIOD_NS = 100_000_000
PAIRS = 5


def call(node, client, request):
    assert client.wait_for_service(timeout_sec=30.0), f"no service {client.srv_name}"
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
    return future.result()


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("live_params_client")
    qos = QoSProfile(depth=100)
    pubs = {cam: node.create_publisher(ViewEstimateMsg, f"{cam}/view_estimate", qos) for cam in ("cam0", "cam1")}
    fused = []
    node.create_subscription(FusedBody, "fused_body", lambda m: fused.append(convert.stamp_to_ns(m.view_stamps[0])),
                             qos)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs.values()):
        rclpy.spin_once(node, timeout_sec=0.05)
    params = SmplxParams(transl=np.array([0.0, 0.0, 3.0], np.float32))

    def publish_pairs() -> list:
        stamps = []
        for _ in range(PAIRS):
            t = time.time_ns()
            for cam, stamp in (("cam0", t), ("cam1", t + OFFSET_NS)):
                pubs[cam].publish(convert.to_cdr(ViewEstimate(stamp_ns=stamp, camera_id=cam, params=params,
                                                              frame_id=f"{cam}_optical_frame")))
            stamps.append(t)
            end = time.monotonic() + PERIOD_NS / 1e9
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.01)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        return stamps

    describe = node.create_client(DescribeParameters, "/fusion_node/describe_parameters")
    setter = node.create_client(SetParameters, "/fusion_node/set_parameters")
    described = call(node, describe, DescribeParameters.Request(names=["slop", "queue_size"])).descriptors
    phase_a = publish_pairs()

    def set_parameter(name: str, value: ParameterValue):
        result = call(node, setter, SetParameters.Request(parameters=[Parameter(name=name, value=value)])).results[0]
        return {"successful": result.successful, "reason": result.reason}

    refused = [set_parameter("slop", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0)),
               set_parameter("slop", ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True)),
               set_parameter("min_views", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=3)),
               set_parameter("view_topics", ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY,
                                                           string_array_value=["x"]))]
    accepted = set_parameter("slop", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.06))
    phase_b = publish_pairs()
    print(json.dumps({
        "refused": refused, "accepted": accepted,
        "slop_range": [[r.from_value, r.to_value] for r in described[0].floating_point_range],
        "slop_read_only": described[0].read_only,
        "queue_size_range": [[r.from_value, r.to_value, r.step] for r in described[1].integer_range],
        "phase_a": phase_a, "phase_b": phase_b, "fused": fused,
    }), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main())
