"""The landmark backend in video mode: optical flow between runs of the landmark model, hand and face
models on every n-th run, the estimator carrying the last hands and face, and the choice of the subject
(no MediaPipe needed: stand-ins with the LandmarkDetector / PersonDetector interfaces, made-up images)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.encoder.landmarks.backend import LandmarkEncoder
from muc_ros.encoder.landmarks.detector import PoseLandmarks, in_image
from muc_ros.encoder.landmarks.estimator import LandmarkEstimator, ViewInput
from muc_ros.encoder.landmarks.flow import LandmarkFlow
from muc_ros.encoder.person import box_iou
from muc_ros.geometry.types import ImageFrame
from muc_ros.sim.landmark_views import LandmarkNoise, synthetic_landmarks
from test_landmarks_fit import scene

torch.set_num_threads(1)
W, H = 320, 480


@pytest.fixture(scope="module")
def model():
    return load_body_model()


def textured(shift=(0.0, 0.0), seed: int = 3) -> np.ndarray:
    """(H, W, 3) uint8 smooth random texture, moved by `shift` (x, y) pixels (sub-pixel, by warping)."""
    import cv2

    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (H, W)).astype(np.float32), (0, 0), 3.0)
    base = cv2.normalize(base, None, 0, 255, cv2.NORM_MINMAX)
    moved = cv2.warpAffine(base, np.float32([[1, 0, shift[0]], [0, 1, shift[1]]]), (W, H),
                           borderMode=cv2.BORDER_REFLECT)
    return np.repeat(moved.astype(np.uint8)[..., None], 3, axis=2)


def landmarks_at(points: np.ndarray, hands: bool = True) -> PoseLandmarks:
    """33 landmarks at `points` (33, 2) pixels, all visible, a hand of 21 points near each wrist."""
    hand = (lambda wrist: np.column_stack([points[wrist] + np.linspace(0, 20, 21)[:, None],
                                           np.zeros(21)]).astype(np.float32)) if hands else (lambda wrist: None)
    return PoseLandmarks(image_xy=points.astype(np.float32), image_z=np.zeros(33, np.float32),
                         world=np.zeros((33, 3), np.float32), visibility=np.ones(33, np.float32),
                         presence=in_image(points, W, H), width=W, height=H,
                         left_hand=hand(15), right_hand=hand(16), face=None)


def grid_points() -> np.ndarray:
    xs, ys = np.meshgrid(np.linspace(60, 260, 11), np.linspace(80, 400, 3))
    return np.column_stack([xs.ravel(), ys.ravel()])[:33]


def test_flow_moves_the_landmarks_with_the_image():
    flow = LandmarkFlow()
    start = grid_points()
    assert flow.track("cam0", textured()) is None  # nothing to follow yet
    flow.remember("cam0", textured(), landmarks_at(start))
    moved = flow.track("cam0", textured((3.5, -2.0)))
    assert moved is not None and not moved.parts_fresh
    assert moved.left_hand is None and moved.face is None
    error = np.abs(moved.image_xy - (start + [3.5, -2.0]))
    assert np.median(error) < 0.3 and error.max() < 1.5, error.max()
    assert np.all(moved.visibility[np.linalg.norm(error, axis=1) < 1.0] == 1.0)
    assert flow.track("cam1", textured()) is None  # per camera
    assert flow.track("cam0", textured()[:200]) is None  # another size: start afresh


def test_flow_gives_up_where_the_image_has_nothing_to_follow():
    flow = LandmarkFlow()
    flat = np.full((H, W, 3), 90, np.uint8)
    flow.remember("cam0", flat, landmarks_at(grid_points()))
    assert flow.track("cam0", flat) is None


class CountingDetector:
    """LandmarkDetector stand-in: the same landmarks every call, hands only when asked for parts."""

    def __init__(self, points: np.ndarray):
        self.points = points
        self.calls = []

    def detect(self, camera_id, rgb, parts=True):
        self.calls.append(bool(parts))
        return replace(landmarks_at(self.points, hands=parts), parts_fresh=bool(parts))

    def reset(self, camera_id):
        pass

    def close(self):
        pass


def test_landmark_model_on_every_nth_image_hands_and_face_on_every_nth_run(model):
    detector = CountingDetector(grid_points())
    encoder = LandmarkEncoder(body_model=model, detector=detector, track_subject=False, landmark_every=2,
                              parts_every=3)
    for i in range(12):
        encoder.estimate([ImageFrame(i * 16_666_667, "cam0", "f", textured())])
    assert detector.calls == [True, False, False, True, False, False]  # frames 0, 2, ..., 10; parts on 0 and 6
    every = CountingDetector(grid_points())
    encoder = LandmarkEncoder(body_model=model, detector=every, track_subject=False, landmark_every=1, parts_every=1)
    for i in range(4):
        encoder.estimate([ImageFrame(i * 16_666_667, "cam0", "f", textured())])
    assert every.calls == [True] * 4
    with pytest.raises(ValueError, match="landmark_every"):
        LandmarkEncoder(body_model=model, detector=every, track_subject=False, landmark_every=0)


def test_the_model_runs_again_when_the_flow_loses_the_body(model):
    detector = CountingDetector(grid_points())
    encoder = LandmarkEncoder(body_model=model, detector=detector, track_subject=False, landmark_every=4)
    flat = np.full((H, W, 3), 90, np.uint8)
    for i in range(3):
        encoder.estimate([ImageFrame(i * 16_666_667, "cam0", "f", flat)])
    assert len(detector.calls) == 3


def test_estimator_carries_the_last_hands_and_face_moved_with_the_wrists(model):
    world, joints, skinned, cameras, _ = scene(model, 11, num_cameras=1, hands_and_jaw=True)
    (fresh,) = synthetic_landmarks(joints, skinned, cameras, LandmarkNoise.clean(), np.random.default_rng(0))
    assert fresh.left_hand is not None or fresh.right_hand is not None
    estimator = LandmarkEstimator(model)
    first = estimator.view_parts([ViewInput(0, "cam0", "f", fresh.validated())])[0]
    shift = np.array([5.0, -3.0], np.float32)
    carried_lm = replace(fresh, image_xy=fresh.image_xy + shift, left_hand=None, right_hand=None, face=None,
                         parts_fresh=False)
    carried = estimator.view_parts([ViewInput(33_000_000, "cam0", "f", carried_lm.validated())])[0]
    for side in ("left_hand", "right_hand", "face"):
        before, after = getattr(first, side), getattr(carried, side)
        assert after.found == before.found and after.confidence == before.confidence
        np.testing.assert_array_equal(after.pose, before.pose)
        if before.found:
            np.testing.assert_allclose(after.points, before.points + shift, atol=1e-4)
    # too long after the last fresh parts: nothing is carried
    late = estimator.view_parts([ViewInput(2_000_000_000, "cam0", "f", carried_lm.validated())])[0]
    assert not late.left_hand.found and not late.right_hand.found
    # landmarks said to be fresh: the hands are fitted from what they hold (none here)
    refit = estimator.view_parts([ViewInput(2_033_000_000, "cam0", "f",
                                            replace(carried_lm, parts_fresh=True).validated())])[0]
    assert not refit.left_hand.found and not refit.right_hand.found


class ColourPeople:
    """PersonDetector stand-in: the same person boxes every call."""

    def __init__(self, boxes):
        self.boxes = [np.asarray(b, np.float64) for b in boxes]

    def detect(self, rgb):
        return list(self.boxes)

    def close(self):
        pass


class RedPersonDetector(CountingDetector):
    """Landmarks over the red pixels of the image it is given; without red, a person in its top-left
    corner (someone else than the region was cut for)."""

    def __init__(self):
        super().__init__(grid_points())

    def detect(self, camera_id, rgb, parts=True):
        self.calls.append(bool(parts))
        red = np.argwhere((rgb[..., 0] > 200) & (rgb[..., 1] < 50))
        height, width = rgb.shape[:2]
        if len(red):
            (y0, x0), (y1, x1) = red.min(0), red.max(0)
        else:
            x0, y0, x1, y1 = 0, 0, 0.2 * width, 0.3 * height
        points = np.column_stack([np.linspace(x0, x1, 33), np.tile(np.linspace(y0, y1, 11), 3)])
        lm = landmarks_at(points, hands=False)
        return replace(lm, width=width, height=height, presence=in_image(points, width, height))


def test_a_choice_whose_region_holds_someone_else_gives_way_to_the_next_person(model):
    """Frame 0: the largest, most central box (a bystander's detection) is chosen, but the landmark
    model finds someone else in its region; the next person's region holds the red subject: it is
    estimated in that same frame, and kept."""
    image = np.full((960, 544, 3), 90, np.uint8)
    image[200:600, 330:500] = (255, 0, 0)  # the subject
    chosen, subject = [120, 380, 330, 900], [320, 190, 510, 610]
    encoder = LandmarkEncoder(body_model=model, detector=RedPersonDetector(), people=ColourPeople([chosen, subject]))
    for f in range(3):
        (view,) = encoder.estimate([ImageFrame(f * 16_666_667, "cam0", "f", image)])
        assert view is not None
        assert box_iou(view.body_box, [330, 200, 500, 600]) > 0.5, view.body_box
    assert encoder.notes("cam0")["persons_in_view"] == "2"


def test_landmarks_carried_by_the_flow_get_a_shorter_warm_fit(model):
    world, joints, skinned, cameras, _ = scene(model, 12, num_cameras=1)
    (lm,) = synthetic_landmarks(joints, skinned, cameras, LandmarkNoise.clean(), np.random.default_rng(0))
    estimator = LandmarkEstimator(model, warm_iterations=2, tracked_iterations=1)
    used = []
    fit = estimator.fitter.fit

    def spy(target, init=None, iterations=None):
        used.append((init is not None, iterations))
        return fit(target, init=init, iterations=iterations)
    estimator.fitter.fit = spy
    for i, tracked in enumerate((False, False, True)):
        estimator.estimate([ViewInput(i * 16_666_667, "cam0", "f", replace(lm, tracked=tracked))])
    assert used == [(False, None), (True, None), (True, 1)]
