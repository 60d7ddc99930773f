"""The fusion node's TF / ROS4HRI outputs without DDS: one declared frame, body ids, message contents."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from muc_ros.body import load_body_model
from muc_ros.core.diagnostics import NodeStats
from muc_ros.core.human_outputs import HumanBodies, hip_rest_of, new_body_id
from muc_ros.geometry.hri import M, human_joint_names
from muc_ros.geometry.rotations import matrix_to_quaternion_np
from muc_ros.geometry.types import FusedBody, SmplxParams
from muc_ros.ros import convert

NS = 1_000_000_000


def body(stamp_ns: int, reference: str = "cam0", transl=(0.0, 0.0, 3.0)) -> FusedBody:
    return FusedBody(stamp_ns=stamp_ns, frame_id=f"{reference}_optical_frame",
                     params=SmplxParams(transl=np.array(transl, np.float32)), reference_camera_id=reference,
                     camera_ids=[reference], view_stamps_ns=[stamp_ns], joint_weights=np.ones((1, 52), np.float32),
                     betas_weights=np.ones((1, 10), np.float32), expression_weights=np.ones((1, 10), np.float32))


@pytest.fixture(scope="module")
def hip_rest():
    return hip_rest_of(load_body_model())


@pytest.fixture
def humans(hip_rest):
    ids = (f"id{k:03d}" for k in itertools.count())
    warnings = []
    stats = NodeStats("/fusion_node")
    h = HumanBodies(hip_rest, lambda: "cam0", stats, lambda key, text: warnings.append(text), lost_after_ns=NS,
                    new_id=lambda: next(ids))
    h.warnings = warnings
    return h


def test_body_frame_in_the_reference_cameras_frame(humans, hip_rest):
    out = humans.on_body(body(5 * NS), now_ns=5 * NS)
    assert (out.parent, out.child, out.stamp_ns) == ("cam0_optical_frame", "body_id000", 5 * NS)
    rest = hip_rest(np.zeros(10))
    np.testing.assert_allclose(out.translation, 0.5 * (rest[1] + rest[2]) + [0, 0, 3], atol=1e-6)
    np.testing.assert_allclose(out.rotation_wxyz, matrix_to_quaternion_np(M), atol=1e-12)
    assert out.joint_names == human_joint_names("id000") and out.joint_positions.shape == (20,)


def test_a_set_without_the_reference_camera_is_counted_and_moves_nothing(humans):
    assert humans.on_body(body(NS, reference="cam1"), now_ns=NS) is None
    assert humans.stats.counters["sets_without_reference"] == 1
    assert "no view of the reference camera 'cam0'" in humans.warnings[0]
    assert "cam1_optical_frame" in humans.warnings[0]
    assert humans.tracked(NS) == []  # nothing tracked from it either


def test_body_keeps_its_id_while_fused_and_gets_a_new_one_after_a_gap_or_a_jump_back(humans):
    ids = [humans.on_body(body(t), now_ns=t).body_id for t in (NS, NS + NS // 2, 2 * NS)]
    assert ids == ["id000"] * 3 and humans.tracked(2 * NS + NS // 2) == ["id000"]
    assert humans.tracked(3 * NS + 1) == []  # not fused for more than lost_after
    assert humans.on_body(body(4 * NS), now_ns=4 * NS).body_id == "id001"
    # the bag starts again: stamps back by more than lost_after, however recent the last body was
    assert humans.on_body(body(NS), now_ns=4 * NS + 1).body_id == "id002"
    assert humans.stats.counters["body_ids"] == 3


def test_default_ids_make_valid_topic_names():
    for _ in range(200):
        body_id = new_body_id()
        assert len(body_id) == 5 and body_id.isalpha() and body_id.islower()


def test_messages_carry_the_outputs(humans):
    out = humans.on_body(body(7 * NS + 5), now_ns=7 * NS)
    tf = convert.tf_msg(out).transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("cam0_optical_frame", "body_id000")
    assert (tf.header.stamp.sec, tf.header.stamp.nanosec) == (7, 5)
    w, x, y, z = out.rotation_wxyz
    assert (tf.transform.rotation.w, tf.transform.rotation.x, tf.transform.rotation.y,
            tf.transform.rotation.z) == pytest.approx((w, x, y, z))
    assert tf.transform.translation.z == pytest.approx(out.translation[2])
    joints = convert.joint_state_msg(out)
    assert list(joints.name) == out.joint_names and list(joints.position) == pytest.approx(list(out.joint_positions))
    ids = convert.ids_msg(["id000"], 7 * NS, "cam0_optical_frame")
    assert list(ids.ids) == ["id000"] and ids.header.frame_id == "cam0_optical_frame"
