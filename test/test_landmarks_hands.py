"""The hand fit of the landmark backend (hands.py, parts.py) on synthetic MediaPipe hand landmarks.

The landmarks are the body layer's own hand points (wrist, finger joints, fingertips) for known hand
poses, turned into the camera axes and scaled to pixels as MediaPipe reports them, so the answer is
known exactly; the fit runs through the same code path as on MediaPipe's output.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.encoder.landmarks.detector import PoseLandmarks
from muc_ros.encoder.landmarks.hands import (
    HAND_SIDES,
    MEDIAPIPE_FINGERS,
    HandFitter,
    hand_pose_limits,
    smplx_points_of_hand,
)
from muc_ros.encoder.landmarks.parts import MAX_HAND_RESIDUAL_RAD, PartFitter
from muc_ros.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from muc_ros.sim.poses import sample_body_pose, sample_hand_pose

torch.set_num_threads(1)

# camera axes (x right, y down, z forward) from the body model frame (y up, z forward)
CAMERA_FROM_MODEL = torch.tensor([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


@pytest.fixture(scope="module")
def model():
    return load_body_model()


@pytest.fixture(scope="module")
def fitter(model):
    return HandFitter(model)


def hand_landmarks(model, side: str, hand_pose: torch.Tensor, seed: int, noise_m: float = 0.0) -> torch.Tensor:
    """(B, 21, 3) MediaPipe-style landmarks (pixels, ~1000 px per metre) of `side` hands with
    hand_pose (B, 45), on random bodies turned randomly in front of the camera."""
    rng = np.random.default_rng(seed)
    batch = hand_pose.shape[0]
    body = torch.as_tensor(np.stack([sample_body_pose(rng) for _ in range(batch)]))
    orient = torch.as_tensor(rng.normal(0.0, 1.0, (batch, 3)), dtype=torch.float32)
    out = model(global_orient=orient, body_pose=body, **{f"{side}_hand_pose": hand_pose})
    points = out.joints[:, torch.as_tensor(smplx_points_of_hand(side))]
    points = points + torch.as_tensor(rng.normal(0.0, noise_m, points.shape), dtype=torch.float32)
    return 1000.0 * (points - points[:, :1]) @ CAMERA_FROM_MODEL.T + torch.tensor([320.0, 240.0, 0.0])


def joint_angle_error(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, 15) angle (radians) between the 15 finger joints' rotations of hand poses a, b (B, 45)."""
    ra, rb = (axis_angle_to_matrix(x.reshape(-1, 15, 3)) for x in (a, b))
    return matrix_to_axis_angle(ra.transpose(-1, -2) @ rb).norm(dim=-1)


def random_hands(side: str, n: int, seed: int) -> torch.Tensor:
    rng = np.random.default_rng([seed, 99])
    return torch.as_tensor(np.stack([sample_hand_pose(rng, side) for _ in range(n)]))


def test_hand_landmarks_sit_on_the_matching_smplx_joints(model):
    names = model.joint_names
    for side in HAND_SIDES:
        points = smplx_points_of_hand(side)
        assert names[points[0]] == f"{side}_wrist"
        for f, finger in enumerate(MEDIAPIPE_FINGERS):
            assert [names[j] for j in points[1 + 4 * f:4 + 4 * f]] == [f"{side}_{finger}{k}" for k in (1, 2, 3)]
        # fingertips (vertex joints 66-75) lie beyond the finger's last joint, along the finger
        rest = model().joints[0]
        for f in range(5):
            mcp, dip, tip = rest[points[1 + 4 * f]], rest[points[3 + 4 * f]], rest[points[4 + 4 * f]]
            assert float(torch.dot(tip - dip, dip - mcp)) > 0.0


def test_fit_recovers_finger_curl_from_perfect_landmarks(model, fitter):
    """Measured: mean finger-joint angle error 2.8 degrees (both sides, 24 random hands each); what
    remains is each bone's twist about itself, which bone directions cannot see, held by the prior."""
    errors, curl_errors = [], []
    for side in HAND_SIDES:
        truth = random_hands(side, 24, 1)
        fit = fitter.fit(hand_landmarks(model, side, truth, seed=2), [side] * 24)
        errors.append(joint_angle_error(fit.hand_pose, truth))
        curl = (fit.hand_pose.reshape(-1, 5, 3, 3) - truth.reshape(-1, 5, 3, 3))[:, :4, :, 2]  # index..ring, about z
        curl_errors.append(curl.abs())
        assert float(fit.residual_rad.max()) < 0.05
    mean_deg, curl_deg = np.degrees(float(torch.cat(errors).mean())), np.degrees(float(torch.cat(curl_errors).mean()))
    print(f"perfect hand landmarks: finger-joint angle error {mean_deg:.1f} deg, "
          f"curl component error {curl_deg:.1f} deg")
    assert mean_deg < 5.0
    assert curl_deg < 4.0


def test_fit_with_noisy_landmarks_and_limits(model, fitter):
    """3 mm noise per landmark (~10 % of a finger segment): measured 12.9 degrees mean joint error."""
    side = "right"
    truth = random_hands(side, 32, 3)
    fit = fitter.fit(hand_landmarks(model, side, truth, seed=4, noise_m=0.003), [side] * 32)
    mean_deg = np.degrees(float(joint_angle_error(fit.hand_pose, truth).mean()))
    print(f"3 mm noisy hand landmarks: finger-joint angle error {mean_deg:.1f} deg")
    assert mean_deg < 18.0
    lo, hi = hand_pose_limits(side)
    assert np.all(fit.hand_pose.numpy() > lo - 0.1) and np.all(fit.hand_pose.numpy() < hi + 0.1)


def test_a_hand_fitted_as_the_other_side_does_not_fit(model, fitter):
    """The mirror check: a posed right hand's landmarks are no rotation of a left hand."""
    truth = random_hands("right", 16, 5)
    obs = hand_landmarks(model, "right", truth, seed=6)
    right = fitter.fit(obs, ["right"] * 16).residual_rad
    as_left = fitter.fit(obs, ["left"] * 16).residual_rad
    print(f"residual as the right hand {float(right.mean()):.3f} rad, as the left hand {float(as_left.mean()):.3f} rad")
    assert float(as_left.mean()) > 10.0 * float(right.mean())
    assert float(as_left.median()) > MAX_HAND_RESIDUAL_RAD  # most are rejected


def test_part_fitter_neutral_without_hands_deterministic_and_warm(model):
    rng = np.random.default_rng(0)
    truth = random_hands("left", 1, 7)
    left = hand_landmarks(model, "left", truth, seed=8)[0].numpy()
    base = dict(image_xy=rng.uniform(0, 400, (33, 2)), image_z=np.zeros(33), world=rng.normal(0, 0.3, (33, 3)),
                visibility=np.ones(33), presence=np.ones(33), width=640, height=480)
    lm = PoseLandmarks(**base, left_hand=left).validated()
    parts = PartFitter(model)
    first = parts.fit([("cam0", 100, lm)])[0]
    assert first.left_hand.found and first.left_hand.estimated and 0.0 < first.left_hand.confidence <= 1.0
    assert not first.right_hand.found and not first.right_hand.pose.any() and first.right_hand.confidence == 0.0
    assert not first.face.found and not first.face.pose.any() and not first.face.expression.any()
    again = PartFitter(model).fit([("cam0", 100, lm)])[0]
    assert np.array_equal(first.left_hand.pose, again.left_hand.pose)
    # next frame of the same camera (hands start from their landmarks every frame) lands on the same hand
    warm = parts.fit([("cam0", 133_000_000, lm)])[0]
    assert np.degrees(float(joint_angle_error(torch.as_tensor(warm.left_hand.pose)[None],
                                              torch.as_tensor(first.left_hand.pose)[None]).max())) < 2.0


def test_bad_hand_or_face_landmarks_are_rejected_naming_the_field(fitter):
    base = dict(image_xy=np.zeros((33, 2)), image_z=np.zeros(33), world=np.zeros((33, 3)), visibility=np.ones(33),
                presence=np.ones(33), width=640, height=480)
    with pytest.raises(ValueError, match="left_hand.*expected \\(21, 3\\)"):
        PoseLandmarks(**base, left_hand=np.zeros((20, 3))).validated()
    face = np.zeros((468, 3))
    face[7, 1] = np.nan
    with pytest.raises(ValueError, match="face: contains NaN"):
        PoseLandmarks(**base, face=face).validated()
    with pytest.raises(ValueError, match="sides"):
        fitter.fit(torch.zeros(1, 21, 3), ["middle"])
