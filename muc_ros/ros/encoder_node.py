"""Encoder node: one camera's `image` -> `view_estimate` (muc_msgs/ViewEstimate, the image's header).

    ros2 run muc_ros encoder_node --ros-args -r __ns:=/cam0 -r ground_truth:=/ground_truth \
        -p camera_id:=cam0 -p backend:=simulated

Images arrive as sensor_msgs/Image on `image` (image_transport 'raw') or as CompressedImage on
`image/compressed` ('compressed'); `camera_info` (parameter camera_info_topic) gives each image's
calibration. Both go straight into EncoderCore, as in offline replay.

With the simulated backend it also subscribes `ground_truth` (muc_msgs/BodyGroundTruth) and pairs
it with the images by stamp; the rig has one such topic (`muc-ros sim` writes /ground_truth), hence
the remap out of the camera's namespace. With box_source 'topic' it subscribes `person_box`
(geometry_msgs/PolygonStamped: points[0] = min corner, points[1] = max corner, pixels).
"""

from __future__ import annotations

import sys
from typing import Any, Dict, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped
from muc_msgs.msg import BodyGroundTruth as BodyGroundTruthMsg
from muc_msgs.msg import ViewEstimate as ViewEstimateMsg
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from muc_ros.core.backends import create_backend
from muc_ros.core.diagnostics import NodeStats, ThrottledLog
from muc_ros.core.node_help import node_help, wants_help
from muc_ros.core.encoder_core import EncoderCore
from muc_ros.core.params import ENCODER_PARAMS, ParameterError
from muc_ros.encoder.base import EncoderBackend
from muc_ros.geometry.types import InvalidInput
from muc_ros.ros import convert
from muc_ros.ros.node_params import declare, qos
from muc_ros.ros.spin import run_nodes

GROUND_TRUTH_BACKENDS = ("simulated",)
DIAGNOSTICS_PERIOD_S = 1.0
CAMERA_INFO_TICK_S = 0.1  # how often images waiting for a first CameraInfo are checked against the clock


#: encoder parameter -> (backend keyword, value meaning "the backend's default")
BACKEND_OPTIONS = {"checkpoint": ("checkpoint", ""), "device": ("device", "cpu"),
                   "box_source": ("boxes", "full_frame"), "body_model_path": ("body_model_path", "")}


def backend_from_params(values: Dict[str, Any], boxes: Any) -> EncoderBackend:
    """create_backend(values['backend']) with the options set away from their defaults.

    An option the backend does not take is a configuration error naming the parameter, never
    silently ignored.
    """
    options = {}
    for param, (keyword, default) in BACKEND_OPTIONS.items():
        if values[param] != default:
            options[keyword] = boxes if param == "box_source" else values[param]
    try:
        return create_backend(values["backend"], **options)
    except TypeError as exc:
        for param, (keyword, default) in BACKEND_OPTIONS.items():
            if f"unexpected keyword argument '{keyword}'" in str(exc):
                allowed = f"{default!r} with backend '{values['backend']}' (it has no {keyword} option)"
                raise ParameterError(param, values[param], allowed) from exc
        raise


class EncoderNode(Node):
    """One camera's encoder node. backend: injected in tests, else made from the parameters."""

    def __init__(self, backend: Optional[EncoderBackend] = None, **node_kwargs):
        super().__init__("encoder_node", **node_kwargs)
        values = declare(self, ENCODER_PARAMS)
        self._boxes = None
        if values["box_source"] == "topic":
            from muc_ros.encoder.boxes import TopicBoxes

            self._boxes = TopicBoxes()
        if backend is None:
            backend = backend_from_params(values, self._boxes or "full_frame")
        self.backend = backend
        self.camera_id = values["camera_id"]
        warn = ThrottledLog(self.get_logger().warning, period_s=5.0)
        self.stats = NodeStats(self.get_fully_qualified_name())
        info_topic = values["camera_info_topic"]
        self.core = EncoderCore(self.camera_id, backend, self.stats, warn,
                                needs_ground_truth=values["backend"] in GROUND_TRUTH_BACKENDS,
                                queue=values["ground_truth_queue"], use_camera_info=bool(info_topic),
                                camera_info_wait_ns=int(values["camera_info_wait"] * 1e9),
                                max_stamp_jump_ns=int(values["max_stamp_jump"] * 1e9),
                                say=self.get_logger().info,
                                camera_info_source=self.resolve_topic_name(info_topic) if info_topic else "")
        out_qos = qos(values, "qos")
        self._pub = self.create_publisher(ViewEstimateMsg, "view_estimate", out_qos)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        image_qos = qos(values, "image_qos")
        # raw: decoded here, so bytes that are no message are counted (drops.undecodable), without rmw noise
        if values["image_transport"] == "compressed":  # image_transport's name of the compressed stream
            images = self.create_subscription(CompressedImage, "image/compressed",
                                              lambda data: self._on_image(data, "sensor_msgs/msg/CompressedImage"),
                                              image_qos, raw=True)
        else:
            images = self.create_subscription(Image, "image", lambda data: self._on_image(data, "sensor_msgs/msg/Image"),
                                              image_qos, raw=True)
        if info_topic:
            self.create_subscription(CameraInfo, info_topic, self._on_camera_info, image_qos)
        if self.core.needs_ground_truth:
            self.create_subscription(BodyGroundTruthMsg, "ground_truth", self._on_ground_truth, out_qos, raw=True)
        if self._boxes is not None:
            self.create_subscription(PolygonStamped, "person_box", self._on_box, QoSProfile(depth=10))
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        if info_topic:
            self.create_timer(CAMERA_INFO_TICK_S, lambda: self._publish(self.core.tick(self._now_ns())))
        self.get_logger().info(f"camera '{self.camera_id}': encoder '{values['backend']}' on {values['device']}, "
                               f"images on {images.topic_name} ({images.msg_type.__name__}), camera info on "
                               f"{self.resolve_topic_name(info_topic) if info_topic else '(none: assumed field of view)'}")

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _publish(self, views) -> None:
        for view in views:
            self._pub.publish(convert.to_cdr(view))

    def _on_image(self, data: bytes, msgtype: str) -> None:
        try:
            msg = convert.from_cdr(data, msgtype)
        except InvalidInput as exc:
            self.core.reject("image", exc)
            return
        self._publish(self.core.on_image_msg(msg, self._now_ns()))

    def _on_camera_info(self, msg: CameraInfo) -> None:
        self._publish(self.core.on_camera_info_msg(msg, self._now_ns()))

    def _on_ground_truth(self, data: bytes) -> None:
        try:
            truth = convert.ground_truth_from_msg(convert.from_cdr(data, "muc_msgs/msg/BodyGroundTruth"))
        except InvalidInput as exc:
            self.core.reject("ground_truth", exc)
            return
        self._publish(self.core.on_ground_truth(truth, self._now_ns()))

    def _on_box(self, msg: PolygonStamped) -> None:
        points = msg.polygon.points
        try:
            if len(points) != 2:
                raise InvalidInput(f"person_box: got {len(points)} points, expected 2 (min and max corner)", "bad_box")
            self._boxes.update(self.camera_id, convert.stamp_to_ns(msg.header.stamp),
                               [points[0].x, points[0].y, points[1].x, points[1].y])
        except InvalidInput as exc:
            self.core.reject("person_box", exc)

    def _publish_diagnostics(self) -> None:
        now = self.get_clock().now()
        self._pub_diag.publish(convert.diagnostics_msg(self.stats.report(now.nanoseconds), now.to_msg()))

    def destroy_node(self) -> None:
        self.backend.close()
        super().destroy_node()


def main(args: Optional[Sequence[str]] = None) -> int:
    """Console entry point (`encoder_node`, `ros2 run muc_ros encoder_node`)."""
    if wants_help(args):
        print(node_help("encoder_node", __doc__, ENCODER_PARAMS))
        return 0
    return run_nodes(lambda: [EncoderNode()], args, "encoder_node")


if __name__ == "__main__":
    sys.exit(main())
