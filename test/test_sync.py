"""Synchroniser tests: message_filters' ApproximateTime cases, then what a fusion node needs beyond them."""

from __future__ import annotations

import random
from typing import List, Optional, Sequence, Tuple

import pytest

from muc_ros.sync import ApproximateTimeSynchronizer, SyncedSet

S = 1_000_000_000  # one "tick" of the message_filters test diagrams, ns
MS = 1_000_000
BIG = 10**18


def run_cpp_case(events: Sequence[Tuple[float, int]], num_inputs: int, queue_size: int,
                 lower_bounds: Sequence[float] = ()) -> List[Tuple[float, ...]]:
    """Feed (time in ticks, input index) pairs; return the sets as tuples of ticks (no partial sets)."""
    out: List[SyncedSet] = []
    names = [f"in{i}" for i in range(num_inputs)]
    bounds = [int(b * S) for b in lower_bounds] if lower_bounds else 0
    sync = ApproximateTimeSynchronizer(names, slop_ns=BIG, queue_size=queue_size, min_views=num_inputs,
                                       max_wait_ns=None, callback=out.append, inter_message_lower_bound_ns=bounds)
    for n, (t, i) in enumerate(events):
        sync.add(names[i], int(t * S), (t, i), now_ns=n)
    return [tuple(s.stamps_ns[name] / S for name in names) for s in out]


# --- ported from ros2/message_filters test/test_approximate_time_policy.cpp ---------------------------

def test_exact_match():
    events = [(0, 0), (0, 1), (3, 0), (3, 1), (6, 0), (6, 1)]
    assert run_cpp_case(events, 2, 10) == [(0, 0), (3, 3), (6, 6)]


def test_perfect_match():
    events = [(0, 0), (1, 1), (3, 0), (4, 1), (6, 0), (7, 1)]
    assert run_cpp_case(events, 2, 10) == [(0, 1), (3, 4)]


def test_imperfect_match():
    # REFERENCE.md: A at 0, 2, 3, 6 and B at 1, 5, 7 -> (0, 1) and (6, 5)
    events = [(0, 0), (1, 1), (2, 0), (3, 0), (5, 1), (6, 0), (7, 1)]
    assert run_cpp_case(events, 2, 10) == [(0, 1), (6, 5)]


def test_acceleration():
    events = [(0, 0), (7, 1), (12, 0), (15, 1), (17, 0), (18, 1)]
    assert run_cpp_case(events, 2, 10) == [(12, 7), (17, 18)]


def test_dropped_messages_queue_1_and_2():
    events = [(0, 0), (1, 1), (3, 1), (4, 0), (7, 1), (8, 0), (10, 0), (11, 1), (13, 0), (14, 1)]
    assert run_cpp_case(events, 2, 1) == [(4, 3), (10, 11)]
    assert run_cpp_case(events, 2, 2) == [(0, 1), (4, 3), (8, 7), (10, 11)]


def test_long_queue():
    events = [(t, 0) for t in range(9)] + [(3, 1)] + [(t, 0) for t in (9, 10, 11, 12)] + [(10, 1), (13, 0)]
    assert run_cpp_case(events, 2, 5) == [(10, 10)]


def test_double_publish():
    events = [(0, 0), (1, 1), (3, 1), (3, 0)]
    assert run_cpp_case(events, 2, 10) == [(0, 1), (3, 3)]


def test_four_topics():
    events = [(0, 0), (1, 1), (2, 2), (3, 3), (5, 0), (5, 3), (6, 1), (6, 2), (8, 0), (9, 1), (10, 2), (11, 3),
              (10, 0), (13, 0), (14, 1)]
    assert run_cpp_case(events, 4, 10) == [(0, 1, 2, 3), (5, 6, 6, 5), (10, 9, 10, 11)]


def test_early_publish():
    events = [(0, 0), (1, 1), (2, 2), (3, 3), (7, 0)]
    assert run_cpp_case(events, 4, 10) == [(0, 1, 2, 3)]


def test_rate_bound():
    events = [(0, 0), (1, 1), (3, 0), (4, 1), (6, 0), (7, 1)]
    assert run_cpp_case(events, 2, 10, lower_bounds=(1.5, 0)) == [(0, 1), (3, 4)]
    assert run_cpp_case(events, 2, 10, lower_bounds=(2, 0)) == [(0, 1), (3, 4), (6, 7)]


# --- beyond message_filters -----------------------------------------------------------------------

class Recorder:
    """Synchroniser over camera names with a list of emitted sets."""

    def __init__(self, num: int, slop_ms: float = 10, queue_size: int = 10, min_views: Optional[int] = None,
                 max_wait_ms: Optional[float] = 60, bound_ms: float = 0):
        self.names = [f"cam{i}" for i in range(num)]
        self.sets: List[SyncedSet] = []
        self.sync = ApproximateTimeSynchronizer(
            self.names, slop_ns=int(slop_ms * MS), queue_size=queue_size,
            min_views=num if min_views is None else min_views,
            max_wait_ns=None if max_wait_ms is None else int(max_wait_ms * MS),
            callback=self.sets.append, inter_message_lower_bound_ns=int(bound_ms * MS))

    def feed(self, events: Sequence[Tuple[int, int, int]]) -> None:
        """events: (arrival ns, camera index, stamp ns), fed in arrival order."""
        for arrival, cam, stamp in sorted(events):
            self.sync.add(self.names[cam], stamp, (cam, stamp), now_ns=arrival)


def camera_events(num: int, frames: int, rate_hz: float = 30.0, jitter_ms: float = 3.0, delay_ms: float = 5.0,
                  seed: int = 0, stop: Optional[dict] = None) -> Tuple[List[Tuple[int, int, int]], List[List[int]]]:
    """Cameras triggered together at rate_hz; each stamp jittered, each arrival delayed by up to delay_ms.

    stop: camera -> first frame it no longer sends. Returns (events, stamps[frame][camera]).
    """
    rng = random.Random(seed)
    period = int(S / rate_hz)
    events, stamps = [], []
    for k in range(frames):
        row = []
        for c in range(num):
            stamp = S + k * period + int(rng.uniform(-jitter_ms, jitter_ms) * MS)
            row.append(stamp)
            if stop and c in stop and k >= stop[c]:
                continue
            events.append((stamp + int(rng.uniform(0.5, delay_ms) * MS), c, stamp))
        stamps.append(row)
    return events, stamps


def assert_well_ordered(sets: Sequence[SyncedSet], slop_ns: int) -> None:
    used = set()
    last = {}
    for s in sets:
        assert s.spread_ns <= slop_ns
        for name, stamp in s.stamps_ns.items():
            assert (name, stamp) not in used, "a message was used twice"
            used.add((name, stamp))
            assert stamp > last.get(name, -1), "an input went back in time"
            last[name] = stamp
    oldest = [s.oldest_ns for s in sets]
    newest = [s.newest_ns for s in sets]
    assert oldest == sorted(set(oldest)) and newest == sorted(set(newest)), "sets went back in time"


def test_eight_inputs_at_30hz_with_jitter_give_one_full_set_per_frame():
    rec = Recorder(8, slop_ms=10, bound_ms=25)
    events, stamps = camera_events(8, 90, jitter_ms=3, delay_ms=8, seed=1)
    rec.feed(events)
    rec.sync.tick(events[-1][0] + S)
    assert [tuple(s.stamps_ns.values()) for s in rec.sets] == [tuple(row) for row in stamps]
    assert not any(s.partial for s in rec.sets)
    assert sum(rec.sync.drops.values()) == 0
    assert rec.sync.pending() == 0
    assert_well_ordered(rec.sets, 10 * MS)


def test_lower_bound_publishes_without_waiting_for_the_next_frame():
    for bound_ms, expected in ((0, 0), (25, 1)):
        rec = Recorder(3, bound_ms=bound_ms, max_wait_ms=None)
        events, _ = camera_events(3, 1, seed=2)
        rec.feed(events)
        assert len(rec.sets) == expected


def test_camera_dropping_out_gives_partial_sets_after_max_wait():
    rec = Recorder(4, min_views=3, max_wait_ms=50, bound_ms=25)
    events, stamps = camera_events(4, 60, stop={2: 30}, seed=3)
    rec.feed(events)
    rec.sync.tick(events[-1][0] + S)
    assert len(rec.sets) == 60
    assert [s.partial for s in rec.sets] == [False] * 30 + [True] * 30
    for k, s in enumerate(rec.sets[30:], start=30):
        assert s.missing == ("cam2",)
        assert s.stamps_ns == {f"cam{c}": stamps[k][c] for c in (0, 1, 3)}
    assert rec.sync.partial_sets == 30
    assert_well_ordered(rec.sets, 10 * MS)


def test_partial_set_is_emitted_by_tick_alone():
    rec = Recorder(3, min_views=2, max_wait_ms=50)
    rec.sync.add("cam0", 100 * MS, "a", now_ns=100 * MS)
    rec.sync.add("cam1", 102 * MS, "b", now_ns=101 * MS)
    rec.sync.tick(140 * MS)
    assert rec.sets == []
    rec.sync.tick(150 * MS)
    assert len(rec.sets) == 1 and rec.sets[0].items == {"cam0": "a", "cam1": "b"}
    assert rec.sets[0].partial and rec.sets[0].missing == ("cam2",)


def test_too_few_views_emit_nothing_and_stay_bounded():
    rec = Recorder(3, min_views=2, max_wait_ms=50, queue_size=5)
    for k in range(50):
        rec.sync.add("cam0", S + k * 33 * MS, k, now_ns=S + k * 33 * MS)
    assert rec.sets == []
    assert rec.sync.pending() <= 5
    assert rec.sync.drops["queue_full"] == 45


def test_lagging_camera_messages_are_dropped_as_late():
    rec = Recorder(3, min_views=2, max_wait_ms=50, bound_ms=25)
    events, stamps = camera_events(3, 30, seed=4)
    lagged = [(a + (200 * MS if c == 1 else 0), c, s) for a, c, s in events]
    rec.feed(lagged)
    rec.sync.tick(max(a for a, _, _ in lagged) + S)
    assert len(rec.sets) == 30
    assert all(s.missing == ("cam1",) for s in rec.sets)
    assert rec.sync.drops["late"] == 30
    assert_well_ordered(rec.sets, 10 * MS)


def test_camera_coming_back_rejoins_full_sets():
    rec = Recorder(3, min_views=2, max_wait_ms=50, bound_ms=25)
    events, stamps = camera_events(3, 60, seed=5)
    events = [e for e in events if not (e[1] == 2 and 20 <= (e[2] - S) // (S // 30) < 40)]
    rec.feed(events)
    rec.sync.tick(events[-1][0] + S)
    partial = [s.partial for s in rec.sets]
    assert len(rec.sets) == 60
    assert not any(partial[:19]) and all(partial[20:40]) and not any(partial[41:])


def test_duplicate_stamp_is_refused_and_counted():
    rec = Recorder(2, max_wait_ms=None)
    assert rec.sync.add("cam0", 10 * MS, "first", now_ns=0)
    assert not rec.sync.add("cam0", 10 * MS, "again", now_ns=1)
    rec.sync.add("cam1", 10 * MS, "B", now_ns=2)
    rec.sync.add("cam0", 43 * MS, "next", now_ns=3)
    assert rec.sync.drops["duplicate_stamp"] == 1
    assert rec.sets[0].items == {"cam0": "first", "cam1": "B"}


def test_stamps_going_backwards_are_refused_and_sets_stay_ordered():
    rec = Recorder(2, max_wait_ms=None)
    events, _ = camera_events(2, 40, seed=6)
    rng = random.Random(7)
    # every fifth message of cam1 is re-sent 100 ms in the past
    noisy = []
    for a, c, s in events:
        noisy.append((a, c, s))
        if c == 1 and rng.random() < 0.2:
            noisy.append((a + 1, c, s - 100 * MS))
    rec.feed(noisy)
    assert rec.sync.drops["stamp_backwards"] == len(noisy) - len(events)
    assert len(rec.sets) >= 38
    assert_well_ordered(rec.sets, 10 * MS)


def test_callback_that_raises_does_not_wedge():
    got, errors = [], []

    def callback(s: SyncedSet) -> None:
        if not got:
            got.append(None)
            raise RuntimeError("boom")
        got.append(s.stamps_ns["a"])

    sync = ApproximateTimeSynchronizer(["a", "b"], slop_ns=5 * MS, queue_size=5, min_views=2, max_wait_ns=None,
                                       callback=callback, inter_message_lower_bound_ns=25 * MS,
                                       on_error=lambda s, e: errors.append(str(e)))
    for k in range(5):
        sync.add("a", k * 33 * MS, k, now_ns=k)
        sync.add("b", k * 33 * MS + MS, k, now_ns=k)
    assert sync.callback_errors == 1 and errors == ["boom"]
    assert got[1:] == [33 * MS * k for k in range(1, 5)]


def test_callback_may_feed_the_synchroniser():
    sets: List[SyncedSet] = []

    def callback(s: SyncedSet) -> None:
        sets.append(s)
        if len(sets) == 1:
            sync.add("a", 100 * MS, "re", now_ns=5)
            sync.add("b", 100 * MS, "re", now_ns=5)

    sync = ApproximateTimeSynchronizer(["a", "b"], slop_ns=5 * MS, queue_size=5, min_views=2, max_wait_ns=None,
                                       callback=callback, inter_message_lower_bound_ns=25 * MS)
    sync.add("a", 0, "x", now_ns=0)
    sync.add("b", MS, "y", now_ns=1)
    assert [s.items["a"] for s in sets] == ["x", "re"]


@pytest.mark.parametrize("seed", range(6))
def test_random_streams_keep_the_guarantees_and_are_deterministic(seed):
    rng = random.Random(seed)
    events = []
    for c in range(3):
        t = 0
        for _ in range(60):
            t += rng.randint(1, 40) * MS
            events.append((t + rng.randint(0, 30) * MS, c, t))
    results = []
    for _ in range(2):
        rec = Recorder(3, slop_ms=15, queue_size=4, min_views=2, max_wait_ms=45)
        rec.feed(events)
        rec.sync.tick(10 * S)
        assert_well_ordered(rec.sets, 15 * MS)
        results.append([(s.stamps_ns, s.partial) for s in rec.sets])
    assert results[0] == results[1] and results[0]


def test_full_sets_depend_only_on_stamps_not_on_interleaving():
    events, _ = camera_events(3, 40, jitter_ms=8, seed=8)
    outputs = []
    for seed in (0, 1):
        rng = random.Random(seed)
        shuffled = [(a + rng.randint(0, 20) * MS, c, s) for a, c, s in events]
        # keep each input's own order (a camera's messages arrive in stamp order)
        per_cam = {c: sorted(a for a, cc, _ in shuffled if cc == c) for c in range(3)}
        stamps = {c: sorted(s for _, cc, s in events if cc == c) for c in range(3)}
        ordered = [(a, c, s) for c in range(3) for a, s in zip(per_cam[c], stamps[c])]
        rec = Recorder(3, slop_ms=20, max_wait_ms=None, queue_size=50)
        rec.feed(ordered)
        outputs.append([tuple(s.stamps_ns.values()) for s in rec.sets])
    n = min(map(len, outputs))
    assert n >= 38 and outputs[0][:n] == outputs[1][:n]


def test_set_wider_than_slop_is_never_emitted():
    rec = Recorder(2, slop_ms=5, max_wait_ms=None)
    rec.feed([(0, 0, 0), (1, 1, 20 * MS), (2, 0, 40 * MS), (3, 1, 42 * MS), (4, 0, 80 * MS)])
    assert [tuple(s.stamps_ns.values()) for s in rec.sets] == [(40 * MS, 42 * MS)]
    assert rec.sync.drops["no_match"] >= 1


@pytest.mark.parametrize("kwargs, word", [
    (dict(input_names=[]), "input_names"), (dict(input_names=["a", "a"]), "input_names"),
    (dict(slop_ns=-1), "slop_ns"), (dict(queue_size=0), "queue_size"), (dict(min_views=3), "min_views"),
    (dict(max_wait_ns=-5), "max_wait_ns"), (dict(inter_message_lower_bound_ns=[1]), "inter_message_lower_bound"),
])
def test_invalid_arguments_name_the_parameter(kwargs, word):
    args = dict(input_names=["a", "b"], slop_ns=1, queue_size=1, min_views=1, max_wait_ns=None, callback=print)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        ApproximateTimeSynchronizer(**args)


def test_unknown_input_name_raises():
    sync = ApproximateTimeSynchronizer(["a"], 1, 1, 1, None, print)
    with pytest.raises(ValueError, match="unknown input 'z'"):
        sync.add("z", 0, None, 0)


def test_a_refused_message_still_lets_due_sets_out():
    rec = Recorder(3, min_views=2, max_wait_ms=50)
    rec.sync.add("cam0", 100 * MS, "a", now_ns=100 * MS)
    rec.sync.add("cam1", 101 * MS, "b", now_ns=100 * MS)
    assert not rec.sync.add("cam0", 100 * MS, "dup", now_ns=200 * MS)
    assert len(rec.sets) == 1 and rec.sets[0].items == {"cam0": "a", "cam1": "b"}


def test_reconfigured_carries_the_held_messages_the_refusals_and_the_counters():
    sets = []
    sync = ApproximateTimeSynchronizer(["a", "b"], slop_ns=1, queue_size=5, min_views=2, max_wait_ns=None,
                                       callback=lambda s: sets.append(dict(s.stamps_ns)))
    assert sync.add("a", 100, "a100", 0) and not sync.add("a", 100, "again", 0)
    assert sync.drops["duplicate_stamp"] == 1
    wider = sync.reconfigured(slop_ns=50, queue_size=5, min_views=2, max_wait_ns=None)
    assert not wider.add("a", 90, "older", 0) and wider.drops["stamp_backwards"] == 1
    assert wider.drops["duplicate_stamp"] == 1  # the counters go on
    assert wider.add("b", 130, "b130", 0) and wider.add("a", 200, "a200", 0) and wider.add("b", 230, "b230", 0)
    assert sets[0] == {"a": 100, "b": 130}  # the held a100 pairs under the new slop
