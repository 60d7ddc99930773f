"""What a view passes before the synchroniser: its topic's camera id, its stamp, time jumps (no rclpy).

Two single messages used to lock a camera out: a view stamped far ahead (every later, normal view
was then "backwards" until the clock caught up with it), and a first message with a foreign
camera id on a topic that learns its id (every later, right one was "unknown"). Here neither can:

- CameraIdBinding: a topic without a configured id takes its first view's id at once, but until
  CAMERA_ID_VOTES views agree with it a view with another id is held, and if the next view agrees
  with that one instead, the first was the foreign one: the topic takes the new id (both views
  pass). Views with other ids are reported and dropped.
- StampGuard: per topic, a view whose stamp runs ahead of the previous view's by more than
  `max_jump_ns` beyond the time that passed between their arrivals, or falls behind it by more
  than `max_jump_ns`, is held, not passed on. The topic's next view decides: if it goes on from the
  held one, the jump was real and both are passed on (a jump back then is a time jump: bag loop,
  seek, restarted recording, sim time reset); if it goes on from before, the held one was a lone
  outlier and is dropped (`stamp_outlier`). So one view moves its camera's clock by at most
  max_jump_ns, and a real jump costs one frame of latency. A topic's first view is compared with
  the other topics (ahead only: camera clocks may lag each other).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

#: a topic's learned camera id is settled once this many of its views carried it
CAMERA_ID_VOTES = 3


@dataclass
class Held:
    """A view waiting for its topic's next one: stamp (ns), arrival (clock ns), the view, which way it jumped."""

    stamp_ns: int
    arrival_ns: int
    item: Any
    ahead: bool


@dataclass
class Screened:
    """What StampGuard.offer decided: views to pass on now (stamp, item), in order; views dropped as
    lone outliers, with the reason; a confirmed jump back (from_ns, to_ns) to reset for first."""

    passed: List[Tuple[int, Any]] = field(default_factory=list)
    dropped: List[Tuple[Any, str]] = field(default_factory=list)
    jump_back: Optional[Tuple[int, int]] = None


@dataclass
class _Track:
    """A topic's last passed stamp and its arrival (None: nothing passed yet), and the view held."""

    stamp_ns: Optional[int] = None
    arrival_ns: int = 0
    held: Optional[Held] = None


class StampGuard:
    """Per-topic stamp screening (see the module docstring). max_jump_ns: the largest step one view
    may take its camera's stamps beyond (ahead) or behind the arrival clock, ns (> 0)."""

    def __init__(self, max_jump_ns: int):
        if max_jump_ns <= 0:
            raise ValueError(f"max_jump_ns: got {max_jump_ns}, expected > 0")
        self.max_jump_ns = int(max_jump_ns)
        self._tracks: Dict[str, _Track] = {}

    def reset(self) -> List[Any]:
        """Forget every topic's stamps (after a time jump); returns the views that were held."""
        held = [t.held.item for t in self._tracks.values() if t.held is not None]
        self._tracks.clear()
        return held

    def _lead(self, stamp_ns: int, arrival_ns: int, ref_stamp: int, ref_arrival: int) -> int:
        """How far stamp_ns runs ahead of ref_stamp beyond the clock time that passed, ns (< 0: behind)."""
        return stamp_ns - ref_stamp - max(0, arrival_ns - ref_arrival)

    def _first_lead(self, topic: str, stamp_ns: int, now_ns: int) -> Optional[int]:
        """A topic's first view against the most advanced other topic (None: no other topic yet)."""
        leads = [self._lead(stamp_ns, now_ns, t.stamp_ns, t.arrival_ns) for name, t in self._tracks.items()
                 if name != topic and t.stamp_ns is not None]
        return min(leads) if leads else None

    def offer(self, topic: str, stamp_ns: int, item: Any, now_ns: int) -> Screened:
        """One view of `topic` stamped stamp_ns, arriving at clock now_ns."""
        out = Screened()
        track = self._tracks.setdefault(topic, _Track())
        held = track.held
        if held is not None:
            track.held = None
            from_held = self._lead(stamp_ns, now_ns, held.stamp_ns, held.arrival_ns)
            if stamp_ns > held.stamp_ns and from_held <= self.max_jump_ns:  # it goes on from the held view
                if not held.ahead:
                    out.jump_back = (track.stamp_ns, held.stamp_ns)
                    out.dropped += [(item_, "time_jump") for item_ in self.reset()]
                    self._tracks[topic] = track = _Track()
                track.stamp_ns, track.arrival_ns = stamp_ns, now_ns
                out.passed += [(held.stamp_ns, held.item), (stamp_ns, item)]
                return out
            out.dropped.append((held.item, "stamp_outlier"))
        if track.stamp_ns is None:
            lead = self._first_lead(topic, stamp_ns, now_ns)
            jumps = lead is not None and lead > self.max_jump_ns  # ahead of the others (behind may be a clock offset)
        else:
            lead = self._lead(stamp_ns, now_ns, track.stamp_ns, track.arrival_ns)
            jumps = lead > self.max_jump_ns or stamp_ns < track.stamp_ns - self.max_jump_ns
        if jumps:
            track.held = Held(stamp_ns, now_ns, item, ahead=lead > 0)
            return out
        if track.stamp_ns is None or stamp_ns > track.stamp_ns:
            track.stamp_ns, track.arrival_ns = stamp_ns, now_ns
        out.passed.append((stamp_ns, item))  # small steps back (reordering, duplicates): the synchroniser's to judge
        return out


@dataclass
class Bound:
    """What CameraIdBinding.offer decided: views to pass on now, in order; (view, id) dropped as another
    camera's; (old id, new id) when the topic's id changed from what its first view said."""

    passed: List[Any] = field(default_factory=list)
    dropped: List[Tuple[Any, str]] = field(default_factory=list)
    rebound: Optional[Tuple[str, str]] = None


class CameraIdBinding:
    """A topic's camera id, learned from its first messages (see the module docstring).

    The first view's id is taken at once and its views pass, so a rig starts without delay. Until
    CAMERA_ID_VOTES views have carried it, a view with another id is held; if the next view carries
    that other id too, and the first id had only one view, the topic takes the new id and both held
    and new pass (the first view was the foreign one); otherwise the held view is dropped. After
    that, any other id is dropped.
    """

    def __init__(self, votes: int = CAMERA_ID_VOTES):
        if votes < 1:
            raise ValueError(f"votes: got {votes}, expected >= 1")
        self.votes = votes
        self.camera_id: Optional[str] = None
        self._agreed = 0
        self._held: Optional[Tuple[str, Any]] = None

    @property
    def settled(self) -> bool:
        return self._agreed >= self.votes

    def offer(self, camera_id: str, item: Any) -> Bound:
        out = Bound()
        if self.camera_id is None or camera_id == self.camera_id:
            self.camera_id = camera_id
            self._agreed += 1
            if self._held is not None:
                out.dropped.append((self._held[1], self._held[0]))
                self._held = None
            out.passed.append(item)
        elif self.settled:
            out.dropped.append((item, camera_id))
        elif self._held is not None and self._held[0] == camera_id and self._agreed < 2:
            out.rebound = (self.camera_id, camera_id)
            self.camera_id, self._agreed = camera_id, 2
            out.passed += [self._held[1], item]
            self._held = None
        else:
            if self._held is not None:
                out.dropped.append((self._held[1], self._held[0]))
            self._held = (camera_id, item)
        return out
