"""EncoderCore (the encoder node without DDS): headers, ground-truth pairing, bad input."""

from __future__ import annotations

import numpy as np
from ros_fakes import FakeBackend

from muc_ros.core.diagnostics import NodeStats
from muc_ros.core.encoder_core import EncoderCore
from muc_ros.geometry.types import BodyGroundTruth, SmplxParams

MS = 1_000_000


def make(needs_gt=False, queue=3, backend=None):
    warnings = []
    stats = NodeStats("encoder_node")
    core = EncoderCore("cam0", backend or FakeBackend(), stats, lambda k, m: warnings.append(m),
                       needs_ground_truth=needs_gt, queue=queue)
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
