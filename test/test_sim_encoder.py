"""The simulated encoder: seeded, SMPLer-X-shaped output, errors caused by what the camera sees."""

import dataclasses

import numpy as np
import pytest

from muc_ros.body import load_body_model
from muc_ros.body.body_io import run_body
from muc_ros.body.skeleton import JOINT_NAMES
from muc_ros.core.backends import create_backend
from muc_ros.geometry.cameras import CROP_SIZE, VIRTUAL_FOCAL, Camera, look_at, virtual_camera
from muc_ros.geometry.types import ImageFrame, InvalidInput, SmplxParams
from muc_ros.sim.dataset import generate_samples
from muc_ros.sim.noise import NoiseModel, draw_view_noise
from muc_ros.sim.observation import observe
from muc_ros.sim.occlusion import joint_occlusion
from muc_ros.sim.scene import make_sequence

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


def test_noise_grows_with_occlusion_distance_and_facing_away(rest_joints):
    model, rng = NoiseModel(gross_prob=0.0, gross_truncation_prob=0.0), np.random.default_rng(0)
    center = rest_joints[J["spine2"]]
    wide = dict(f=250.0)  # the whole body stays in the image
    near_front = observe(rest_joints, [_camera(center + [0, 0, 2.5], center, **wide)])[0]
    far_front = observe(rest_joints, [_camera(center + [0, 0, 8.0], center, **wide)])[0]
    near_back = observe(rest_joints, [_camera(center + [0, 0, -2.5], center, **wide)])[0]
    assert near_front.in_image.all() and far_front.in_image.all()
    s_near = draw_view_noise(near_front, model, rng)
    s_far = draw_view_noise(far_front, model, rng)
    s_back = draw_view_noise(near_back, model, rng)
    assert near_front.face_facing > 0.9 and near_back.face_facing < -0.9
    assert np.all(s_far.pose_sigma >= s_near.pose_sigma) and s_far.pose_sigma.mean() > 1.2 * s_near.pose_sigma.mean()
    assert s_back.pose_sigma[-1] > 3 * s_near.pose_sigma[-1]  # jaw seen from behind
    assert s_back.expression_sigma[0] > 3 * s_near.expression_sigma[0]
    occluded = near_front
    occluded.occlusion = occluded.occlusion.copy()
    occluded.occlusion[J["left_knee"]] = 1.0
    s_occ = draw_view_noise(occluded, model, rng)
    k = J["left_knee"] - 1  # fused index of the knee (body joints start at 1)
    assert s_occ.pose_sigma[k] > 3 * s_near.pose_sigma[k] and s_occ.shrink[k] < 1.0


def test_gross_failures_happen_at_the_configured_rate(rest_joints):
    center = rest_joints[J["spine2"]]
    rng = np.random.default_rng(1)
    for f in (250.0, 900.0):  # whole body in view; legs cut off (truncation raises the rate)
        geom = observe(rest_joints, [_camera(center + [0, 0, 3.0], center, f=f)])[0]
        draws = [draw_view_noise(geom, NoiseModel(gross_prob=0.2), rng) for _ in range(2000)]
        expected = 0.2 + NoiseModel().gross_truncation_prob * geom.truncation
        assert abs(np.mean([d.gross for d in draws]) - expected) < 0.03
    assert geom.truncation > 0.1
    blur_gross = np.mean([d.blur for d in draws if d.gross])
    blur_ok = np.mean([d.blur for d in draws if not d.gross])
    assert blur_gross > blur_ok + 0.3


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
    again = enc2.estimate([frame2])[0]
    assert np.array_equal(again.params.body_pose, sample.views[1].params.body_pose)
    assert np.array_equal(again.task_tokens, sample.views[1].task_tokens)


def test_tokens_do_not_carry_the_noise_levels(body):
    quiet = next(generate_samples(body, 1, 3, seed=4, noise_model=NoiseModel()))
    loud = next(generate_samples(body, 1, 3, seed=4, noise_model=NoiseModel(body_sigma=0.5, hand_sigma=0.7,
                                                                            betas_sigma=1.0, occlusion_gain=9.0)))
    for a, b in zip(quiet.views, loud.views):
        assert np.array_equal(a.task_tokens, b.task_tokens) and np.array_equal(a.hand_tokens, b.hand_tokens)
        assert not np.allclose(a.params.body_pose, b.params.body_pose)
