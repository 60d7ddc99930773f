"""REP-155 frames and human_description joint states from SMPL-X (muc_ros.geometry.hri)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.geometry.hri import (M, _rot, body_frame, euler_intrinsic, hips_mid_point, human_joint_names,
                                  human_joint_positions, twist)
from muc_ros.geometry.rotations import axis_angle_to_matrix_np, matrix_to_axis_angle_np, matrix_to_quaternion_np

NAMES = human_joint_names("b1")


def angles(body_pose) -> dict:
    return {name[:-3]: value for name, value in zip(NAMES, human_joint_positions(body_pose))}


def pose_with(**joints) -> np.ndarray:
    """(21, 3) body_pose with SMPL-X joint k (1-based) set to the given axis-angle."""
    pose = np.zeros((21, 3))
    for index, value in joints.items():
        pose[int(index[1:]) - 1] = value
    return pose


@pytest.mark.parametrize("axes", [(2, 0, 2), (2, 0, 1), (0, 2, 1), (1, 2, 1)])
def test_euler_decomposition_round_trips_and_survives_gimbal_lock(axes):
    rng = np.random.default_rng(3)
    for _ in range(100):
        a = rng.uniform(-1.4, 1.4, 3)
        if axes[0] == axes[2]:
            a[1] = rng.uniform(0.05, 3.0)
        r = _rot(axes[0], a[0]) @ _rot(axes[1], a[1]) @ _rot(axes[2], a[2])
        np.testing.assert_allclose(euler_intrinsic(r, axes), a, atol=1e-9)
    locked = _rot(axes[0], 0.3) @ _rot(axes[1], 0.0 if axes[0] == axes[2] else math.pi / 2) @ _rot(axes[2], 0.2)
    b = euler_intrinsic(locked, axes)
    np.testing.assert_allclose(_rot(axes[0], b[0]) @ _rot(axes[1], b[1]) @ _rot(axes[2], b[2]), locked, atol=1e-9)


def test_twist_about_an_axis_ignores_the_swing():
    for axis in (0, 1, 2):
        assert twist(_rot(axis, 0.7), axis) == pytest.approx(0.7)
        assert twist(_rot(axis, -2.0), axis) == pytest.approx(-2.0)
        assert twist(_rot((axis + 1) % 3, 0.9), axis) == pytest.approx(0.0, abs=1e-12)
    # a swing after the twist leaves the twist angle as the quaternion's (w >= 0) says
    r = _rot(1, 0.5) @ _rot(0, 0.4)
    w, x, y, z = matrix_to_quaternion_np(r)
    assert twist(r, 1) == pytest.approx(2 * np.arctan2(y, w))


def test_names_follow_human_description_with_the_body_id():
    assert len(NAMES) == 20 and len(set(NAMES)) == 20
    assert {"waist_b1", "l_p_shoulder_b1", "r_elbow_b1", "l_knee_b1", "p_head_b1"} <= set(NAMES)


def test_smplx_rest_pose_is_the_t_pose_of_the_urdf():
    a = angles(np.zeros((21, 3)))
    # both arms lifted sideways by 90 degrees about their p_shoulder axis; everything else at rest
    assert a["l_p_shoulder"] == pytest.approx(math.pi / 2) and a["r_p_shoulder"] == pytest.approx(math.pi / 2)
    rest = {k: v for k, v in a.items() if not k.endswith("p_shoulder")}
    np.testing.assert_allclose(list(rest.values()), 0.0, atol=1e-9)


def test_bending_knees_elbows_and_waist_reads_with_the_urdf_signs():
    # SMPL-X: +x (the body's left) rotation bends a knee backwards; the URDF's knee (axis -y) bends < 0
    a = angles(pose_with(j4=[0.5, 0, 0], j5=[0.5, 0, 0]))
    assert a["l_knee"] == pytest.approx(-0.5) and a["r_knee"] == pytest.approx(-0.5)
    # left forearm swung forward (SMPL-X: about -y for the left, +y for the right): elbow (axis -y) > 0
    a = angles(pose_with(j18=[0, -0.8, 0], j19=[0, 0.8, 0]))
    assert a["l_elbow"] == pytest.approx(0.8) and a["r_elbow"] == pytest.approx(0.8)
    # leaning forward over the three spine joints: a pitch about the body's +y, the waist's axis
    a = angles(pose_with(j3=[0.1, 0, 0], j6=[0.1, 0, 0], j9=[0.1, 0, 0]))
    assert a["waist"] == pytest.approx(0.3)


def test_a_mirrored_arm_pose_reads_the_same_on_both_sides():
    rng = np.random.default_rng(5)
    left = rng.uniform(-0.6, 0.6, 3)
    mirrored = left * np.array([1.0, -1.0, -1.0])  # SMPL-X mirror (x -> -x) of an axis-angle
    a = angles(pose_with(j16=left, j17=mirrored))
    for joint in ("y_shoulder", "p_shoulder", "r_shoulder"):
        assert a[f"l_{joint}"] == pytest.approx(a[f"r_{joint}"], abs=1e-9), joint


def test_urdf_forward_kinematics_of_the_angles_gives_the_smplx_arm_direction():
    """Independent check: chain the URDF's joint rotations (human-tpl.xacro) and compare the upper arm's
    direction with SMPL-X's (rest direction +y for the left arm, rotated by collar and shoulder)."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        pose = pose_with(j13=rng.uniform(-0.3, 0.3, 3), j16=rng.uniform(-1.0, 1.0, 3))
        a = angles(pose)
        urdf = _rot(2, -a["l_y_shoulder"]) @ _rot(0, a["l_p_shoulder"]) @ _rot(2, a["l_r_shoulder"])
        smplx = M.T @ axis_angle_to_matrix_np(pose[12]) @ axis_angle_to_matrix_np(pose[15]) @ M
        np.testing.assert_allclose(urdf @ [0, 0, -1], smplx @ [0, 1, 0], atol=1e-9)


def test_body_frame_at_the_hips_with_x_forward_and_z_up():
    model = load_body_model()
    rng = np.random.default_rng(11)
    betas = rng.normal(0, 1, 10).astype(np.float32)
    orient, transl = rng.uniform(-1, 1, 3), np.array([0.2, -0.1, 3.0])
    out = model(global_orient=torch.tensor(orient[None], dtype=torch.float32), betas=torch.tensor(betas[None]),
                transl=torch.tensor(transl[None], dtype=torch.float32))
    joints = out.joints[0].numpy().astype(np.float64)
    rest = (model.j_template + (torch.tensor(betas) @ model.j_shape_dirs[:10]).reshape(-1, 3))[:3].numpy()
    root = axis_angle_to_matrix_np(orient)
    mid = hips_mid_point(root, transl, rest)
    np.testing.assert_allclose(mid, 0.5 * (joints[1] + joints[2]), atol=1e-5)
    rotation, origin = body_frame(root, mid)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    up = joints[15] - joints[0]  # pelvis to head: along the frame's z
    assert np.dot(rotation[:, 2], up / np.linalg.norm(up)) > 0.9
    left = joints[1] - joints[2]  # right hip to left hip: along the frame's y
    assert np.dot(rotation[:, 1], left / np.linalg.norm(left)) > 0.9
    np.testing.assert_allclose(matrix_to_axis_angle_np(rotation @ M.T), orient, atol=1e-9)
    np.testing.assert_array_equal(origin, mid)
