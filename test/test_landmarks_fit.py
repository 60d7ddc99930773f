"""The landmark backend after the detector: skeleton, fit (pose and translation) and message, on the embedded body.

Landmarks come from the simulator's landmark view model (muc_ros.sim.landmark_views), the same
code path the backend runs after MediaPipe; with LandmarkNoise.clean() it is a perfect detector,
which isolates the fit's own error.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.body.body_io import run_body
from muc_ros.encoder.landmarks.estimator import LandmarkEstimator, ViewInput
from muc_ros.encoder.landmarks.hands import hand_pose_limits
from muc_ros.encoder.landmarks.skeleton import LandmarkSkeleton
from muc_ros.encoder.landmarks.tokens import token_shapes
from muc_ros.encoder.landmarks.topology import SMPLX_JOINT_OF_LANDMARK, body_pose_limits
from muc_ros.eval.metrics import pa_mpjpe
from muc_ros.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from muc_ros.sim.landmark_views import LandmarkNoise, LandmarkViewModel, synthetic_landmarks
from muc_ros.sim.poses import sample_body_pose, sample_hand_pose
from muc_ros.sim.rig import sample_rig
from muc_ros.sim.scene import PELVIS_HEIGHT_M, params_in_cameras, rest_pelvis, world_params

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model():
    return load_body_model()


def scene(model, seed: int, num_cameras: int = 3, random_shape: bool = False, hands_and_jaw: bool = False):
    """A random pose seen by a random rig: world params, 127 + 55 world joints, cameras, pelvis_rest.
    hands_and_jaw: random finger poses and jaw opening (else flat hands, closed jaw)."""
    rng = np.random.default_rng([seed, 7])
    betas = np.clip(rng.normal(0, 1, 10), -2, 2).astype(np.float32) if random_shape else np.zeros(10, np.float32)
    jaw = np.array([rng.uniform(0.0, 0.4) if hands_and_jaw else 0.0, 0.0, 0.0], np.float32)
    hands = {f"{side}_hand_pose": sample_hand_pose(rng, side) if hands_and_jaw else np.zeros(45, np.float32)
             for side in ("left", "right")}
    pose = {"body_pose": sample_body_pose(rng), **hands, "jaw_pose": jaw, "betas": betas,
            "expression": np.zeros(10, np.float32), "yaw": rng.uniform(-np.pi, np.pi)}
    pelvis = rest_pelvis(model, betas)
    world = world_params(pose, pelvis)
    out = run_body(model, [world])
    pelvis_world = np.array([*(world.transl[:2] + pelvis[:2]), PELVIS_HEIGHT_M])
    cameras = sample_rig(rng, num_cameras, pelvis_world, closeup_prob=0.0)
    return world, out.joints[0].double().numpy(), out.skinned_joints[0].double().numpy(), cameras, pelvis


def body_joints(model, params) -> np.ndarray:
    """(N, 22, 3) skinned root + body joints of a list of SmplxParams."""
    return run_body(model, params).skinned_joints[:, :22].double().numpy()


def pa_mpjpe_mm(model, fitted, truth) -> np.ndarray:
    """(N,) PA-MPJPE in mm of the fitted vs true SmplxParams (22 body joints)."""
    return pa_mpjpe(run_body(model, fitted).skinned_joints, run_body(model, truth).skinned_joints).numpy()


def test_skeleton_reproduces_the_body_models_landmarks(model):
    skeleton = LandmarkSkeleton.from_body_model(model)
    rng = np.random.default_rng(0)
    pose = torch.as_tensor(np.stack([sample_body_pose(rng) for _ in range(8)]))
    orient = torch.as_tensor(rng.normal(0, 1, (8, 3)), dtype=torch.float32)
    local = axis_angle_to_matrix(torch.cat([orient[:, None], pose.reshape(8, 21, 3)], 1))
    points, joints, _ = skeleton.forward_kinematics(local)
    out = model(global_orient=orient, body_pose=pose)
    truth = out.joints[:, torch.as_tensor(SMPLX_JOINT_OF_LANDMARK)]
    err = (points - truth).norm(dim=-1)
    skinned = torch.as_tensor(SMPLX_JOINT_OF_LANDMARK < 55)
    assert torch.allclose(joints, out.skinned_joints[:, :22], atol=1e-5)
    assert float(err[:, skinned].max()) < 1e-5
    # vertex landmarks (face, heels, toes, thumb) ride rigidly on one joint: blend skinning moves them a little
    print(f"vertex-landmark drift of the rigid skeleton: mean {1e3 * float(err[:, ~skinned].mean()):.1f} mm, "
          f"max {1e3 * float(err[:, ~skinned].max()):.1f} mm")
    assert float(err[:, ~skinned].max()) < 0.03


def test_fit_recovers_the_pose_from_perfect_landmarks(model):
    """Neutral shape, perfect detector: what remains is the fit's own error (prior, unobservable twist)."""
    views_model = LandmarkViewModel(model, LandmarkNoise.clean())
    errors, transl_errors = [], []
    for seed in range(6):
        world, joints, skinned, cameras, pelvis = scene(model, seed)
        estimates = views_model.simulate(joints, skinned, cameras, 0, np.random.default_rng(seed))
        truth = params_in_cameras(world, pelvis, cameras)
        errors += list(pa_mpjpe_mm(model, [e.params for e in estimates], truth))
        fitted, true = body_joints(model, [e.params for e in estimates]), body_joints(model, truth)
        transl_errors += [float(np.linalg.norm(f[0] - t[0])) for f, t in zip(fitted, true)]
    print(f"perfect landmarks, {len(errors)} views: PA-MPJPE {np.mean(errors):.1f} mm (max {max(errors):.1f}), "
          f"root position error {1e3 * np.mean(transl_errors):.1f} mm")
    assert np.mean(errors) < 10.0
    assert max(errors) < 20.0
    assert np.mean(transl_errors) < 0.03


def test_hands_and_jaw_from_perfect_landmarks_through_the_estimator(model):
    """Perfect detector (every hand and face in view found): the estimator's hand poses and jaw.
    Measured over 8 scenes x 3 cameras: finger-joint angle error 4.1 deg mean (48 hands), jaw |error|
    0.031 rad (16 faces; the face rig assumes the neck and head at rest, posed necks bend the face)."""
    views_model = LandmarkViewModel(model, LandmarkNoise.clean())
    hand_err, jaw_err = [], []
    for seed in range(8):
        world, joints, skinned, cameras, pelvis = scene(model, 100 + seed, hands_and_jaw=True)
        for e in views_model.simulate(joints, skinned, cameras, 0, np.random.default_rng(seed)):
            if e is None:
                continue
            for k, side in enumerate(("left", "right")):
                if e.hand_tokens[k, 14]:
                    fitted, true = (axis_angle_to_matrix(torch.as_tensor(getattr(p, f"{side}_hand_pose"))
                                                         .reshape(15, 3)) for p in (e.params, world))
                    hand_err.append(float(matrix_to_axis_angle(fitted.transpose(1, 2) @ true).norm(dim=-1).mean()))
            if e.task_tokens[3, 14]:
                jaw_err.append(abs(float(e.params.jaw_pose[0] - world.jaw_pose[0])))
    print(f"perfect landmarks: {len(hand_err)} hands, finger-joint angle error "
          f"{np.degrees(np.mean(hand_err)):.1f} deg; "
          f"{len(jaw_err)} faces, jaw |error| {np.mean(jaw_err):.3f} rad")
    assert len(hand_err) >= 16 and len(jaw_err) >= 6
    assert np.degrees(np.mean(hand_err)) < 6.0
    assert np.mean(jaw_err) < 0.05


def test_the_face_mesh_turns_the_head(model):
    """Noisy simulated views whose face was estimated: the head's rotation comes from the face mesh.
    Measured: 2.3 deg mean error of the head's global rotation over 11 views (the pose landmarks
    alone: 15 deg on 25 such views)."""
    estimator = LandmarkEstimator(model, warm_start=False)

    def head(params) -> torch.Tensor:
        local = np.concatenate([params.global_orient[None], params.body_pose.reshape(21, 3)])
        return estimator.skeleton.forward_kinematics(axis_angle_to_matrix(torch.as_tensor(local)[None]))[2][0, 15]

    errors = []
    for seed in range(12):
        world, joints, skinned, cameras, pelvis = scene(model, 300 + seed, hands_and_jaw=True)
        estimator.intrinsics = {c.camera_id: c.intrinsics for c in cameras}
        landmarks = synthetic_landmarks(joints, skinned, cameras, LandmarkNoise(), np.random.default_rng(seed))
        views = [ViewInput(0, c.camera_id, "f", lm) for c, lm in zip(cameras, landmarks)]
        for e, truth in zip(estimator.estimate(views), params_in_cameras(world, pelvis, cameras)):
            if e is not None and e.task_tokens[3, 14]:
                assert e.task_tokens[6 + 15, 14] == 1.0  # the head's joint token says where it came from
                turn = head(e.params).T @ head(truth)
                errors.append(float(torch.acos(((turn.trace() - 1) / 2).clamp(-1.0, 1.0))))
    print(f"head rotation from the face mesh, {len(errors)} views: {np.degrees(np.mean(errors)):.1f} deg mean error")
    assert len(errors) >= 6
    assert np.degrees(np.mean(errors)) < 5.0


def test_fit_is_deterministic_and_warm_starts_per_camera(model):
    world, joints, skinned, cameras, _ = scene(model, 11, num_cameras=1)
    lm = synthetic_landmarks(joints, skinned, cameras, LandmarkNoise(), np.random.default_rng(3))[0]
    first = LandmarkEstimator(model).estimate([ViewInput(10, "cam0", "f", lm)])[0]
    estimator = LandmarkEstimator(model)
    again = estimator.estimate([ViewInput(10, "cam0", "f", lm)])[0]
    for name in ("global_orient", "body_pose", "transl"):
        assert np.array_equal(getattr(first.params, name), getattr(again.params, name))
    assert np.array_equal(first.task_tokens, again.task_tokens)
    # the next frame 33 ms later starts from this one (token flag), a frame after a long gap does not
    warm = estimator.estimate([ViewInput(10 + 33_000_000, "cam0", "f", lm)])[0]
    assert warm.task_tokens[1, 9] == 1.0 and first.task_tokens[1, 9] == 0.0
    cold = estimator.estimate([ViewInput(10 + 5_000_000_000, "cam0", "f", lm)])[0]
    assert cold.task_tokens[1, 9] == 0.0
    fitted = body_joints(model, [first.params, warm.params])
    fitted = fitted - fitted[:, :1]
    assert np.abs(fitted[0] - fitted[1]).max() < 0.025  # the warm start lands on (nearly) the same posed body


def test_fit_respects_joint_limits_and_flags_what_it_estimated(model):
    world, joints, skinned, cameras, _ = scene(model, 5, num_cameras=4)
    estimates = LandmarkViewModel(model).simulate(joints, skinned, cameras, 0, np.random.default_rng(1))
    lo, hi = body_pose_limits()
    hand_rows = {"left": (25, 40), "right": (40, 55)}
    for e in estimates:
        v = e.validated()
        assert v.task_tokens.shape == token_shapes()["task_tokens"]
        assert v.hand_tokens.shape == token_shapes()["hand_tokens"]
        assert np.all(v.params.body_pose > lo - 0.15) and np.all(v.params.body_pose < hi + 0.15)
        assert not v.params.betas.any() and np.all(v.joint_confidence[23:25] == 0.0)  # eyes, shape: never estimated
        assert np.all((v.joint_confidence >= 0.0) & (v.joint_confidence <= 1.0))
        for k, side in enumerate(("left", "right")):
            estimated = bool(v.hand_tokens[k, 14])
            assert np.array_equal(v.hand_tokens[k], v.task_tokens[4 + k])
            assert estimated == bool(getattr(v.params, f"{side}_hand_pose").any())
            assert estimated == bool(np.all(v.joint_confidence[slice(*hand_rows[side])] > 0))
            hlo, hhi = hand_pose_limits(side)
            assert np.all(getattr(v.params, f"{side}_hand_pose") > hlo - 0.15)
            assert np.all(getattr(v.params, f"{side}_hand_pose") < hhi + 0.15)
        face = bool(v.task_tokens[3, 14])
        assert face == bool(v.params.jaw_pose.any()) == bool(v.params.expression.any()) == (v.joint_confidence[22] > 0)
        assert v.encoder_name == "landmarks"


def test_camera_translation_reprojects_the_body(model):
    """With the camera's intrinsics given, the fitted body's joints land on the true joints' pixels."""
    world, joints, skinned, cameras, pelvis = scene(model, 21, num_cameras=3)
    views_model = LandmarkViewModel(model, LandmarkNoise.clean())
    estimates = views_model.simulate(joints, skinned, cameras, 0, np.random.default_rng(0))
    fitted = body_joints(model, [e.params for e in estimates])
    for cam, f, e in zip(cameras, fitted, estimates):
        true_px = cam.project(cam.to_camera(skinned[:22]))
        err_px = np.linalg.norm(cam.project(f) - true_px, axis=1)
        box = e.body_box
        assert np.median(err_px) < 0.03 * max(box[2] - box[0], box[3] - box[1]), (cam.camera_id, np.median(err_px))
        assert e.camera_estimate[2] > 0


def test_too_few_landmarks_in_the_image_gives_no_estimate(model):
    world, joints, skinned, cameras, _ = scene(model, 2, num_cameras=1)
    lm = synthetic_landmarks(joints, skinned, cameras, LandmarkNoise.clean(), np.random.default_rng(0))[0]
    lm.presence[:] = 0.0
    assert LandmarkEstimator(model).estimate([ViewInput(0, "cam0", "f", lm)]) == [None]
    lm.world[0, 0] = np.nan
    with pytest.raises(ValueError, match="world"):
        LandmarkEstimator(model).estimate([ViewInput(0, "cam0", "f", lm)])


def test_landmark_view_model_feeds_the_fusion_training_data(model):
    from muc_ros.fusion.data import tensors_from_samples
    from muc_ros.sim.dataset import generate_samples

    samples = list(generate_samples(model, 3, 3, seed=4, view_model=LandmarkViewModel(model)))
    assert samples and all(s.noise is None and 1 <= len(s.views) <= 3 for s in samples)
    data = tensors_from_samples(samples, model, 3, token_shapes()).data
    assert tuple(data["task_tokens"].shape[2:]) == token_shapes()["task_tokens"]
    assert "sigma_pose" not in data  # no oracle noise levels for landmark views
    again = list(generate_samples(model, 3, 3, seed=4, view_model=LandmarkViewModel(model)))
    assert np.array_equal(samples[0].views[0].task_tokens, again[0].views[0].task_tokens)
