"""rclpy messages <-> muc_ros.geometry.types at the node edge: images, views, fused bodies, diagnostics."""

from __future__ import annotations

import numpy as np
import pytest
from muc_msgs.msg import BodyMesh as BodyMeshMsg
from muc_msgs.msg import FusedBody as FusedBodyMsg
from muc_msgs.msg import ViewEstimate as ViewEstimateMsg
from rclpy.serialization import deserialize_message
from ros_fakes import fake_view
from sensor_msgs.msg import Image

from muc_ros.bag.images import image_from_msg
from muc_ros.core.diagnostics import WARN, StatusReport
from muc_ros.geometry.types import BodyMesh, FusedBody, InvalidInput, SmplxParams
from muc_ros.ros import convert


def image_msg(encoding: str, pixels: np.ndarray, step_pad: int = 0) -> Image:
    h, w = pixels.shape[:2]
    rows = pixels.reshape(h, -1)
    rows = np.concatenate([rows, np.zeros((h, step_pad), np.uint8)], 1)
    msg = Image(height=h, width=w, encoding=encoding, step=rows.shape[1])
    msg.data = rows.tobytes()
    msg.header.frame_id = "cam0_optical"
    return msg


RGB = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)


@pytest.mark.parametrize("encoding, pixels, expected", [
    ("rgb8", RGB, RGB),
    ("bgr8", RGB[..., ::-1], RGB),
    ("mono8", RGB[..., 0], np.repeat(RGB[..., :1], 3, 2)),
])
def test_image_encodings_to_rgb(encoding, pixels, expected):
    out = image_from_msg(image_msg(encoding, np.ascontiguousarray(pixels), step_pad=2))
    np.testing.assert_array_equal(out, expected)
    assert out.dtype == np.uint8 and out.shape == (2, 3, 3)


def test_unsupported_encoding_and_short_data_are_invalid_input():
    with pytest.raises(InvalidInput) as err:
        image_from_msg(image_msg("yuv420", RGB))
    assert err.value.reason == "bad_encoding" and "yuv420" in str(err.value)
    msg = image_msg("rgb8", RGB)
    msg.data = msg.data[:-1]
    with pytest.raises(InvalidInput) as err:
        image_from_msg(msg)
    assert err.value.reason == "wrong_length"


def test_image_cdr_round_trip():
    msg = deserialize_message(convert.image_cdr(7, "f", RGB), Image)
    assert (msg.encoding, msg.width, msg.height) == ("rgb8", 3, 2)
    np.testing.assert_array_equal(image_from_msg(msg), RGB)


def test_view_round_trip_through_rclpy():
    view = fake_view("cam1", 1_234_567_890_123, transl=(0.1, 0.2, 3.0))
    view.task_tokens = np.arange(12, dtype=np.float32).reshape(3, 4)
    msg = convert.to_rclpy(view, ViewEstimateMsg)
    assert msg.header.stamp.sec == 1234 and msg.header.stamp.nanosec == 567_890_123
    back = convert.view_from_msg(msg)
    assert back.stamp_ns == view.stamp_ns and back.camera_id == "cam1"
    np.testing.assert_array_equal(back.task_tokens, view.task_tokens)
    np.testing.assert_allclose(back.params.transl, [0.1, 0.2, 3.0], rtol=1e-6)


def test_nan_and_wrong_token_shape_are_invalid_input():
    view = fake_view("cam1", 5)
    msg = convert.to_rclpy(view, ViewEstimateMsg)
    msg.params.body_pose[4] = float("nan")
    with pytest.raises(InvalidInput) as err:
        convert.view_from_msg(msg)
    assert err.value.reason == "not_finite" and "body_pose" in str(err.value)
    msg = convert.to_rclpy(view, ViewEstimateMsg)
    msg.task_tokens = [0.0] * 10
    msg.task_tokens_shape = [31, 8]
    with pytest.raises(InvalidInput) as err:
        convert.view_from_msg(msg)
    assert err.value.reason == "wrong_length"


def test_fused_body_and_mesh_serialise_for_publish():
    body = FusedBody(stamp_ns=10, frame_id="cam0_optical", params=SmplxParams(), reference_camera_id="cam0",
                     camera_ids=["cam0", "cam1"], view_stamps_ns=[10, 12], joint_weights=np.full((2, 52), 0.5),
                     betas_weights=np.full((2, 10), 0.5), expression_weights=np.full((2, 10), 0.5),
                     fusion_mode="average", latency_ms=3.5)
    msg = deserialize_message(convert.to_cdr(body), FusedBodyMsg)
    assert msg.num_weight_joints == 52 and list(msg.camera_ids) == ["cam0", "cam1"]
    assert convert.fused_from_msg(msg).view_stamps_ns == [10, 12]
    mesh = BodyMesh(stamp_ns=10, frame_id="f", topology_id="t", vertices=np.ones((4, 3), np.float32),
                    faces=np.array([[0, 1, 2]], np.uint32))
    assert deserialize_message(convert.to_cdr(mesh), BodyMeshMsg).num_vertices == 4
    with pytest.raises(TypeError, match="no message for"):
        convert.to_cdr(object())


def test_diagnostics_message():
    from builtin_interfaces.msg import Time

    msg = convert.diagnostics_msg([StatusReport("n: drops", "n", WARN, "3 dropped", {"drops.late": "3"})],
                                  Time(sec=1))
    (status,) = msg.status
    assert status.level == bytes([WARN]) and status.values[0].key == "drops.late"
