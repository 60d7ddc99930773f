"""The simulated encoder: seeded, SMPLer-X-shaped output, errors caused by what the camera sees."""

import dataclasses

import numpy as np
import pytest
import torch
from compare import assert_close

from muc_ros.body import load_body_model
from muc_ros.body.body_io import run_body
from muc_ros.body.skeleton import JOINT_NAMES
from muc_ros.core.backends import create_backend
from muc_ros.geometry.cameras import CROP_SIZE, VIRTUAL_FOCAL, Camera, look_at, virtual_camera
from muc_ros.geometry.types import ImageFrame, InvalidInput, SmplxParams
from muc_ros.sim.dataset import generate_samples
from muc_ros.fusion.data import FUSED_JOINTS, fused_pose_of
from muc_ros.fusion.symmetry import LIMB_JOINTS, MIRROR_INDEX, mirror_pose
from muc_ros.geometry.rotations import axis_angle_to_matrix, geodesic_angle, matrix_to_axis_angle
from muc_ros.sim.noise import FAILURE_TRUNCATED, LIMBS, NoiseModel, ViewConditions, draw_conditions, draw_view_noise
from muc_ros.sim.observation import observe
from muc_ros.sim.occlusion import joint_occlusion
from muc_ros.sim.scene import make_sequence, rest_pelvis
from muc_ros.sim.tokens import TokenCode, joint_confidence, observe_cues
from muc_ros.sim.views import _global_rotations, simulate_views

J = {n: i for i, n in enumerate(JOINT_NAMES)}


@pytest.fixture(scope="module")
def body():
    return load_body_model()


@pytest.fixture(scope="module")
def rest_joints(body):
    return run_body(body, [SmplxParams()]).skinned_joints[0].double().numpy()


def _camera(position, target, cid="c", f=800.0, w=640, h=480):
    return Camera(cid, w, h, f, f, w / 2, h / 2, look_at(np.asarray(position, float), np.asarray(target, float)))


def test_a_joint_behind_the_torso_is_occluded_only_from_behind(rest_joints):
    joints = rest_joints.copy()
    # put the left wrist 25 cm in front of the chest (model frame: z forward, y up)
    joints[J["left_wrist"]] = joints[J["spine2"]] + np.array([0.0, 0.0, 0.25])
    front = np.array([0.0, joints[J["spine2"], 1], 3.0])
    back = np.array([0.0, joints[J["spine2"], 1], -3.0])
    occ = joint_occlusion(joints, np.stack([front, back]))
    assert occ[0, J["left_wrist"]] == 0.0 and occ[1, J["left_wrist"]] == 1.0
    assert occ[0, J["spine2"]] > 0.5  # and the wrist now hides the chest from the front


CLEAR = ViewConditions(blur=0.0, difficulty=1.0, joint_difficulty=np.ones(52))


def test_noise_grows_with_occlusion_distance_and_facing_away(rest_joints):
    model, rng = NoiseModel(gross_prob=0.0, gross_blur_gain=0.0, gross_truncation_prob=0.0), np.random.default_rng(0)
    center = rest_joints[J["spine2"]]
    wide = dict(f=250.0)  # the whole body stays in the image
    near_front = observe(rest_joints, [_camera(center + [0, 0, 2.5], center, **wide)])[0]
    far_front = observe(rest_joints, [_camera(center + [0, 0, 8.0], center, **wide)])[0]
    near_back = observe(rest_joints, [_camera(center + [0, 0, -2.5], center, **wide)])[0]
    assert near_front.in_image.all() and far_front.in_image.all()
    s_near = draw_view_noise(near_front, CLEAR, model, rng)
    s_far = draw_view_noise(far_front, CLEAR, model, rng)
    s_back = draw_view_noise(near_back, CLEAR, model, rng)
    hard = ViewConditions(blur=0.0, difficulty=2.0, joint_difficulty=np.ones(52))  # hidden: no cue sees it
    assert np.allclose(draw_view_noise(near_front, hard, model, rng).random_sigma, 2 * s_near.random_sigma)
    assert near_front.face_facing > 0.9 and near_back.face_facing < -0.9
    assert np.all(s_far.random_sigma >= s_near.random_sigma)
    assert s_far.random_sigma.mean() > 1.2 * s_near.random_sigma.mean()
    assert s_back.random_sigma[-1] > 3 * s_near.random_sigma[-1]  # jaw seen from behind
    assert s_back.expression_sigma[0] > 3 * s_near.expression_sigma[0]
    occluded = near_front
    occluded.occlusion = occluded.occlusion.copy()
    occluded.occlusion[J["left_knee"]] = 1.0
    s_occ = draw_view_noise(occluded, CLEAR, model, rng)
    k = J["left_knee"] - 1  # fused index of the knee (body joints start at 1)
    assert s_occ.random_sigma[k] > 3 * s_near.random_sigma[k] and s_occ.shrink[k] < 1.0


def test_blur_raises_the_failure_rate_and_is_drawn_before_it(rest_joints):
    center = rest_joints[J["spine2"]]
    rng = np.random.default_rng(1)
    model = NoiseModel(gross_prob=0.1)
    for f in (250.0, 900.0):  # whole body in view; legs cut off (truncation raises the rate)
        geom = observe(rest_joints, [_camera(center + [0, 0, 3.0], center, f=f)])[0]
        truncated = 1.0 - geom.in_image[:22].mean()
        for blur in (0.0, 0.9):
            conditions = ViewConditions(blur=blur, difficulty=1.0, joint_difficulty=np.ones(52))
            draws = [draw_view_noise(geom, conditions, model, rng) for _ in range(1200)]
            expected = 0.1 + model.gross_blur_gain * blur + model.gross_truncation_prob * truncated
            assert abs(np.mean([d.gross for d in draws]) - expected) < 0.045  # 3 standard errors
    assert truncated > 0.1
    # the conditions come from a stream of their own: the failure draws cannot have set the blur
    a = draw_conditions(NoiseModel(gross_prob=0.0), np.random.default_rng(5))
    b = draw_conditions(NoiseModel(gross_prob=0.9, gross_blur_gain=0.9), np.random.default_rng(5))
    assert a.blur == b.blur and a.difficulty == b.difficulty


def test_changing_the_failure_rates_alone_changes_no_cue(body):
    rare = next(generate_samples(body, 1, 4, seed=6, noise_model=NoiseModel(gross_prob=0.0, gross_blur_gain=0.0,
                                                                            limb_flip_rate=0.0, swap_back_rate=0.0)))
    often = next(generate_samples(body, 1, 4, seed=6, noise_model=NoiseModel(gross_prob=1.0, turn_prob=0.5,
                                                                             swap_prob=0.5, limb_flip_rate=0.5)))
    assert not any(n.gross for n in rare.noise) and all(n.gross for n in often.noise)
    for a, b in zip(rare.views, often.views):
        assert np.array_equal(a.task_tokens, b.task_tokens) and np.array_equal(a.hand_tokens, b.hand_tokens)
        assert np.array_equal(a.joint_confidence, b.joint_confidence)
        assert np.array_equal(a.body_box, b.body_box)
        assert not np.allclose(a.params.body_pose, b.params.body_pose)
    # the camera estimate too: only the depth error enters it, and that is not scaled by a failure
    assert all(np.array_equal(a.camera_estimate, b.camera_estimate) for a, b in zip(rare.views, often.views))


def _exact_views(body, model, cameras=2, seed=2):
    sample = next(generate_samples(body, 1, cameras, seed=seed, noise_model=model))
    truth = torch.as_tensor(fused_pose_of(sample.ground_truth.world_params))
    return sample, truth, [torch.as_tensor(fused_pose_of(v.params)) for v in sample.views]


def _angles(a, b):
    return geodesic_angle(a.double(), b.double())


def test_structured_failures_are_the_ones_single_view_estimators_make(body):
    sample, truth, exact = _exact_views(body, NoiseModel.exact())
    seen = [torch.as_tensor(~n.fallback) for n in sample.noise]
    for pose, keep in zip(exact, seen):  # an exact encoder reads every joint it can see
        assert _angles(pose, truth)[keep].max() < 1e-4
    both = [keep & keep[MIRROR_INDEX] for keep in seen]  # the joint and its partner seen
    swapped = _exact_views(body, NoiseModel.exact(gross_prob=1.0, swap_prob=1.0))[2]
    turned_sample, _, turned = _exact_views(body, NoiseModel.exact(gross_prob=1.0, turn_prob=1.0))
    for pose, keep, ok in zip(swapped, both, exact):
        assert _angles(pose, mirror_pose(ok, limbs_only=True))[keep].max() < 1e-4
        assert _angles(pose, ok)[LIMB_JOINTS].max() > 0.05  # a real change of the limbs
    for pose, keep, ok in zip(turned, both, exact):
        assert _angles(pose, mirror_pose(ok))[keep].max() < 1e-4
    # the turned body is reflected in depth: root S_camera R S_body (S: reflections of z and of x)
    reflect_z, reflect_x = torch.diag(torch.tensor([1.0, 1.0, -1.0])), torch.diag(torch.tensor([-1.0, 1.0, 1.0]))
    for view, truth_cam in zip(turned_sample.views, turned_sample.ground_truth.camera_params):
        expected = reflect_z @ axis_angle_to_matrix(torch.as_tensor(truth_cam.global_orient)) @ reflect_x
        assert torch.allclose(axis_angle_to_matrix(torch.as_tensor(view.params.global_orient)), expected, atol=1e-5)
    flipped = _exact_views(body, NoiseModel.exact(limb_flip_rate=1.0))[2]
    limbs = [J[a] - 1 for a, _ in LIMBS]
    others = [k for k in range(52) if k not in limbs]
    for pose, ok in zip(flipped, exact):
        assert _angles(pose, ok)[limbs].sum() > 0.01 and _angles(pose, ok)[others].max() < 1e-5


def test_truncated_joints_fall_back_to_the_rest_pose(rest_joints):
    center = rest_joints[J["spine2"]]
    geom = observe(rest_joints, [_camera(center + [0, 0, 3.0], center, f=1400.0)])[0]  # a close-up
    noise = draw_view_noise(geom, CLEAR, NoiseModel(), np.random.default_rng(0))
    knee = J["left_knee"] - 1  # its child, the ankle, is out of the image
    assert not geom.in_image[J["left_ankle"]] and noise.fallback[knee] and not noise.fallback[J["spine3"] - 1]
    assert noise.random_sigma[knee] == NoiseModel().prior_sigma and noise.failure & FAILURE_TRUNCATED


def test_errors_are_larger_along_the_camera_ray(body):
    model = NoiseModel.exact(body_sigma=0.05)
    sample = next(generate_samples(body, 1, 1, seed=3, noise_model=model))
    world = sample.ground_truth.world_params
    joints = run_body(body, [world]).skinned_joints[0].double().numpy()
    pelvis = rest_pelvis(body, world.betas)
    g = _global_rotations(sample.ground_truth.camera_params)[0, FUSED_JOINTS[:21]]  # joints' orientations in the camera
    true = axis_angle_to_matrix(torch.as_tensor(fused_pose_of(world)[:21], dtype=torch.float64))
    errors = []
    for seed in range(30):  # the same view, other error draws
        (view, noise), = simulate_views(world, joints, pelvis, sample.cameras, 0, seed, model, TokenCode())
        est = axis_angle_to_matrix(torch.as_tensor(fused_pose_of(view.params)[:21], dtype=torch.float64))
        local = matrix_to_axis_angle(true.transpose(-1, -2) @ est)  # R_true^T R_est = R(G^T e)
        errors.append(((g @ local[..., None])[..., 0])[torch.as_tensor(~noise.fallback[:21])])  # e, camera frame
    spread = torch.cat(errors).std(0)
    assert spread[0] > 1.5 * spread[2] and spread[1] > 1.5 * spread[2]  # x, y (moving along the ray) vs z


def test_the_shared_bias_is_the_same_in_every_view_and_follows_the_pose(body):
    model = NoiseModel.exact(shared_body_sigma=0.1, shared_hand_sigma=0.1, shared_face_sigma=0.1)
    sample, truth, views = _exact_views(body, model, cameras=3)
    inside = torch.as_tensor(~np.any([n.fallback for n in sample.noise], 0))
    assert _angles(views[0], truth)[inside].mean() > 0.02
    for other in views[1:]:
        assert _angles(other, views[0])[inside].max() < 1e-4
    other_pose = _exact_views(body, model, cameras=3, seed=9)
    assert not torch.allclose(other_pose[2][0] - other_pose[1], views[0] - truth, atol=1e-3)


def test_confidence_is_computed_from_what_the_image_shows(rest_joints):
    center = rest_joints[J["spine2"]]
    geom = observe(rest_joints, [_camera(center + [0, 0, 3.0], center, f=1400.0)])[0]
    cues = observe_cues(geom, 0.0, np.random.default_rng(0))
    conf = joint_confidence(cues)
    assert conf.shape == (55,) and conf.dtype == np.float32 and 0.0 <= conf.min() and conf.max() <= 1.0
    assert conf[J["left_ankle"]] == 0.0 and conf[J["spine2"]] > 0.2  # outside the image: no confidence
    blurred = joint_confidence(observe_cues(geom, 0.9, np.random.default_rng(0)))
    assert blurred[J["spine2"]] < conf[J["spine2"]]


def test_virtual_camera_matches_the_smplerx_crop_model():
    cam = _camera([0, -4, 1], [0, 0, 1], f=1000.0)
    pelvis = np.array([0.1, -0.2, 4.0])
    uv = cam.project(pelvis)
    box = np.array([uv[0] - 150, uv[1] - 200, uv[0] + 150, uv[1] + 200], np.float32)  # 300 x 400: crop height 400
    tx, ty, tz = virtual_camera(pelvis, box, cam)
    assert np.isclose(tz, VIRTUAL_FOCAL * 4.0 * 400 / (1000.0 * CROP_SIZE[1]), rtol=1e-5)
    assert abs(tx) < 1e-4 and abs(ty) < 1e-4  # the pelvis sits at the crop centre = the principal point


def test_encoder_is_deterministic_and_reproduces_the_dataset(body):
    seq = make_sequence(body, num_cameras=2, seconds=0.2, fps=10.0, seed=3)
    enc = create_backend("simulated", seed=11, body_model=body,
                         intrinsics={c.camera_id: c.intrinsics for c in seq.cameras})
    cam = seq.cameras[1]
    frame = ImageFrame(seq.frames[1].stamp_ns, cam.camera_id, "cam1_optical_frame",
                       np.zeros((cam.height, cam.width, 3), np.uint8), ground_truth=seq.frames[1])
    a, b = enc.estimate([frame])[0], enc.estimate([frame])[0]
    assert np.array_equal(a.task_tokens, b.task_tokens) and np.array_equal(a.params.body_pose, b.params.body_pose)
    assert a.frame_id == "cam1_optical_frame" and a.encoder_name == "simulated"
    assert {k: tuple(getattr(a, k).shape) for k in ("task_tokens", "hand_tokens")} == enc.token_shapes
    later = enc.estimate([dataclasses.replace(frame, stamp_ns=frame.stamp_ns + 1)])[0]
    assert not np.array_equal(later.params.body_pose, a.params.body_pose)
    a.validated()  # every field has the message's size and is finite
    with pytest.raises(InvalidInput, match="ground_truth"):
        enc.estimate([dataclasses.replace(frame, ground_truth=None)])
    with pytest.raises(InvalidInput, match="no camera"):
        enc.estimate([dataclasses.replace(frame, camera_id="cam9")])
    # the dataset generator and the encoder agree view for view
    sample = next(generate_samples(body, 1, 2, seed=11))
    enc2 = create_backend("simulated", seed=11, body_model=body,
                          intrinsics={c.camera_id: c.intrinsics for c in sample.cameras})
    cam = sample.cameras[1]
    frame2 = ImageFrame(sample.ground_truth.stamp_ns, cam.camera_id, "x", np.zeros((cam.height, cam.width, 3), np.uint8),
                        ground_truth=sample.ground_truth)
    again = enc2.estimate([frame2])[0]  # one view here, the sample's views in one batch: equal to float rounding
    assert_close(again.params, sample.views[1].params, "params")
    assert_close(again.task_tokens, sample.views[1].task_tokens, "task_tokens")


def test_tokens_do_not_carry_the_noise_levels(body):
    quiet = next(generate_samples(body, 1, 3, seed=4, noise_model=NoiseModel()))
    loud = next(generate_samples(body, 1, 3, seed=4, noise_model=NoiseModel(
        body_sigma=0.5, hand_sigma=0.7, betas_sigma=1.0, occlusion_gain=9.0, view_difficulty_sigma=1.0,
        joint_difficulty_sigma=1.0, depth_ambiguity=4.0, shared_body_sigma=0.3)))
    for a, b in zip(quiet.views, loud.views):
        assert np.array_equal(a.task_tokens, b.task_tokens) and np.array_equal(a.hand_tokens, b.hand_tokens)
        assert np.array_equal(a.joint_confidence, b.joint_confidence)
        assert not np.allclose(a.params.body_pose, b.params.body_pose)
