"""EncoderCore (the encoder node without DDS): headers, ground-truth pairing, bad input."""

from __future__ import annotations

import numpy as np
from ros_fakes import FakeBackend

from muc_ros.bag import convert as C
from muc_ros.bag.images import compressed_to_msg, image_to_msg
from muc_ros.core.diagnostics import NodeStats
from muc_ros.core.encoder_core import EncoderCore
from muc_ros.geometry.types import BodyGroundTruth, SmplxParams

MS = 1_000_000


def make(needs_gt=False, queue=3, backend=None, camera_info=False):
    warnings = []
    stats = NodeStats("encoder_node")
    core = EncoderCore("cam0", backend or FakeBackend(), stats, lambda k, m: warnings.append(m),
                       needs_ground_truth=needs_gt, queue=queue, use_camera_info=camera_info,
                       camera_info_wait_ns=100 * MS)
    return core, stats, warnings


def image(level=100):
    return np.full((4, 6, 3), level, np.uint8)


def truth(stamp, cams=("cam0", "cam1")):
    return BodyGroundTruth(stamp_ns=stamp, frame_id="world", world_params=SmplxParams(), camera_ids=list(cams),
                           camera_params=[SmplxParams() for _ in cams],
                           camera_poses=np.tile(np.eye(4), (len(cams), 1, 1)))


def test_view_carries_the_image_header_and_camera_id():
    core, stats, _ = make()
    (view,) = core.on_image(42 * MS, "cam0_optical", image(100), now_ns=43 * MS)
    assert (view.stamp_ns, view.frame_id, view.camera_id) == (42 * MS, "cam0_optical", "cam0")
    assert view.params.transl[0] == 100


def test_no_person_publishes_nothing_and_counts():
    core, stats, _ = make()
    assert core.on_image(1, "f", image(0), 1) == []
    assert stats.counters["frames_without_person"] == 1


def test_duplicate_and_backwards_image_stamps_are_dropped():
    core, stats, warnings = make()
    core.on_image(10, "f", image(), 10)
    assert core.on_image(10, "f", image(), 11) == []
    assert core.on_image(5, "f", image(), 12) == []
    assert stats.drops == {"duplicate_stamp": 1, "stamp_backwards": 1}
    assert len(warnings) == 2


def _feed(core, stamps, period_ns=100 * MS):
    """Images at these stamps, arriving one period apart on a steady clock; the stamps published."""
    return [v.stamp_ns for k, stamp in enumerate(stamps) for v in core.on_image(stamp, "f", image(), k * period_ns)]


def test_a_looped_recording_starts_the_camera_over_instead_of_locking_it_out():
    core, stats, warnings = make()
    one_pass = [k * 100 * MS for k in range(20)]
    published = _feed(core, one_pass * 3)
    assert published == one_pass * 3  # the first image after each jump waits for the next, then both go out
    assert stats.counters["time_jumps"] == 2 and not stats.drops
    assert sum("went back from 1.900 s to 0.000 s" in w for w in warnings) == 2


def test_one_image_stamped_far_ahead_is_dropped_and_the_next_one_goes_out():
    core, stats, _ = make()
    stamps = [k * 100 * MS for k in range(10)]
    stamps[5] += 5_000 * MS
    assert _feed(core, stamps) == stamps[:5] + stamps[6:]
    assert stats.drops == {"stamp_outlier": 1}


def test_an_image_held_at_the_end_of_a_recording_goes_out_on_flush():
    core, _, _ = make()
    assert _feed(core, [0, 100 * MS, 9_000 * MS]) == [0, 100 * MS]
    assert [v.stamp_ns for v in core.flush()] == [9_000 * MS]


def test_ground_truth_pairs_by_stamp_in_either_order():
    backend = FakeBackend()
    core, stats, _ = make(needs_gt=True, backend=backend)
    assert core.on_image(10, "f", image(), 10) == []
    assert len(core.on_ground_truth(truth(10), 11)) == 1
    assert core.on_ground_truth(truth(20), 20) == []
    assert len(core.on_image(20, "f", image(), 21)) == 1
    assert [f.ground_truth.stamp_ns for f in backend.frames] == [10, 20]


def test_unpaired_messages_are_bounded_and_counted():
    core, stats, _ = make(needs_gt=True, queue=3)
    for k in range(10):
        core.on_image(k + 1, "f", image(), k)
    assert stats.drops["image_without_ground_truth"] == 7
    assert core.on_ground_truth(truth(1), 20) == []       # evicted long ago
    assert len(core.on_ground_truth(truth(10), 21)) == 1  # still held


def test_ground_truth_without_this_camera_is_rejected():
    core, stats, _ = make(needs_gt=True)
    assert core.on_ground_truth(truth(1, cams=("cam5",)), 1) == []
    assert stats.drops["unknown_camera"] == 1


def test_backend_failure_does_not_raise():
    core, stats, warnings = make(backend=FakeBackend(fail=True))
    assert core.on_image(1, "f", image(), 1) == []
    assert stats.drops["encoder_error"] == 1 and "fake encoder failure" in warnings[0]


def _info(stamp_ns, fx=500.0, binning=0, roi=(0, 0, 0, 0), d=(0.1, 0.0, 0.0, 0.0, 0.0), width=6, height=4):
    info = C.camera_info_to_msg(stamp_ns, "cam0_optical", width, height,
                                np.array([[fx, 0, 3.0], [0, fx, 2.0], [0, 0, 1]]), distortion=d)
    info.binning_x = info.binning_y = binning
    info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height = roi
    return info


def test_images_wait_for_the_first_camera_info_then_take_the_nearest():
    backend = FakeBackend()
    core, stats, _ = make(backend=backend, camera_info=True, queue=5)
    assert core.on_image_msg(image_to_msg(10 * MS, "cam0_optical", image(50)), 10 * MS) == []  # waits
    views = core.on_camera_info_msg(_info(11 * MS, fx=400.0), 11 * MS)
    assert len(views) == 1 and backend.frames[0].camera.K[0, 0] == 400.0
    np.testing.assert_allclose(backend.frames[0].camera.distortion, [0.1, 0, 0, 0, 0])
    core.on_camera_info_msg(_info(40 * MS, fx=600.0), 40 * MS)
    core.on_image_msg(image_to_msg(20 * MS, "cam0_optical", image(50)), 20 * MS)  # nearer 11 ms than 40 ms
    core.on_image_msg(image_to_msg(35 * MS, "cam0_optical", image(50)), 35 * MS)
    assert [f.camera.K[0, 0] for f in backend.frames[1:]] == [400.0, 600.0]
    assert stats.report(40 * MS)[1].values["intrinsics"] == "camera_info"


def test_no_camera_info_assumes_the_field_of_view_once_and_says_so():
    said = []
    backend = FakeBackend()
    stats = NodeStats("encoder_node")
    core = EncoderCore("cam0", backend, stats, lambda k, m: None, use_camera_info=True,
                       camera_info_wait_ns=50 * MS, say=said.append, camera_info_source="/cam0/camera_info")
    out = [core.on_image(t * MS, "f", image(9), t * MS) for t in (0, 20, 40, 60, 80)]
    assert [len(v) for v in out] == [0, 0, 0, 4, 1]  # 60 ms of images waited, then everything went on
    assert all(f.camera is None for f in backend.frames)
    assert len(said) == 1 and "no CameraInfo on '/cam0/camera_info' within 0.05 s" in said[0]
    assert "assumed field of view" in stats.report(80 * MS)[1].values["intrinsics"]
    core.on_camera_info_msg(_info(90 * MS), 90 * MS)
    core.on_image(100 * MS, "f", image(9), 100 * MS)
    assert backend.frames[-1].camera is not None and len(said) == 2


def test_binning_and_roi_follow_image_geometry():
    """CameraInfo K is the full sensor's: a 2x2-binned image is scaled back up to it, an ROI moves
    the principal point (image_geometry's PinholeCameraModel)."""
    backend = FakeBackend()
    core, _, _ = make(backend=backend, camera_info=True)
    core.on_camera_info_msg(_info(0, binning=2, width=12, height=8), 0)
    core.on_image(1 * MS, "f", image(5), 1 * MS)
    frame = backend.frames[-1]
    assert frame.pixels.shape == (8, 12, 3) and frame.camera.K[0, 0] == 500.0
    core.on_camera_info_msg(_info(2 * MS, roi=(2, 1, 6, 4), width=20, height=10), 2 * MS)
    core.on_image(3 * MS, "f", image(5), 3 * MS)
    np.testing.assert_allclose(backend.frames[-1].camera.K[:2, 2], [1.0, 1.0])
    assert (backend.frames[-1].camera.width, backend.frames[-1].camera.height) == (6, 4)


def test_bad_image_and_camera_info_messages_are_counted_and_named():
    core, stats, warnings = make(camera_info=True)
    msg = image_to_msg(1 * MS, "f", image(5))
    msg.encoding = "32FC1"
    assert core.on_image_msg(msg, 1 * MS) == []
    bad = _info(2 * MS)
    bad.k[0] = np.nan
    assert core.on_camera_info_msg(bad, 2 * MS) == []
    assert stats.drops["bad_encoding"] == 1 and stats.drops["bad_camera_info"] == 1
    assert "encoding '32FC1'" in warnings[0] and "CameraInfo" in warnings[1]
    jpeg = compressed_to_msg(3 * MS, "f", image(90), "jpeg")
    core.on_camera_info_msg(_info(3 * MS), 3 * MS)
    (view,) = core.on_image_msg(jpeg, 3 * MS)
    assert view.stamp_ns == 3 * MS and abs(view.params.transl[0] - 90) < 3


def test_tick_releases_images_of_a_camera_that_stopped_before_any_camera_info():
    core, _, _ = make(camera_info=True, queue=30)
    assert core.on_image(1 * MS, "f", image(5), now_ns=1 * MS) == []
    assert core.tick(50 * MS) == []
    (view,) = core.tick(101 * MS)  # 100 ms of clock time waited (camera_info_wait_ns)
    assert view.stamp_ns == 1 * MS
