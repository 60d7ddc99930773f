"""What the fusion node does, without rclpy: views in, synchronised sets fused, outputs handed to a sink.

The node (muc_ros.ros.fusion_node) converts messages at the edge and calls on_view / reject / tick;
everything else lives here so it is tested without DDS, with a fake pipeline if need be.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import time
import zlib
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Deque, Dict, List, Optional, Protocol, Sequence, Tuple

import numpy as np

from muc_ros.core.diagnostics import NodeStats, StatusReport
from muc_ros.core.shedding import SheddingWorker
from muc_ros.core.view_gate import CameraIdBinding, StampGuard
from muc_ros.fusion.pipeline import NETWORK_MODES
from muc_ros.fusion.smoothing import OneEuroConfig, SmplxSmoother
from muc_ros.geometry.types import NS_PER_S, BodyMesh, FusedBody, InvalidInput, SmplxParams, ViewEstimate
from muc_ros.sync import ApproximateTimeSynchronizer, SyncedSet
from muc_ros.viz.cdr import marker_array_cdr
from muc_ros.viz.markers import MeshLayout, body_markers


#: pose_body(params) -> (vertices (V, 3), joints (J, 3)) metres: re-poses the mesh after smoothing
PoseBody = Callable[[SmplxParams], Tuple[np.ndarray, np.ndarray]]


class FusionSink(Protocol):
    """Where the core's outputs go (the node's publishers, or a recorder in tests)."""

    def fused_body(self, body: FusedBody) -> None: ...

    def mesh(self, mesh: BodyMesh) -> None: ...

    def markers(self, build: Callable[[], bytes]) -> None:
        """build() -> the MarkerArray as CDR bytes; called where the sink likes (replay: its writer thread)."""


@dataclass
class FusionSettings:
    """The fusion node's parameters in the units the core uses (ns, periods); see params.FUSION_PARAMS."""

    view_topics: List[str]
    camera_ids: List[str]          # one per topic, '' = learn from the first message
    reference_camera: str
    slop_ns: int
    queue_size: int
    min_views: int
    max_wait_ns: int
    min_period_ns: int
    max_future_ns: int
    max_stamp_jump_ns: int
    max_message_bytes: int
    max_queue_delay_ns: int
    mesh_period_ns: Optional[int]  # None = no mesh output
    marker_period_ns: Optional[int]
    marker_face_stride: int
    smoothing: Optional[OneEuroConfig]

    @classmethod
    def from_params(cls, p: Dict[str, Any]) -> "FusionSettings":
        """From validated parameter values (muc_ros.core.params.validate_fusion)."""
        topics = list(p["view_topics"])
        ids = list(p["camera_ids"]) if p["camera_ids"] != [""] else [""] * len(topics)

        def period(rate: float) -> Optional[int]:
            return int(NS_PER_S / rate) if rate > 0 else None

        smoothing = OneEuroConfig(min_cutoff=p["smoothing.min_cutoff"], beta=p["smoothing.beta"],
                                  d_cutoff=p["smoothing.d_cutoff"]) if p["smoothing.enabled"] else None
        return cls(view_topics=topics, camera_ids=ids, reference_camera=p["reference_camera"],
                   slop_ns=int(p["slop"] * NS_PER_S), queue_size=p["queue_size"], min_views=p["min_views"],
                   max_wait_ns=int(p["max_wait"] * NS_PER_S), min_period_ns=int(p["min_period"] * NS_PER_S),
                   max_future_ns=int(p["max_future"] * NS_PER_S),
                   max_stamp_jump_ns=int(p["max_stamp_jump"] * NS_PER_S), max_message_bytes=p["max_message_size"],
                   max_queue_delay_ns=int(p["max_queue_delay"] * NS_PER_S), mesh_period_ns=period(p["mesh_rate"]),
                   marker_period_ns=period(p["marker_rate"]), marker_face_stride=p["marker_face_stride"],
                   smoothing=smoothing)


@dataclass
class _Completed:
    """A synchronised set as completed: the set, its stamp (ns), the clock then (ns), the reference
    camera then, when (time.perf_counter(), s: FusedBody.latency_ms counts from here), and whether its
    mesh and markers are due (the rate limits, decided in set order when the set is checked)."""

    synced: SyncedSet
    stamp_ns: int
    clock_ns: int
    reference: str
    completed_s: float
    mesh_due: bool = False
    marker_due: bool = False

    @property
    def needs_vertices(self) -> bool:
        return self.mesh_due or self.marker_due


def set_stamp_ns(views: Sequence[ViewEstimate], reference_camera: str) -> int:
    """The set's stamp: the reference view's when it is in the set, else the newest (FusedBody.msg)."""
    for v in views:
        if v.camera_id == reference_camera:
            return v.stamp_ns
    return max(v.stamp_ns for v in views)


def topology_id(num_vertices: int, faces: np.ndarray) -> str:
    """Names a face set: 'mesh-<V>-<crc32 of the faces>' (same mesh, same id, across runs)."""
    return f"mesh-{num_vertices}-{zlib.crc32(np.ascontiguousarray(faces, np.uint32).tobytes()):08x}"


class FusionCore:
    """Validates views, synchronises them, fuses each set, smooths, and emits body, mesh and markers.

    pipeline: an object with fuse(views, reference_camera_id, stamp_ns) -> FusionOutput (see
    muc_ros.fusion.pipeline). pose_body: needed when smoothing is on (the mesh follows the smoothed
    parameters). vertex_region (V,) and parents (J,) colour the mesh and draw the skeleton.
    warn(key, message): a throttled warning. Stamps of every output are the set's, never the clock's.

    batch_size > 1 (offline replay, where throughput counts and latency does not): each set is
    checked when the synchroniser completes it (pipeline.prepare, drops counted then) and fused
    batch_size sets at a time (pipeline.fuse_prepared); smoothing, rate limits and outputs then run
    per set in set order, as with batch_size 1, so the outputs are the same. flush() fuses the rest.
    fusion_workers > 1 (batched only) fuses that many batches at once on worker threads, one torch
    thread each: on 2 cores ~1.6x the throughput of one, and unlike 2 intra-op torch threads no op
    waits for a descheduled thread; batches are still emitted in order, from the calling thread.
    emit_clock(now_ns), if given, is called before a set's outputs go to the sink with the clock at
    which the set was completed (a batched set's outputs leave later than that).

    live_queue (the live node: latency counts, and a burst must not leave a backlog): completed sets
    are fused on a worker thread of their own (core.shedding.SheddingWorker), so views are taken in
    at decoding speed whatever the fusion does; at most live_queue sets wait, and when another set
    completes the oldest waiting one is dropped (drops.overload). Outputs then come from that
    thread; drain() waits for them.
    """

    def __init__(self, settings: FusionSettings, pipeline: Any, sink: FusionSink, stats: NodeStats,
                 warn: Callable[[str, str], None], pose_body: Optional[PoseBody] = None,
                 vertex_region: Optional[np.ndarray] = None, parents: Optional[np.ndarray] = None,
                 batch_size: int = 1, emit_clock: Optional[Callable[[int], None]] = None, fusion_workers: int = 1,
                 live_queue: Optional[int] = None):
        if settings.smoothing is not None and pose_body is None:
            raise ValueError("smoothing needs pose_body to re-pose the mesh from the smoothed parameters")
        if batch_size < 1:
            raise ValueError(f"batch_size: got {batch_size}, expected >= 1")
        if fusion_workers < 1 or (fusion_workers > 1 and batch_size == 1):
            raise ValueError(f"fusion_workers: got {fusion_workers}, expected 1, or more with batch_size > 1")
        if live_queue is not None and batch_size > 1:
            raise ValueError("live_queue is for sets fused one at a time (batch_size 1)")
        if batch_size > 1 and not hasattr(pipeline, "fuse_prepared"):
            raise ValueError(f"batch_size {batch_size} needs a pipeline with prepare / fuse_prepared "
                             f"(FusionPipeline), got {type(pipeline).__name__}")
        self.settings = settings
        self.pipeline = pipeline
        self.sink = sink
        self.stats = stats
        self.warn = warn
        self.pose_body = pose_body
        self.vertex_region = vertex_region
        self.parents = parents
        self._camera_of_topic: Dict[str, str] = dict(zip(settings.view_topics, settings.camera_ids))
        self._smoother = SmplxSmoother(settings.smoothing) if settings.smoothing else None
        self._periods = {"mesh": settings.mesh_period_ns, "marker": settings.marker_period_ns}
        self._last_out: Dict[str, int] = {}
        self._topology: Tuple[Optional[np.ndarray], str] = (None, "")
        self._layout: Tuple[Optional[np.ndarray], Optional[MeshLayout]] = (None, None)
        self.batch_size = batch_size
        self.emit_clock = emit_clock
        self._clock_ns = 0  # the clock of the latest on_view / tick: when a set completes
        self._queue: List[Tuple[_Completed, Any]] = []  # batched: (set, prepared set) waiting for fusion
        self._fusion_workers = fusion_workers
        self._workers = ThreadPoolExecutor(fusion_workers, "fusion") if fusion_workers > 1 else None
        self._running: Deque[Tuple[List[_Completed], Future]] = deque()  # batches being fused, oldest first
        self._live = None if live_queue is None else SheddingWorker(self._fuse_live, self._overloaded, live_queue,
                                                                    name="fusion-live")
        self._bindings = {t: CameraIdBinding() for t, cid in self._camera_of_topic.items() if not cid}
        self._guard = StampGuard(settings.max_stamp_jump_ns)
        self._last_jump: Optional[Tuple[str, int]] = None  # (what, the stamp it jumped to)
        self._pending: Optional[Tuple[FusionSettings, Optional[str]]] = None  # a live change not applied yet
        stats.expect(settings.view_topics)
        self.sync = ApproximateTimeSynchronizer(
            settings.view_topics, slop_ns=settings.slop_ns, queue_size=settings.queue_size,
            min_views=settings.min_views, max_wait_ns=settings.max_wait_ns, callback=self._fuse_set,
            inter_message_lower_bound_ns=settings.min_period_ns, on_error=self._on_sync_error)

    # --- live parameters --------------------------------------------------------------------------

    #: the settings a live change may touch (the node's live parameters); the others need a restart
    LIVE_FIELDS = ("slop_ns", "queue_size", "min_views", "max_wait_ns", "min_period_ns", "mesh_period_ns",
                   "marker_period_ns", "marker_face_stride", "smoothing")

    def reconfigure(self, settings: FusionSettings, fusion_mode: Optional[str] = None) -> None:
        """Take new live settings (and fusion mode): checked now (ValueError saying why they cannot
        be used), applied at the next on_view / tick, between two sets, never inside one."""
        fixed = [f.name for f in dataclasses.fields(FusionSettings)
                 if f.name not in self.LIVE_FIELDS and getattr(settings, f.name) != getattr(self.settings, f.name)]
        if fixed:
            raise ValueError(f"{', '.join(fixed)}: fixed while the node runs (restart it to change them)")
        if settings.smoothing is not None and self.pose_body is None:
            raise ValueError("smoothing needs pose_body to re-pose the mesh from the smoothed parameters")
        if fusion_mode in NETWORK_MODES and getattr(self.pipeline, "model", True) is None:
            raise ValueError(f"fusion_mode '{fusion_mode}': the node started in a mode without the fusion network "
                             f"and has none loaded; restart it with fusion_mode {fusion_mode}")
        if self.batch_size > 1:
            raise ValueError("live changes are for the node (batch_size 1)")
        self._pending = (settings, fusion_mode)

    def _apply_pending(self) -> None:
        if self._pending is None:
            return
        (new, fusion_mode), old = self._pending, self.settings
        self._pending = None
        with self._live.lock if self._live is not None else contextlib.nullcontext():  # not inside a live set
            self.settings = new
            if fusion_mode is not None and hasattr(self.pipeline, "mode"):
                self.pipeline.mode = fusion_mode
            if new.smoothing != old.smoothing:
                self._smoother = SmplxSmoother(new.smoothing) if new.smoothing else None
            self._periods = {"mesh": new.mesh_period_ns, "marker": new.marker_period_ns}
            if new.marker_face_stride != old.marker_face_stride:
                self._layout = (None, None)
        sync_fields = ("slop_ns", "queue_size", "min_views", "max_wait_ns", "min_period_ns")
        if any(getattr(new, f) != getattr(old, f) for f in sync_fields):
            self.sync = self.sync.reconfigured(new.slop_ns, new.queue_size, new.min_views, new.max_wait_ns,
                                               new.min_period_ns)

    # --- input ------------------------------------------------------------------------------------

    @property
    def reference_camera(self) -> str:
        """The configured reference camera, else the first topic's camera (once known)."""
        first = self.settings.view_topics[0]
        return self.settings.reference_camera or self._camera_of_topic.get(first) or \
            getattr(self._bindings.get(first), "camera_id", None) or ""

    def accept_fresh(self, topic: str, waited_ns: int) -> bool:
        """A view that waited waited_ns in the subscription queue before it was taken: False (counted as
        stale, not decoded) beyond max_queue_delay, so a backlog is worked off at the cost of taking it."""
        if waited_ns <= self.settings.max_queue_delay_ns:
            return True
        return self.reject(topic, InvalidInput(f"waited {waited_ns / 1e6:.0f} ms in the subscription queue "
                                               f"(max_queue_delay {self.settings.max_queue_delay_ns / 1e9:g} s)",
                                               "stale"))

    def accept_size(self, topic: str, num_bytes: int) -> bool:
        """A serialized view of num_bytes on `topic`, before it is decoded: False (counted as
        oversized) above max_message_size, so a huge message costs no decoding."""
        if num_bytes <= self.settings.max_message_bytes:
            return True
        return self.reject(topic, InvalidInput(f"{num_bytes} bytes, over max_message_size "
                                               f"{self.settings.max_message_bytes}", "oversized"))

    def on_view(self, topic: str, view: ViewEstimate, now_ns: int) -> bool:
        """A converted, validated view from `topic` at clock now_ns; False when it was dropped.

        A view may be held a little (view_gate): until its topic's first views agree on a camera id,
        or, after a jump of its stamp, until the camera's next view shows whether the jump was real.
        """
        self._apply_pending()
        self._follow_clock(now_ns)
        self.stats.received(topic, now_ns)
        expected = self._camera_of_topic.get(topic)
        if expected is None:
            return self.reject(topic, InvalidInput(f"view on unexpected topic '{topic}'", "unknown_topic"))
        if not expected:
            return self._learn(topic, view, now_ns)
        if view.camera_id != expected:
            return self.reject(topic, InvalidInput(
                f"camera '{view.camera_id}' on '{topic}', expected '{expected}'", "unknown_camera"))
        return self._screen(topic, view, now_ns)

    def _learn(self, topic: str, view: ViewEstimate, now_ns: int) -> bool:
        """A view of a topic that learns its camera id (CameraIdBinding)."""
        taken = {b.camera_id for t, b in self._bindings.items() if t != topic} | set(self._camera_of_topic.values())
        if view.camera_id in taken:
            return self.reject(topic, InvalidInput(
                f"camera '{view.camera_id}' on '{topic}' is already bound to another view topic", "unknown_camera"))
        binding = self._bindings[topic]
        bound = binding.offer(view.camera_id, view)
        if bound.rebound is not None:
            self.stats.count("camera_id_changes")
            self.warn(f"rebound:{topic}", f"'{topic}' is camera '{bound.rebound[1]}': its first view said "
                                          f"'{bound.rebound[0]}', the next ones '{bound.rebound[1]}'")
        for other, camera_id in bound.dropped:
            self.reject(topic, InvalidInput(f"camera '{camera_id}' on '{topic}', which its views bound to "
                                            f"'{binding.camera_id}'", "unknown_camera"))
        if binding.settled:
            self._camera_of_topic[topic] = binding.camera_id
            del self._bindings[topic]
        return all([self._screen(topic, v, now_ns) for v in bound.passed]) and bool(bound.passed)

    def _screen(self, topic: str, view: ViewEstimate, now_ns: int) -> bool:
        """The stamp checks (max_future, StampGuard), then the synchroniser."""
        if view.stamp_ns - now_ns > self.settings.max_future_ns:
            return self.reject(topic, InvalidInput(
                f"view from '{view.camera_id}' stamped {(view.stamp_ns - now_ns) / 1e9:.3f} s in the future "
                f"(max_future {self.settings.max_future_ns / 1e9:g} s)", "future_stamp"))
        screened = self._guard.offer(topic, view.stamp_ns, view, now_ns)
        for dropped, reason in screened.dropped:
            why = ("time jumped back before it was passed on" if reason == "time_jump" else
                   "its stamp jumped and the camera's next view did not follow it")
            self.reject(topic, InvalidInput(f"view from '{dropped.camera_id}' at {dropped.stamp_ns} ns: {why}", reason))
        if screened.jump_back is not None:
            before, after = screened.jump_back
            self.time_jump(f"stamps on '{topic}' went back from {before / 1e9:.3f} s to {after / 1e9:.3f} s", after)
        passed = True
        for stamp, item in screened.passed:
            if not self.sync.add(topic, stamp, item, now_ns):
                reason = self.sync.last_refusal
                self.warn(f"sync_{reason}:{topic}", f"view from '{item.camera_id}' at {stamp} ns dropped: {reason}")
                passed = False
        return passed

    def _follow_clock(self, now_ns: int) -> None:
        """Keep the clock; a clock that goes back (sim time restarted, a looped bag's /clock) resets."""
        if now_ns < self._clock_ns - self.settings.max_stamp_jump_ns:
            held = self._guard.reset()  # their arrival times are on the old clock
            if held:
                self.stats.drop("time_jump", len(held))
            recent = self._last_jump is not None and abs(now_ns - self._last_jump[1]) <= self.settings.max_stamp_jump_ns
            if not recent:  # unless the stamps jumped there already
                self.time_jump(f"clock went back from {self._clock_ns / 1e9:.3f} s to {now_ns / 1e9:.3f} s", now_ns)
        self._clock_ns = now_ns

    def time_jump(self, what: str, to_ns: int) -> None:
        """Time went back (what: which clock or stamps, from and to): start over as tf2 buffers do.

        Sets already complete (batched) are fused first; the synchroniser's pending views are dropped
        (sync drops.time_jump), and smoothing and the output rate limits start again. Counted in
        diagnostics as time_jumps, with last_time_jump saying what jumped."""
        self.flush()
        pending = self.sync.reset()
        if self._live is None:
            self._restart_outputs()
        else:
            with self._live.lock:  # the set being fused goes out first; the waiting ones are from before
                stale = self._live.clear()
                self.stats.drop("time_jump", len(stale))
                pending += len(stale)
                self._restart_outputs()
        self._last_jump = (what, to_ns)
        self.stats.count("time_jumps")
        self.warn("time_jump", f"time jumped back: {what}; synchroniser, smoothing and rate limits start again "
                               f"({pending} pending views dropped)")

    def reject(self, topic: str, error: InvalidInput) -> bool:
        """Count and (throttled) warn about a bad message from `topic`; always False."""
        self.stats.drop(error.reason)
        self.warn(f"{error.reason}:{topic}", f"dropped a message on '{topic}': {error}")
        return False

    def _restart_outputs(self) -> None:
        if self._smoother is not None:
            self._smoother.reset()
        self._last_out.clear()

    def tick(self, now_ns: int) -> None:
        """Let time pass (a timer): partial sets for silent cameras go out here."""
        self._apply_pending()
        self._follow_clock(now_ns)
        self.sync.tick(now_ns)

    def flush(self, wait: bool = True) -> None:
        """Fuse the sets queued for a batch (batch_size > 1; nothing to do otherwise) and emit them.

        With fusion workers the batch starts on a worker; wait=False emits only the batches done by
        then (at most fusion_workers stay running), wait=True all of them (the end of a replay: the
        last sets are split over the workers, so no core idles while one fuses them alone)."""
        queue, self._queue = self._queue, []
        if queue:
            sets, prepared = [done for done, _ in queue], [p for _, p in queue]
            if self._workers is None:
                wanted = self._with_vertices(sets)
                self._emit_batch(sets, lambda: self.pipeline.fuse_prepared(prepared, with_vertices=wanted))
            else:
                size = -(-len(queue) // (self._fusion_workers if wait else 1))
                for i in range(0, len(queue), size):
                    part, done = prepared[i:i + size], sets[i:i + size]
                    self._running.append((done, self._workers.submit(self.pipeline.fuse_prepared, part,
                                                                     with_vertices=self._with_vertices(done))))
        while self._running and (wait or len(self._running) >= self._fusion_workers or self._running[0][1].done()):
            sets, future = self._running.popleft()
            self._emit_batch(sets, future.result)

    def close(self) -> None:
        """flush() the last sets, then stop the fusion workers."""
        self.flush()
        if self._workers is not None:
            self._workers.shutdown()
        if self._live is not None:
            self._live.close()

    def drain(self, timeout_s: float = 10.0) -> bool:
        """live_queue: wait until every waiting set is fused and emitted (False on timeout)."""
        return self._live is None or self._live.drain(timeout_s)

    def _emit_batch(self, sets: List["_Completed"], fused: Callable[[], List[Any]]) -> None:
        """Emit every set of a batch in order; fused() -> their outputs (an error counts for each set)."""
        try:
            outputs = fused()
        except Exception as exc:  # noqa: BLE001 -- as the synchroniser does for a callback: count, warn, go on
            for done in sets:
                self._on_sync_error(done.synced, exc)
            return
        for done, out in zip(sets, outputs):
            try:
                self._emit(done, out, out.body.latency_ms)
            except Exception as exc:  # noqa: BLE001
                self._on_sync_error(done.synced, exc)

    # --- fusion -----------------------------------------------------------------------------------

    def _on_sync_error(self, synced: SyncedSet, exc: BaseException) -> None:
        self.stats.drop("fusion_error")
        self.warn(f"fusion_error:{type(exc).__name__}", f"fusing the set at {synced.newest_ns} ns failed: {exc!r}")

    def _fuse_set(self, synced: SyncedSet) -> None:
        """The synchroniser's callback: fuse the set now, hand it to the live worker, or queue it for a batch."""
        views: List[ViewEstimate] = list(synced.items.values())
        reference = self.reference_camera
        done = _Completed(synced, set_stamp_ns(views, reference), self._clock_ns, reference, time.perf_counter())
        if self._live is not None:
            self._live.put(done)
        elif self.batch_size == 1:
            self._fuse_one(done)
        else:
            try:
                prepared = self.pipeline.prepare(views, reference, done.stamp_ns)
            except InvalidInput as exc:
                self._not_fused(done, exc)
                return
            self._outputs_due(done)
            self._queue.append((done, prepared))
            if len(self._queue) >= self.batch_size:
                self.flush(wait=False)

    def _fuse_one(self, done: _Completed) -> None:
        views = list(done.synced.items.values())
        try:
            if hasattr(self.pipeline, "prepare"):
                prepared = self.pipeline.prepare(views, done.reference, done.stamp_ns)
                self._outputs_due(done)
                out = self.pipeline.fuse_prepared([prepared], with_vertices=self._with_vertices([done]))[0]
            else:  # a pipeline with fuse() alone: vertices always come
                out = self.pipeline.fuse(views, done.reference, done.stamp_ns)
                self._outputs_due(done)
        except InvalidInput as exc:
            self._not_fused(done, exc)
            return
        self._emit(done, out, (time.perf_counter() - done.completed_s) * 1e3)

    def _fuse_live(self, done: _Completed) -> None:
        """On the live worker: what the synchroniser's on_error does for an inline set, here."""
        try:
            self._fuse_one(done)
        except Exception as exc:  # noqa: BLE001 -- count, warn, go on with the next set
            self._on_sync_error(done.synced, exc)

    def _overloaded(self, done: _Completed) -> None:
        self.stats.drop("overload")
        self.warn("overload", f"fusion is behind: dropped the set at {done.stamp_ns} ns that waited longest "
                              f"(more than {self._live.depth} completed sets waiting)")

    def _not_fused(self, done: _Completed, exc: InvalidInput) -> None:
        self._count_masked(getattr(exc, "masked", {}))
        self.stats.drop(f"fusion_{exc.reason}")
        self.warn(f"fusion_{exc.reason}", f"set at {done.stamp_ns} ns not fused: {exc}")

    def _count_view_checks(self, out: Any, stamp: int) -> None:
        """Views the pipeline left out (by reason) or mirrored back: counted, outliers warned (throttled)."""
        masked = getattr(out, "masked", {}) or {}
        for reason in masked.values():
            self.stats.count(f"views_masked_{reason}")
        outliers = sorted(c for c, r in masked.items() if r == "outlier")
        if outliers:
            self.warn("outlier_view", f"set at {stamp} ns: view(s) {', '.join(outliers)} left out, every body joint "
                                      "disagreed with the other views")
        flipped = getattr(out, "flipped", []) or []
        if flipped:
            self.stats.count("views_flipped", len(flipped))

    def _outputs_due(self, done: _Completed) -> None:
        """Decide the set's mesh and markers (rate limits on set stamps, in set order)."""
        done.mesh_due, done.marker_due = self._due("mesh", done.stamp_ns), self._due("marker", done.stamp_ns)

    def _with_vertices(self, sets: Sequence[_Completed]) -> List[bool]:
        """Which sets need the pipeline's vertices: mesh or markers due, and no smoothing (which re-poses)."""
        return [self._smoother is None and done.needs_vertices for done in sets]

    def _emit(self, done: _Completed, out: Any, fuse_ms: float) -> None:
        """Smooth one fused set and hand body, mesh and markers (when due) to the sink.

        fuse_ms: the time since the set completed; FusedBody.latency_ms = that plus the smoothing here."""
        t0 = time.perf_counter()
        self._count_masked(getattr(out, "masked", {}))
        stamp = done.stamp_ns
        body = dataclasses.replace(out.body, stamp_ns=stamp)
        vertices, joints = out.vertices, out.joints
        if self._smoother is not None:
            body = dataclasses.replace(body, params=self._smoother(body.params, stamp))
            if done.needs_vertices:
                vertices, joints = self.pose_body(body.params)
        latency_ms = fuse_ms + (time.perf_counter() - t0) * 1e3
        body = dataclasses.replace(body, latency_ms=latency_ms)
        self.stats.latency(latency_ms)
        self.stats.count("sets_fused")
        self.stats.count(f"sets_with_{len(done.synced.items)}_views")
        self._count_view_checks(out, stamp)
        if done.synced.partial:
            self.stats.count("partial_sets")
        if self.emit_clock is not None:
            self.emit_clock(done.clock_ns)
        self.sink.fused_body(body)
        if done.mesh_due:
            self.sink.mesh(BodyMesh(stamp_ns=stamp, frame_id=body.frame_id,
                                    topology_id=self._topology_id(vertices, out.faces),
                                    vertices=np.asarray(vertices, np.float32), faces=np.asarray(out.faces, np.uint32)))
        if done.marker_due:
            self.sink.markers(functools.partial(_markers_cdr, vertices, self._mesh_layout(out.faces, len(vertices)),
                                                joints, body.frame_id, stamp, self.parents))

    def _count_masked(self, masked: Dict[str, str]) -> None:
        """Views the pipeline left out of a set (camera_id -> reason, e.g. token_shape), counted and warned
        about by reason."""
        for camera, reason in masked.items():
            self.stats.drop(reason)
            self.warn(f"masked_{reason}:{camera}", f"view from '{camera}' left out of a set: {reason}")

    def _due(self, output: str, stamp: int) -> bool:
        """Rate limit on the set stamps, so a bag replayed at any speed gives the same output.

        Stamps jitter by up to slop, so a set counts as due `slop` before its period is over.
        """
        period = self._periods[output]
        last = self._last_out.get(output)
        if period is None or (last is not None and stamp - last < period - self.settings.slop_ns):
            return False
        self._last_out[output] = stamp
        return True

    def _mesh_layout(self, faces: np.ndarray, num_vertices: int) -> MeshLayout:
        """The markers' per-region corner ids, made again only when the face array changes."""
        if self._layout[0] is not faces:
            self._layout = (faces, MeshLayout.of(faces, num_vertices, self.vertex_region,
                                                 self.settings.marker_face_stride))
        return self._layout[1]

    def _topology_id(self, vertices: np.ndarray, faces: np.ndarray) -> str:
        if self._topology[0] is not faces:
            self._topology = (faces, topology_id(len(vertices), faces))
        return self._topology[1]

    # --- diagnostics ------------------------------------------------------------------------------

    def report(self, now_ns: int) -> List[StatusReport]:
        """Diagnostics: input rate per view topic, sets fused / partial, latency p50/p95, drops by reason."""
        statuses = self.stats.report(now_ns, extra_drops={f"sync_{k}": v for k, v in self.sync.drops.items()})
        statuses[1].values["pending_views"] = str(self.sync.pending())
        if self._last_jump is not None:
            statuses[1].values["last_time_jump"] = self._last_jump[0]
        return statuses


def _markers_cdr(vertices: np.ndarray, layout: MeshLayout, joints: np.ndarray, frame_id: str, stamp_ns: int,
                 parents: Optional[np.ndarray]) -> bytes:
    """The body's MarkerArray (mesh per region, joints, skeleton) as CDR bytes."""
    return marker_array_cdr(body_markers(vertices, layout, joints, frame_id, stamp_ns, parents=parents))


def body_model_info(model: Any) -> Tuple[PoseBody, np.ndarray, np.ndarray]:
    """(pose_body, vertex_region (V,), parents (J,)) of a muc_ros.body BodyModel."""
    from muc_ros.body.body_io import run_body

    def pose_body(params: SmplxParams):
        out = run_body(model, [params])
        return out.vertices[0].numpy(), out.joints[0].numpy()

    return pose_body, model.vertex_region.numpy(), model.parents.numpy()


def create_pipeline(values: Dict[str, Any]):
    """The FusionPipeline the fusion parameters ask for (checkpoint '' = the one shipped for the views'
    encoder backend, body model '' = the embedded default). A checkpoint made for other tokens than
    the `encoder` backend's is refused here (CheckpointError), at start, not set by set later."""
    from muc_ros.core.backends import backend_token_shapes
    from muc_ros.fusion.pipeline import FusionPipeline

    return FusionPipeline.create(checkpoint=values["fusion_checkpoint"] or None,
                                 body_model_path=values["body_model_path"] or None,
                                 mode=values["fusion_mode"], device=values["device"],
                                 encoder_token_shapes=backend_token_shapes(values["encoder"]),
                                 encoder_name=values["encoder"], precision=values["network_precision"],
                                 srn_rate=values["srn_rate"], srn_tolerance_s=values["slop"])
