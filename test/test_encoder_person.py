"""Choosing and keeping the subject (muc_ros.encoder.person): largest and most central first, then
tracked; a bystander is never taken, by position or by the colours of the torso."""

from __future__ import annotations

import numpy as np

from muc_ros.encoder.person import (Appearance, SubjectTracker, box_iou, colour_histogram, region_around,
                                    selection_score)

W, H = 544, 960
MS = 1_000_000
FRAME = 16_666_667  # 60 fps


def _box(cx, cy, h=400.0, w=200.0):
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


def test_first_choice_is_the_largest_most_central_person() -> None:
    small_central, large_off, large_central = _box(272, 480, 200, 100), _box(100, 300, 420, 210), _box(300, 500)
    tracker = SubjectTracker()
    chosen = tracker.update(0, [small_central, large_off, large_central], W, H)
    np.testing.assert_allclose(chosen, large_central)
    assert tracker.persons_in_view == 3
    # a slightly larger person far off-centre loses against a central one (as in ../shared/real cam01)
    assert selection_score(_box(272, 430, 380, 190), W, H) > selection_score(_box(400, 700, 400, 200), W, H)


def test_tracks_the_subject_and_never_takes_a_bystander() -> None:
    tracker = SubjectTracker()
    tracker.update(0, [_box(272, 480)], W, H)
    for k in range(1, 30):  # the subject walks right at 120 px/s; each frame's landmarks are measured
        assert tracker.observe(k * FRAME, _box(272 + 2 * k, 480))
    bystander = _box(272 + 2 * 30 + 180, 520, 380)  # passes close by (0.45 box heights)
    assert not tracker.observe(30 * FRAME, bystander)
    box = tracker.update(31 * FRAME, [bystander], W, H)  # a detection that sees only the bystander
    assert box_iou(box, _box(272 + 2 * 31, 480)) > 0.8 and box_iou(box, bystander) < 0.5
    # the subject is unseen for a second: detections of the bystander still do not move the track
    for k in range(32, 92, 10):
        box = tracker.update(k * FRAME, [bystander], W, H)
    assert box_iou(box, bystander) < 0.5
    assert tracker.observe(95 * FRAME, _box(340, 485))  # back where it was last seen: taken again


def test_a_lost_subject_is_forgotten_and_chosen_anew() -> None:
    tracker = SubjectTracker(forget_after_s=1.0)
    tracker.update(0, [_box(272, 480)], W, H)
    assert tracker.observe(FRAME, _box(272, 480))  # confirmed by its landmarks
    other = _box(100, 300)
    assert box_iou(tracker.update(500 * MS, [other], W, H), other) < 0.5
    np.testing.assert_allclose(tracker.update(1600 * MS, [other], W, H), other)  # 1.6 s unseen: left the view


def test_a_choice_no_measurement_confirmed_is_made_again() -> None:
    """A detection that merged two people (no landmarks of a person fit it) does not hold the track."""
    tracker = SubjectTracker()
    tracker.update(0, [_box(272, 480, 440, 300)], W, H)
    assert not tracker.observe(FRAME, _box(80, 560))  # the landmarks found there are someone else's
    subject = _box(330, 470)
    np.testing.assert_allclose(tracker.update(2 * FRAME, [subject, _box(80, 560, 380)], W, H), subject)
    assert tracker.observe(3 * FRAME, subject) and tracker.confirmed


def test_a_given_box_replaces_the_track() -> None:
    tracker = SubjectTracker()
    tracker.update(0, [_box(272, 480)], W, H)
    np.testing.assert_allclose(tracker.force(FRAME, _box(100, 300)), _box(100, 300))
    assert tracker.observe(2 * FRAME, _box(102, 300))


def test_appearance_tells_skin_from_a_white_shirt() -> None:
    image = np.zeros((200, 200, 3), np.uint8)
    image[:, :100] = (205, 150, 120)  # skin
    image[:, 100:] = (235, 235, 240)  # white shirt
    skin, shirt = colour_histogram(image, np.array([10, 10, 90, 190])), colour_histogram(image, [110, 10, 190, 190])
    appearance = Appearance()
    appearance.learn(skin)
    assert appearance.accepts(colour_histogram(image, np.array([20, 20, 80, 180])))
    assert not appearance.accepts(shirt) and appearance.distance(shirt) > 0.9
    assert colour_histogram(image, np.array([0, 0, 4, 4])) is None  # too few pixels to say


def test_region_is_square_around_the_box_and_clipped() -> None:
    x0, y0, x1, y1 = region_around(_box(50, 480, 400, 200), W, H, margin=1.5)
    assert (x0, x1) == (0, 350) and (y0, y1) == (180, 780)
