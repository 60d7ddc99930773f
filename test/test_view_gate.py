"""StampGuard and CameraIdBinding (muc_ros.core.view_gate): what a view passes before the synchroniser."""

from __future__ import annotations

import pytest

from muc_ros.core.view_gate import CameraIdBinding, StampGuard
from muc_ros.sync import ApproximateTimeSynchronizer

MS = 1_000_000
FRAME = 33 * MS


def _stream(guard, topic, stamps, arrivals):
    """Offer each (stamp, arrival); returns the stamps passed, the drops and the jumps, in order."""
    passed, dropped, jumps = [], [], []
    for stamp, arrival in zip(stamps, arrivals):
        out = guard.offer(topic, stamp, f"{topic}@{stamp}", arrival)
        passed += [s for s, _ in out.passed]
        dropped += [(item, reason) for item, reason in out.dropped]
        if out.jump_back:
            jumps.append(out.jump_back)
    return passed, dropped, jumps


def test_steady_and_bursty_streams_pass_untouched():
    guard = StampGuard(250 * MS)
    stamps = [k * FRAME for k in range(20)]
    arrivals = [s + 5 * MS for s in stamps[:10]] + [stamps[19] + 5 * MS] * 10  # a stall, then a burst
    assert _stream(guard, "a", stamps, arrivals) == (stamps, [], [])
    paused = [20 * FRAME + 3000 * MS]  # a camera silent for 3 s: its stamps and its arrival move together
    assert _stream(guard, "a", paused, [p + 5 * MS for p in paused]) == (paused, [], [])


def test_a_lone_outlier_is_dropped_either_way_and_moves_nothing():
    guard = StampGuard(250 * MS)
    stamps = [0, FRAME, 2 * FRAME + 500 * MS, 3 * FRAME, 4 * FRAME, 5 * FRAME - 900 * MS, 6 * FRAME]
    passed, dropped, jumps = _stream(guard, "a", stamps, [k * FRAME for k in range(7)])
    assert passed == [0, FRAME, 3 * FRAME, 4 * FRAME, 6 * FRAME] and jumps == []
    assert [reason for _, reason in dropped] == ["stamp_outlier"] * 2


def test_a_jump_the_next_view_confirms_passes_both_and_a_jump_back_is_reported():
    guard = StampGuard(250 * MS)
    seek = [0, FRAME, 5000 * MS, 5000 * MS + FRAME]  # seek forward 5 s
    passed, dropped, jumps = _stream(guard, "a", seek, [k * FRAME for k in range(4)])
    assert passed == seek and dropped == [] and jumps == []
    guard.offer("b", 5000 * MS, "b", 4 * FRAME)
    guard.offer("b", 5000 * MS + 10 * FRAME, "b-ahead", 5 * FRAME)  # held, then forgotten by the jump
    loop = [0, FRAME]  # the bag starts again
    passed, dropped, jumps = _stream(guard, "a", loop, [5 * FRAME, 6 * FRAME])
    assert passed == loop and jumps == [(5000 * MS + FRAME, 0)] and dropped == [("b-ahead", "time_jump")]


def test_a_first_view_far_ahead_of_the_other_cameras_waits_for_its_next():
    guard = StampGuard(250 * MS)
    guard.offer("a", 10 * FRAME, "a", 10 * FRAME)
    assert guard.offer("b", 10 * FRAME - 800 * MS, "b-behind", 10 * FRAME).passed  # a clock offset behind: passes
    out = guard.offer("c", 10 * FRAME + 600 * MS, "c-stray", 10 * FRAME)
    assert out.passed == []
    out = guard.offer("c", 11 * FRAME, "c", 11 * FRAME)
    assert out.passed == [(11 * FRAME, "c")] and out.dropped == [("c-stray", "stamp_outlier")]
    with pytest.raises(ValueError, match="max_jump_ns"):
        StampGuard(0)


def _bind(binding, ids):
    """Offer views named by index; returns (passed, dropped ids, rebinds) over the sequence."""
    passed, dropped, rebinds = [], [], []
    for i, cid in enumerate(ids):
        out = binding.offer(cid, i)
        passed += out.passed
        dropped += [d for _, d in out.dropped]
        rebinds += [out.rebound] if out.rebound else []
    return passed, dropped, rebinds


def test_the_first_id_binds_at_once_and_a_lone_foreign_first_view_gives_way():
    assert _bind(CameraIdBinding(), ["cam0"] * 4) == ([0, 1, 2, 3], [], [])
    binding = CameraIdBinding()
    assert _bind(binding, ["cam9", "cam0", "cam0", "cam0", "cam9"]) == ([0, 1, 2, 3], ["cam9"], [("cam9", "cam0")])
    assert binding.camera_id == "cam0" and binding.settled


def test_a_stray_id_among_the_first_views_is_dropped_and_a_settled_id_stays():
    binding = CameraIdBinding()
    assert _bind(binding, ["cam0", "cam0", "cam5", "cam0", "cam7", "cam7"]) == ([0, 1, 3], ["cam5", "cam7", "cam7"], [])
    assert binding.camera_id == "cam0"
    with pytest.raises(ValueError, match="votes"):
        CameraIdBinding(votes=0)


def test_synchroniser_reset_forgets_stamps_and_counts_what_was_pending():
    sets = []
    sync = ApproximateTimeSynchronizer(["a", "b"], slop_ns=5 * MS, queue_size=10, min_views=2, max_wait_ns=None,
                                       callback=sets.append)
    sync.add("a", 100 * MS, "a1", 0)
    sync.add("b", 100 * MS, "b1", 0)
    sync.add("a", 200 * MS, "a2", 0)
    assert len(sets) == 1 and sync.reset() == 1 and sync.drops["time_jump"] == 1
    assert sync.add("a", 50 * MS, "a0", 0) and sync.add("b", 50 * MS, "b0", 0)  # earlier than before: accepted
    assert [s.items for s in sets] == [{"a": "a1", "b": "b1"}, {"a": "a0", "b": "b0"}]
