"""N-input approximate time synchroniser that goes on when a camera goes silent (no rclpy).

Algorithm
---------
Full sets follow the C++ message_filters ``ApproximateTime`` policy (the "pivot" algorithm of
ros-perception, also in ros2/message_filters): per input a queue of pending messages; once every
input has one, the heads define an interval [oldest, newest]; the newest head is the *pivot*, and
the algorithm walks the oldest head forward until it has the set with the smallest spread (with an
age penalty that prefers older sets) and can prove that no later message can improve it, using
the optional per-input inter-message lower bounds. Properties (tested): every message is used at
most once, per input the stamps of consecutive sets strictly increase, and (without partial sets)
the output depends only on the stamps, not on how the inputs interleave. ``slop_ns`` is the
policy's maximum interval duration: no set spreads wider than that. Deterministic: the same calls
(stamps and injected now_ns) give the same sets.

Beyond message_filters, a set may be *partial*. A message that has waited ``max_wait_ns`` (on the
injected clock ``now_ns``, wall or bag time) without a full set: the search is cancelled and re-run
over the inputs that have messages (at least ``min_views`` of them), and the best candidate is
emitted without waiting for an optimality proof (with min_views = N this only caps the wait for
full sets). Sooner than that, when the oldest head cannot join any full set because another input
is already past it by more than ``slop_ns`` (a camera that comes back, or one that skipped a frame),
the heads within ``slop_ns`` of it form a partial set at once if there are min_views of them,
instead of being dropped as message_filters does. An input left out of a partial set then refuses
messages stamped at or before that set's newest stamp (they would arrive after their partners and
make sets go back in time): they are dropped as ``late``. Across all sets, full or partial, the
oldest and the newest stamp strictly increase; a partial candidate that would break that is dropped
(``out_of_order``), never emitted.

Messages that are dropped are counted in ``drops`` by reason:
``duplicate_stamp`` / ``stamp_backwards`` (per-input stamps must increase), ``late`` (see above),
``queue_full`` (more than ``queue_size`` pending on an input), ``no_match`` (no partner within
``slop_ns``), ``superseded`` (a better set was found that skips it), ``out_of_order``,
``time_jump`` (pending when reset() started over).

The callback runs after the synchroniser's state is consistent, one set at a time, in order; an
exception from it is counted in ``callback_errors``, handed to ``on_error`` and never leaves the
synchroniser in a wedged state.
"""

from __future__ import annotations

import threading
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any, Callable, Deque, Dict, List, Optional, Sequence, Tuple, Union

DEFAULT_AGE_PENALTY = 0.1


@dataclass
class SyncedSet:
    """One synchronised set.

    items / stamps_ns: input name -> item / stamp (ns), only for the inputs present, in the
    synchroniser's input order. partial: True when some inputs are missing (listed in missing).
    """

    items: Dict[str, Any]
    stamps_ns: Dict[str, int]
    partial: bool = False
    missing: Tuple[str, ...] = field(default_factory=tuple)

    @property
    def oldest_ns(self) -> int:
        return min(self.stamps_ns.values())

    @property
    def newest_ns(self) -> int:
        return max(self.stamps_ns.values())

    @property
    def spread_ns(self) -> int:
        return self.newest_ns - self.oldest_ns


@dataclass
class _Entry:
    stamp: int
    item: Any
    arrival: int


class ApproximateTimeSynchronizer:
    """Approximate time synchroniser over named inputs with partial sets for silent inputs.

    input_names: the inputs, in order (at least 1, unique). slop_ns: widest allowed set, ns (>= 0).
    queue_size: pending messages kept per input (>= 1). min_views: the fewest inputs a partial set
    may hold (1..N; N means partial sets are never emitted). max_wait_ns: how long a message waits
    for a full set before a partial one is emitted, ns on the now_ns clock (None: wait forever, the
    message_filters behaviour). callback(SyncedSet) runs for every set. inter_message_lower_bound_ns:
    the shortest gap between two stamps of an input (one value, or one per input), which lets
    full sets go out as soon as they are provably optimal instead of one message later.
    age_penalty: message_filters' preference for older sets (>= 0).
    """

    def __init__(
        self,
        input_names: Sequence[str],
        slop_ns: int,
        queue_size: int,
        min_views: int,
        max_wait_ns: Optional[int],
        callback: Callable[[SyncedSet], None],
        inter_message_lower_bound_ns: Union[int, Sequence[int]] = 0,
        age_penalty: float = DEFAULT_AGE_PENALTY,
        on_error: Optional[Callable[[SyncedSet, BaseException], None]] = None,
    ):
        names = list(input_names)
        if not names or len(set(names)) != len(names):
            raise ValueError(f"input_names: got {names}, expected at least one name, all unique")
        if slop_ns < 0:
            raise ValueError(f"slop_ns: got {slop_ns}, expected >= 0")
        if queue_size < 1:
            raise ValueError(f"queue_size: got {queue_size}, expected >= 1")
        if not 1 <= min_views <= len(names):
            raise ValueError(f"min_views: got {min_views}, expected 1..{len(names)} (the number of inputs)")
        if max_wait_ns is not None and max_wait_ns < 0:
            raise ValueError(f"max_wait_ns: got {max_wait_ns}, expected >= 0 or None")
        if age_penalty < 0:
            raise ValueError(f"age_penalty: got {age_penalty}, expected >= 0")
        bounds = ([int(inter_message_lower_bound_ns)] * len(names) if isinstance(inter_message_lower_bound_ns, int)
                  else [int(b) for b in inter_message_lower_bound_ns])
        if len(bounds) != len(names) or min(bounds) < 0:
            raise ValueError(f"inter_message_lower_bound_ns: got {inter_message_lower_bound_ns}, "
                             f"expected one value >= 0 or {len(names)} of them")
        self.input_names: List[str] = names
        self.slop_ns = int(slop_ns)
        self.queue_size = int(queue_size)
        self.min_views = int(min_views)
        self.max_wait_ns = None if max_wait_ns is None else int(max_wait_ns)
        self.callback = callback
        self.on_error = on_error
        self.age_penalty = float(age_penalty)
        self._bounds = bounds
        self._partial_enabled = self.max_wait_ns is not None and self.min_views < len(names)
        self._index = {name: i for i, name in enumerate(names)}
        self._outbox: Deque[SyncedSet] = deque()
        self._delivering = False
        self._lock = threading.RLock()
        self.drops: Counter = Counter()
        self.partial_sets = 0
        self.callback_errors = 0
        self.last_refusal: Optional[str] = None
        self._clear()

    def _clear(self) -> None:
        n = len(self.input_names)
        self._queues: List[Deque[_Entry]] = [deque() for _ in range(n)]
        self._past: List[List[_Entry]] = [[] for _ in range(n)]
        self._dropped_flag = [False] * n
        self._last_stamp: List[Optional[int]] = [None] * n
        self._late_before: List[Optional[int]] = [None] * n  # stamps <= this are late (partial sets)
        self._pivot: Optional[int] = None
        self._pivot_time = 0
        self._candidate: Optional[List[Optional[_Entry]]] = None
        self._cand_start = 0
        self._cand_end = 0
        self._last_oldest: Optional[int] = None
        self._last_newest: Optional[int] = None

    # --- public API -------------------------------------------------------------------------------

    def add(self, name: str, stamp_ns: int, item: Any, now_ns: int) -> bool:
        """Offer one message of input `name` stamped stamp_ns (ns); now_ns is the clock (ns).

        Returns False when the message is refused at once (duplicate, backwards or late stamp; the
        reason is in last_refusal); raises ValueError for an unknown input name.
        """
        i = self._index.get(name)
        if i is None:
            raise ValueError(f"unknown input '{name}' (inputs: {', '.join(self.input_names)})")
        stamp, now = int(stamp_ns), int(now_ns)
        with self._lock:
            self._expire(now)  # time has passed: sets that were due go out before this message
            last, late = self._last_stamp[i], self._late_before[i]
            refusal = None
            if last is not None and stamp <= last:
                refusal = "duplicate_stamp" if stamp == last else "stamp_backwards"
            elif late is not None and stamp <= late:
                refusal = "late"
            if refusal is None:
                self._last_stamp[i] = stamp
                self._add_entry(i, _Entry(stamp, item, now))
                self._expire(now)
            else:
                self.drops[refusal] += 1
                self.last_refusal = refusal
        self._deliver()
        return refusal is None

    def tick(self, now_ns: int) -> None:
        """Let time pass: emit partial sets for messages that have waited max_wait_ns."""
        with self._lock:
            self._expire(int(now_ns))
        self._deliver()

    def reset(self) -> int:
        """Start over (time jumped back: a looped or restarted bag, sim time reset), as tf2 clears its
        buffer: pending messages are dropped (counted as ``time_jump``) and the per-input stamp order,
        the late limits and the last set's stamps are forgotten; the counters stay. Returns the
        number of messages dropped."""
        with self._lock:
            dropped = sum(len(q) + len(p) for q, p in zip(self._queues, self._past))
            self.drops["time_jump"] += dropped
            self._clear()
        return dropped

    def pending(self) -> int:
        """Messages held, waiting for partners (a growing number means a backlog)."""
        with self._lock:
            return sum(len(q) + len(p) for q, p in zip(self._queues, self._past))

    def reconfigured(self, slop_ns: int, queue_size: int, min_views: int, max_wait_ns: Optional[int],
                     inter_message_lower_bound_ns: Union[int, Sequence[int]] = 0) -> "ApproximateTimeSynchronizer":
        """A synchroniser with these settings (same inputs, callback, age penalty) that carries on
        from this one: it holds this one's pending messages (offered again in stamp order, so a
        smaller queue_size drops the oldest as queue_full), refuses the stamps this one would refuse
        (duplicate, backwards, late) and keeps counting into the same drop counters. Sets that the
        new settings complete go out at once. This one must not be used afterwards."""
        new = ApproximateTimeSynchronizer(self.input_names, slop_ns, queue_size, min_views, max_wait_ns, self.callback,
                                          inter_message_lower_bound_ns, self.age_penalty, self.on_error)
        with self._lock:
            new.drops, new.partial_sets, new.callback_errors = self.drops, self.partial_sets, self.callback_errors
            held = sorted(((e.stamp, i, e) for i in range(len(self._queues)) for e in [*self._past[i], *self._queues[i]]),
                          key=lambda t: (t[0], t[1]))
            with new._lock:
                for _, i, entry in held:
                    new._add_entry(i, entry)
                new._last_stamp, new._late_before = list(self._last_stamp), list(self._late_before)
        new._deliver()
        return new

    # --- message_filters ApproximateTime policy ----------------------------------------------------

    def _all_non_empty(self, active: Sequence[int]) -> bool:
        return all(self._queues[i] for i in active)

    def _add_entry(self, i: int, entry: _Entry) -> None:
        queue = self._queues[i]
        queue.append(entry)
        if len(queue) == 1 and self._all_non_empty(range(len(self._queues))):
            self._process()
        if len(queue) + len(self._past[i]) > self.queue_size:
            self._recover_all()
            queue.popleft()
            self.drops["queue_full"] += 1
            self._dropped_flag[i] = True
            if self._pivot is not None:
                self._candidate = None
                self._pivot = None
                self._process()

    def _boundary(self, active: Sequence[int], end: bool, virtual: bool = False) -> Tuple[int, int]:
        """(index, stamp) of the newest (end) or oldest head over `active`; ties as message_filters."""
        index, time = -1, 0
        for i in active:
            t = self._virtual_time(i) if virtual else self._queues[i][0].stamp
            if index < 0 or ((t < time) != end):
                index, time = i, t
        return index, time

    def _virtual_time(self, i: int) -> int:
        queue = self._queues[i]
        if queue:
            return queue[0].stamp
        bound = self._past[i][-1].stamp + self._bounds[i]
        return max(bound, self._pivot_time)

    def _penalised(self, end_time: int) -> int:
        return int((end_time - self._cand_end) * (1.0 + self.age_penalty))

    def _make_candidate(self, active: Sequence[int], start: int, end: int) -> None:
        self._candidate = [self._queues[i][0] if i in active else None for i in range(len(self._queues))]
        for i in active:
            self.drops["superseded"] += len(self._past[i])
            self._past[i].clear()
        self._cand_start, self._cand_end = start, end

    def _move_front_to_past(self, i: int) -> None:
        self._past[i].append(self._queues[i].popleft())

    def _recover(self, i: int, count: Optional[int] = None) -> None:
        past = self._past[i]
        count = len(past) if count is None else count
        for _ in range(count):
            self._queues[i].appendleft(past.pop())

    def _recover_all(self) -> None:
        for i in range(len(self._queues)):
            self._recover(i)

    def _search_step(self, active: Sequence[int], check_dropped: bool) -> Optional[bool]:
        """One step of the pivot search over `active` (all heads present).

        Returns True when the candidate is proven optimal (publish it), False to go on, None when
        a head was deleted without a candidate.
        """
        end_index, end_time = self._boundary(active, end=True)
        start_index, start_time = self._boundary(active, end=False)
        for i in active:
            if i != end_index:
                self._dropped_flag[i] = False
        if self._pivot is None:
            if end_time - start_time > self.slop_ns:
                # The oldest head can never be in a full set: the newest head is already too far.
                group = [i for i in active if self._queues[i][0].stamp - start_time <= self.slop_ns]
                if self._partial_enabled and len(group) >= self.min_views:
                    self._force_partial(group)
                else:
                    self._queues[start_index].popleft()
                    self.drops["no_match"] += 1
                return None
            if check_dropped and self._dropped_flag[end_index]:
                self._queues[start_index].popleft()
                self.drops["no_match"] += 1
                return None
            self._make_candidate(active, start_time, end_time)
            self._pivot, self._pivot_time = end_index, end_time
        elif self._penalised(end_time) < start_time - self._cand_start:
            self._make_candidate(active, start_time, end_time)
        self._move_front_to_past(start_index)
        return start_index == self._pivot or self._penalised(end_time) >= self._pivot_time - self._cand_start

    def _process(self) -> None:
        """message_filters' process(): runs while every input has a pending message."""
        everyone = range(len(self._queues))
        while self._all_non_empty(everyone):
            proven = self._search_step(everyone, check_dropped=True)
            if proven is None:
                continue
            if proven:
                self._publish_candidate()
            elif not self._all_non_empty(everyone):
                self._virtual_search()

    def _virtual_search(self) -> None:
        """Use the inter-message lower bounds to prove the candidate optimal before more messages come."""
        everyone = range(len(self._queues))
        moves = [0] * len(self._queues)
        while True:
            _, end_time = self._boundary(everyone, end=True, virtual=True)
            start_index, start_time = self._boundary(everyone, end=False, virtual=True)
            if self._penalised(end_time) >= self._pivot_time - self._cand_start:
                self._publish_candidate()
                return
            if self._penalised(end_time) < start_time - self._cand_start:
                for i, count in enumerate(moves):
                    self._recover(i, count)
                return
            self._move_front_to_past(start_index)
            moves[start_index] += 1

    def _publish_candidate(self) -> None:
        candidate = self._candidate
        assert candidate is not None
        self._candidate = None
        self._pivot = None
        for i, entry in enumerate(candidate):
            if entry is None:
                continue
            self._recover(i)
            self._queues[i].popleft()
        self._emit(candidate)

    # --- partial sets -----------------------------------------------------------------------------

    def _expire(self, now: int) -> None:
        """Emit partial sets while some message has waited max_wait_ns and min_views inputs have messages."""
        if self.max_wait_ns is None or not self._has_expired(now):
            return
        self._recover_all()
        self._candidate = None
        self._pivot = None
        while self._has_expired(now):
            active = [i for i, q in enumerate(self._queues) if q]
            if len(active) < self.min_views:
                break
            self._force_partial(active)
        if self._all_non_empty(range(len(self._queues))):
            self._process()

    def _force_partial(self, active: Sequence[int]) -> None:
        """Search over `active` only and publish the best candidate without an optimality proof."""
        while self._all_non_empty(active):
            if self._search_step(active, check_dropped=False):
                break
        if self._candidate is not None:
            self._publish_candidate()

    def _has_expired(self, now: int) -> bool:
        for queue, past in zip(self._queues, self._past):
            head = past[0] if past else (queue[0] if queue else None)
            if head is not None and now - head.arrival >= self.max_wait_ns:
                return True
        return False

    # --- output -----------------------------------------------------------------------------------

    def _emit(self, candidate: List[Optional[_Entry]]) -> None:
        present = [(i, e) for i, e in enumerate(candidate) if e is not None]
        stamps = [e.stamp for _, e in present]
        oldest, newest = min(stamps), max(stamps)
        if self._last_oldest is not None and (oldest <= self._last_oldest or newest <= self._last_newest):
            self.drops["out_of_order"] += len(present)
            return
        self._last_oldest, self._last_newest = oldest, newest
        missing = tuple(self.input_names[i] for i, e in enumerate(candidate) if e is None)
        for i, e in enumerate(candidate):
            if e is None:
                self._late_before[i] = newest
        names = self.input_names
        self._outbox.append(SyncedSet(
            items={names[i]: e.item for i, e in present},
            stamps_ns={names[i]: e.stamp for i, e in present},
            partial=bool(missing),
            missing=missing,
        ))
        self.partial_sets += bool(missing)

    def _deliver(self) -> None:
        """Run the callback for queued sets, in order, outside any half-updated state."""
        with self._lock:
            if self._delivering:
                return  # a callback added a message: the outer loop delivers what it produced
            self._delivering = True
            try:
                while self._outbox:
                    synced = self._outbox.popleft()
                    try:
                        self.callback(synced)
                    except Exception as exc:  # noqa: BLE001  (a user callback must not wedge us)
                        self.callback_errors += 1
                        if self.on_error is not None:
                            self.on_error(synced, exc)
            finally:
                self._delivering = False
