"""Fusion node: N ViewEstimate topics -> fused_body, mesh, markers, /tf, /diagnostics (and ROS4HRI topics).

    ros2 run muc_ros fusion_node --ros-args --params-file muc_ros/config/muc.yaml
    fusion_node --ros-args -p view_topics:="[cam0/view_estimate, cam1/view_estimate]"

A thin adapter around muc_ros.core.fusion_core.FusionCore: parameters in, messages converted at
the edge, outputs published as CDR bytes. See muc_ros/config/muc.yaml for every parameter. body_<id>
goes on /tf (tf.enabled) and, with hri.enabled, /humans/bodies/tracked and
/humans/bodies/<id>/joint_states follow REP-155 (muc_ros.core.human_outputs). The synchroniser,
smoothing, output-rate and fusion_mode parameters change live:

    ros2 param set /fusion_node slop 0.05
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any, Callable, Dict, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from muc_msgs.msg import BodyMesh as BodyMeshMsg
from muc_msgs.msg import FusedBody as FusedBodyMsg
from muc_msgs.msg import ViewEstimate as ViewEstimateMsg
from hri_msgs.msg import IdsList
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from muc_ros.core.diagnostics import NodeStats, ThrottledLog
from muc_ros.core.node_help import node_help, wants_help
from muc_ros.core.fusion_core import FusionCore, FusionSettings, body_model_info, create_pipeline
from muc_ros.core.human_outputs import HumanBodies, hip_rest_of
from muc_ros.core.params import FUSION_PARAMS, validate_fusion
from muc_ros.geometry.types import BodyMesh, FusedBody, InvalidInput
from muc_ros.ros import convert
from muc_ros.ros.node_params import declare, on_live_change, qos
from muc_ros.ros.spin import run_nodes

TICK_PERIOD_S = 0.01  # how often silent cameras are checked for (partial sets), seconds
#: tf2_ros' DynamicBroadcasterQoS (what TransformBroadcaster publishes /tf with): keep last 100, reliable
TF_QOS = QoSProfile(depth=100)


class FusionNode(Node):
    """The fusion node. pipeline / body_model: injected in tests, else built from the parameters."""

    def __init__(self, pipeline: Any = None, body_model: Any = None, **node_kwargs):
        super().__init__("fusion_node", **node_kwargs)
        values = validate_fusion(declare(self, FUSION_PARAMS), self.get_namespace(), self.get_name())
        if pipeline is None:
            pipeline = create_pipeline(values)
        if body_model is None:
            body_model = getattr(pipeline, "body_model", None)
        if body_model is None:
            from muc_ros.body import load_body_model

            body_model = load_body_model(path=values["body_model_path"] or None)
        pose_body, region, parents = body_model_info(body_model)
        out_qos = qos(values, "qos")
        self._pub_body = self.create_publisher(FusedBodyMsg, "fused_body", out_qos)
        self._pub_mesh = self.create_publisher(BodyMeshMsg, "mesh", out_qos)
        self._pub_markers = self.create_publisher(MarkerArray, "markers", out_qos)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        warn = ThrottledLog(self.get_logger().warning, period_s=5.0)
        self.core = FusionCore(FusionSettings.from_params(values), pipeline, self,
                               NodeStats(self.get_fully_qualified_name()), warn, pose_body=pose_body,
                               vertex_region=region, parents=parents, live_queue=values["fusion_queue"])
        self._humans = None
        if values["tf.enabled"] or values["hri.enabled"]:
            self._humans = HumanBodies(hip_rest_of(body_model), lambda: self.core.reference_camera, self.core.stats,
                                       warn, lost_after_ns=int(values["hri.lost_after"] * 1e9),
                                       joints=values["hri.enabled"])
        self._pub_tf = self.create_publisher(TFMessage, "/tf", TF_QOS) if values["tf.enabled"] else None
        self._pub_tracked = (self.create_publisher(IdsList, "/humans/bodies/tracked", 10) if values["hri.enabled"]
                             else None)
        self._pub_joints = {}  # body id -> its joint_states publisher
        self._frame = ""       # the declared output frame, once seen
        self._humans_lock = threading.Lock()  # bodies come from the fusion worker, diagnostics from the executor
        for topic in values["view_topics"]:  # raw: sizes checked before decoding, no rmw noise for bad bytes
            self.create_subscription(ViewEstimateMsg, topic, lambda data, info, t=topic: self._on_view(t, data, info),
                                     out_qos, raw=True)
        self._values = values
        self.add_on_set_parameters_callback(on_live_change(
            FUSION_PARAMS, lambda: self._values,
            lambda v: validate_fusion(v, self.get_namespace(), self.get_name()), self._apply_live))
        self.create_timer(TICK_PERIOD_S, lambda: self.core.tick(self._now_ns()))
        self.create_timer(values["diagnostics_period"], self._publish_diagnostics)
        self.get_logger().info(
            f"fusing {len(values['view_topics'])} views ({', '.join(values['view_topics'])}), mode "
            f"{values['fusion_mode']}, min_views {values['min_views']}, slop {values['slop']} s")

    def _apply_live(self, values: Dict[str, Any]) -> None:
        """Live parameters: the core takes them between two sets (ValueError: refused, nothing changed)."""
        self.core.reconfigure(FusionSettings.from_params(values), values["fusion_mode"])
        changed = {k: v for k, v in values.items() if self._values.get(k) != v}
        self._values = values
        if changed:
            self.get_logger().info("parameters changed: " + ", ".join(f"{k} = {v!r}" for k, v in changed.items()))

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_view(self, topic: str, data: bytes, info: dict) -> None:
        """One serialized ViewEstimate: its size and its wait in the queue first, then decoded here
        (rosbags' CDR reader), then the core. info: rmw message info (received_timestamp: system clock, ns)."""
        now_ns = self._now_ns()
        if not self.core.accept_size(topic, len(data)):
            return
        received_ns = info.get("received_timestamp", 0)
        if received_ns and not self.core.accept_fresh(topic, time.time_ns() - received_ns):
            return
        try:
            view = convert.view_from_cdr(data)
        except InvalidInput as exc:
            self.core.reject(topic, exc)
            return
        self.core.on_view(topic, view, now_ns)

    def destroy_node(self) -> None:
        self.core.close()  # the fusion worker finishes the set it is on
        super().destroy_node()

    # FusionSink: the core's outputs, published as serialised CDR
    def fused_body(self, body: FusedBody) -> None:
        self._pub_body.publish(convert.to_cdr(body))
        if self._humans is None:
            return
        with self._humans_lock:
            out = self._humans.on_body(body, self._now_ns())
            if out is None:
                return
            self._frame = out.parent
            if self._pub_tf is not None:
                self._pub_tf.publish(convert.tf_msg(out))
            if self._pub_tracked is not None:
                self._publish_tracked([out.body_id], out.stamp_ns)
                self._joints_publisher(out.body_id).publish(convert.joint_state_msg(out))

    def _joints_publisher(self, body_id: str):
        """/humans/bodies/<id>/joint_states, made when the id first appears; those of lost ids are removed."""
        if body_id not in self._pub_joints:
            for old in self._pub_joints.values():
                self.destroy_publisher(old)
            self._pub_joints = {body_id: self.create_publisher(JointState, f"/humans/bodies/{body_id}/joint_states", 10)}
        return self._pub_joints[body_id]

    def _publish_tracked(self, ids, stamp_ns: int) -> None:
        self._pub_tracked.publish(convert.ids_msg(ids, stamp_ns, self._frame))

    def mesh(self, mesh: BodyMesh) -> None:
        self._pub_mesh.publish(convert.to_cdr(mesh))

    def markers(self, build: Callable[[], bytes]) -> None:
        self._pub_markers.publish(build())

    def _publish_diagnostics(self) -> None:
        now = self.get_clock().now()
        if self._pub_tracked is not None:
            with self._humans_lock:
                if not self._humans.tracked(now.nanoseconds):
                    self._publish_tracked([], now.nanoseconds)  # REP-155: the list, empty too, goes out all the time
        self._pub_diag.publish(convert.diagnostics_msg(self.core.report(now.nanoseconds), now.to_msg()))


def main(args: Optional[Sequence[str]] = None) -> int:
    """Console entry point (`fusion_node`, `ros2 run muc_ros fusion_node`)."""
    if wants_help(args):
        print(node_help("fusion_node", __doc__, FUSION_PARAMS))
        return 0
    return run_nodes(lambda: [FusionNode()], args, "fusion_node")


if __name__ == "__main__":
    sys.exit(main())
