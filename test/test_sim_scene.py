"""Synthetic scenes: camera-frame parameters are exact, rigs as specified, motion smooth and seeded."""

import numpy as np
import pytest

from muc_ros.body import load_body_model
from muc_ros.body.body_io import run_body
from muc_ros.geometry.cameras import look_at
from muc_ros.sim.poses import BODY_LIMITS, sample_pose
from muc_ros.sim.rig import sample_rig
from muc_ros.sim.scene import make_sequence


@pytest.fixture(scope="module")
def body():
    return load_body_model()


@pytest.fixture(scope="module")
def sequence(body):
    return make_sequence(body, num_cameras=3, seconds=1.0, fps=10.0, seed=5)


def test_camera_frame_parameters_give_the_transformed_mesh(body, sequence):
    gt = sequence.frames[4]
    world_vertices = run_body(body, [gt.world_params]).vertices[0].double().numpy()
    for cam, params in zip(sequence.cameras, gt.camera_params):
        in_camera = run_body(body, [params]).vertices[0].double().numpy()
        assert np.abs(cam.to_camera(world_vertices) - in_camera).max() < 1e-4


def test_rig_distances_intrinsics_and_optical_frame():
    rng = np.random.default_rng(0)
    pelvis = np.array([0.0, 0.0, 0.95])
    for _ in range(20):
        for cam in sample_rig(rng, 4, pelvis):
            horizontal = np.linalg.norm(cam.center[:2] - pelvis[:2])
            assert 2.0 <= horizontal <= 8.0 and 0.3 <= cam.center[2] <= 2.8
            r = cam.world_T_camera[:3, :3]
            assert np.allclose(r.T @ r, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(r), 1.0)
            assert cam.to_camera(pelvis)[2] > 1.0  # the person is in front of every camera
            assert cam.cx == cam.width / 2 and cam.fx > 0


def test_look_at_is_rep103():
    pose = look_at(np.array([5.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]))
    x, y, z = pose[:3, 0], pose[:3, 1], pose[:3, 2]
    assert np.allclose(z, [-1, 0, 0]) and np.allclose(y, [0, 0, -1]) and np.allclose(np.cross(x, y), z)


def test_sampled_poses_respect_the_joint_limits():
    rng = np.random.default_rng(1)
    for _ in range(50):
        pose = sample_pose(rng).body_pose.reshape(21, 3)
        assert np.all(pose >= BODY_LIMITS[..., 0] - 1e-6) and np.all(pose <= BODY_LIMITS[..., 1] + 1e-6)


def test_sequence_is_seeded_and_smooth(body, sequence):
    again = make_sequence(body, num_cameras=3, seconds=1.0, fps=10.0, seed=5)
    other = make_sequence(body, num_cameras=3, seconds=1.0, fps=10.0, seed=6)
    assert np.array_equal(again.frames[3].world_params.body_pose, sequence.frames[3].world_params.body_pose)
    assert not np.allclose(other.frames[3].world_params.body_pose, sequence.frames[3].world_params.body_pose)
    steps = [np.abs(a.world_params.body_pose - b.world_params.body_pose).max()
             for a, b in zip(sequence.frames, sequence.frames[1:])]
    assert max(steps) < 0.6  # at 10 Hz no joint jumps by more than ~35 degrees per frame
    assert [f.stamp_ns for f in sequence.frames[:3]] == [0, 100_000_000, 200_000_000]
