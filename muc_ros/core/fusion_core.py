"""What the fusion node does, without rclpy: views in, synchronised sets fused, outputs handed to a sink.

The node (muc_ros.ros.fusion_node) converts messages at the edge and calls on_view / reject / tick;
everything else lives here so it is tested without DDS, with a fake pipeline if need be.
"""

from __future__ import annotations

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
                   max_future_ns=int(p["max_future"] * NS_PER_S), mesh_period_ns=period(p["mesh_rate"]),
                   marker_period_ns=period(p["marker_rate"]), marker_face_stride=p["marker_face_stride"],
                   smoothing=smoothing)


@dataclass
class _Completed:
    """A synchronised set as completed: the set, its stamp (ns), the clock then (ns)."""

    synced: SyncedSet
    stamp_ns: int
    clock_ns: int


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
    """

    def __init__(self, settings: FusionSettings, pipeline: Any, sink: FusionSink, stats: NodeStats,
                 warn: Callable[[str, str], None], pose_body: Optional[PoseBody] = None,
                 vertex_region: Optional[np.ndarray] = None, parents: Optional[np.ndarray] = None,
                 batch_size: int = 1, emit_clock: Optional[Callable[[int], None]] = None, fusion_workers: int = 1):
        if settings.smoothing is not None and pose_body is None:
            raise ValueError("smoothing needs pose_body to re-pose the mesh from the smoothed parameters")
        if batch_size < 1:
            raise ValueError(f"batch_size: got {batch_size}, expected >= 1")
        if fusion_workers < 1 or (fusion_workers > 1 and batch_size == 1):
            raise ValueError(f"fusion_workers: got {fusion_workers}, expected 1, or more with batch_size > 1")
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
        stats.expect(settings.view_topics)
        self.sync = ApproximateTimeSynchronizer(
            settings.view_topics, slop_ns=settings.slop_ns, queue_size=settings.queue_size,
            min_views=settings.min_views, max_wait_ns=settings.max_wait_ns, callback=self._fuse_set,
            inter_message_lower_bound_ns=settings.min_period_ns, on_error=self._on_sync_error)

    # --- input ------------------------------------------------------------------------------------

    @property
    def reference_camera(self) -> str:
        """The configured reference camera, else the first topic's camera (once known)."""
        return self.settings.reference_camera or self._camera_of_topic[self.settings.view_topics[0]]

    def on_view(self, topic: str, view: ViewEstimate, now_ns: int) -> bool:
        """A converted, validated view from `topic` at clock now_ns; False when it was dropped."""
        self._clock_ns = now_ns
        self.stats.received(topic, now_ns)
        expected = self._camera_of_topic.get(topic)
        if expected is None:
            return self.reject(topic, InvalidInput(f"view on unexpected topic '{topic}'", "unknown_topic"))
        if not expected:
            if view.camera_id in self._camera_of_topic.values():
                return self.reject(topic, InvalidInput(
                    f"camera '{view.camera_id}' on '{topic}' is already bound to another view topic", "unknown_camera"))
            self._camera_of_topic[topic] = expected = view.camera_id
        if view.camera_id != expected:
            return self.reject(topic, InvalidInput(
                f"camera '{view.camera_id}' on '{topic}', expected '{expected}'", "unknown_camera"))
        if view.stamp_ns - now_ns > self.settings.max_future_ns:
            return self.reject(topic, InvalidInput(
                f"view from '{view.camera_id}' stamped {(view.stamp_ns - now_ns) / 1e9:.3f} s in the future "
                f"(max_future {self.settings.max_future_ns / 1e9:g} s)", "future_stamp"))
        if self.sync.add(topic, view.stamp_ns, view, now_ns):
            return True
        reason = self.sync.last_refusal
        self.warn(f"sync_{reason}:{topic}", f"view from '{view.camera_id}' at {view.stamp_ns} ns dropped: {reason}")
        return False

    def reject(self, topic: str, error: InvalidInput) -> bool:
        """Count and (throttled) warn about a bad message from `topic`; always False."""
        self.stats.drop(error.reason)
        self.warn(f"{error.reason}:{topic}", f"dropped a message on '{topic}': {error}")
        return False

    def tick(self, now_ns: int) -> None:
        """Let time pass (a timer): partial sets for silent cameras go out here."""
        self._clock_ns = now_ns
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
                self._emit_batch(sets, lambda: self.pipeline.fuse_prepared(prepared))
            else:
                size = -(-len(queue) // (self._fusion_workers if wait else 1))
                for i in range(0, len(queue), size):
                    part = prepared[i:i + size]
                    self._running.append((sets[i:i + size], self._workers.submit(self.pipeline.fuse_prepared, part)))
        while self._running and (wait or len(self._running) >= self._fusion_workers or self._running[0][1].done()):
            sets, future = self._running.popleft()
            self._emit_batch(sets, future.result)

    def close(self) -> None:
        """flush() the last sets, then stop the fusion workers."""
        self.flush()
        if self._workers is not None:
            self._workers.shutdown()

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
        views: List[ViewEstimate] = list(synced.items.values())
        reference = self.reference_camera
        done = _Completed(synced, set_stamp_ns(views, reference), self._clock_ns)
        t0 = time.perf_counter()
        try:
            if self.batch_size == 1:
                out = self.pipeline.fuse(views, reference, done.stamp_ns)
            else:
                prepared = self.pipeline.prepare(views, reference, done.stamp_ns)
        except InvalidInput as exc:
            self.stats.drop(f"fusion_{exc.reason}")
            self.warn(f"fusion_{exc.reason}", f"set at {done.stamp_ns} ns not fused: {exc}")
            return
        if self.batch_size == 1:
            self._emit(done, out, (time.perf_counter() - t0) * 1e3)
            return
        self._queue.append((done, prepared))
        if len(self._queue) >= self.batch_size:
            self.flush(wait=False)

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

    def _emit(self, done: _Completed, out: Any, fuse_ms: float) -> None:
        """Smooth one fused set and hand body, mesh and markers (when due) to the sink.

        fuse_ms: the set's fusion time; FusedBody.latency_ms = that plus the smoothing here."""
        t0 = time.perf_counter()
        stamp = done.stamp_ns
        body = dataclasses.replace(out.body, stamp_ns=stamp)
        vertices, joints = out.vertices, out.joints
        if self._smoother is not None:
            body = dataclasses.replace(body, params=self._smoother(body.params, stamp))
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
        if self._due("mesh", stamp):
            self.sink.mesh(BodyMesh(stamp_ns=stamp, frame_id=body.frame_id,
                                    topology_id=self._topology_id(vertices, out.faces),
                                    vertices=np.asarray(vertices, np.float32), faces=np.asarray(out.faces, np.uint32)))
        if self._due("marker", stamp):
            self.sink.markers(functools.partial(_markers_cdr, vertices, self._mesh_layout(out.faces, len(vertices)),
                                                joints, body.frame_id, stamp, self.parents))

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
    encoder backend, body model '' = the embedded default)."""
    from muc_ros.fusion.pipeline import FusionPipeline

    return FusionPipeline.create(checkpoint=values["fusion_checkpoint"] or None,
                                 body_model_path=values["body_model_path"] or None,
                                 mode=values["fusion_mode"], device=values["device"],
                                 encoder_name=values["encoder"])
