"""Offline replay: the live pipeline (encoders, synchroniser, fusion) run over a bag, no DDS.

Messages are taken in log-time order and go through the fusion node's own core
(muc_ros.core.fusion_core.FusionCore: validation, synchroniser, FusionPipeline, smoothing, output
rate limits) with the bag's log time as the clock, where the live node uses its node clock. Unlike
the node, which fuses each set as it completes, replay fuses the sets in batches (FusionCore
batch_size; FusionPipeline.fuse_prepared): several times the throughput, the same outputs in the same
order (to float rounding). With ViewEstimate topics in the bag only fusion runs; with images only, an
encoder backend turns every image into a ViewEstimate first (the simulated backend reads the true
body from the bag's ground-truth topic). The output bag holds the inputs used plus FusedBody, the
mesh and the RViz markers, each written at the log time its synchronised set was completed.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from muc_ros.bag import convert as C
from muc_ros.bag.io import DEFAULT_QOS, BagError, BagReader, BagWriter, TopicSummary
from muc_ros.core.background import BackgroundCalls
from muc_ros.core.diagnostics import NodeStats
from muc_ros.core.fusion_core import FusionCore, FusionSettings, body_model_info, create_pipeline
from muc_ros.core.params import FUSION_PARAMS, expand_topic_name, node_values, validate_fusion
from muc_ros.geometry.types import BodyGroundTruth, BodyMesh, FusedBody, ImageFrame, InvalidInput, ViewEstimate

VIEW_TYPE = "muc_msgs/msg/ViewEstimate"
IMAGE_TYPE = "sensor_msgs/msg/Image"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
GROUND_TRUTH_TYPE = "muc_msgs/msg/BodyGroundTruth"
FUSED_TYPE = "muc_msgs/msg/FusedBody"
MESH_TYPE = "muc_msgs/msg/BodyMesh"
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
# the fusion node's outputs ('fused_body', 'mesh', 'markers') as a node in the root namespace names them
FUSED_TOPIC = "/fused_body"
MESH_TOPIC = "/mesh"
MARKERS_TOPIC = "/markers"
#: synchronised sets fused per batch offline (~0.5 s of a 30 Hz rig): measured on 2 cores with 2 workers,
#: 16 keeps both busy better than 32 (the last batch of a bag runs alone) and fuses as fast per set as 32
REPLAY_BATCH = 16
#: batches fused at once (FusionCore fusion_workers): one per core, two at most (measured on 2 cores)
REPLAY_WORKERS = max(1, min(2, os.cpu_count() or 1))


def replay_values(params: Dict[str, Any], view_topics: Sequence[str]) -> Dict[str, Any]:
    """The fusion node's parameter values: its defaults updated with `params`, validated by the node's
    own rules (muc_ros.core.params). view_topics (the bag's ViewEstimate topics) are used unless params
    name view_topics; relative names there are taken from the root namespace, as a node started
    without a namespace would."""
    values = node_values(FUSION_PARAMS, params, "fusion_node")
    values = validate_fusion(values if "view_topics" in params else {**values, "view_topics": list(view_topics)})
    values["view_topics"] = [expand_topic_name(t) for t in values["view_topics"]]
    return values


@dataclass
class ReplayResult:
    """What a replay did: counts, drops by reason, times (wall and bag, seconds), the fused bodies."""

    output: Path
    inputs: str  # "views" or "images"
    view_topics: List[str]
    stats: NodeStats
    dropped: Counter = field(default_factory=Counter)
    wall_s: float = 0.0
    bag_s: float = 0.0
    bodies: List[FusedBody] = field(default_factory=list)
    ground_truth: Dict[int, BodyGroundTruth] = field(default_factory=dict)
    body_model: Any = None

    @property
    def fused(self) -> int:
        return len(self.bodies)

    @property
    def realtime_factor(self) -> float:
        """Bag duration / wall time: how many times faster than real time the replay ran."""
        return self.bag_s / self.wall_s if self.wall_s > 0 else float("inf")


def _namespace(topic: str) -> str:
    """'/cam0/image' -> 'cam0' (the camera namespace of a per-camera topic)."""
    parts = [p for p in topic.split("/") if p]
    return parts[-2] if len(parts) >= 2 else parts[0]


INPUT_KINDS = ("auto", "views", "images")


def _select_inputs(path: Path, topics: Sequence[TopicSummary], kind: str) -> Tuple[str, List[str]]:
    """('views', ViewEstimate topics) or ('images', Image topics); kind 'auto' prefers views."""
    if kind not in INPUT_KINDS:
        raise ValueError(f"inputs: got '{kind}', allowed: {', '.join(INPUT_KINDS)}")
    found = {"views": [t.name for t in topics if t.msgtype == VIEW_TYPE and t.count],
             "images": [t.name for t in topics if t.msgtype == IMAGE_TYPE and t.count]}
    for candidate in (("views", "images") if kind == "auto" else (kind,)):
        if found[candidate]:
            return candidate, found[candidate]
    wanted = {"auto": f"{VIEW_TYPE} or {IMAGE_TYPE}", "views": VIEW_TYPE, "images": IMAGE_TYPE}[kind]
    listed = ", ".join(f"{t.name} ({t.msgtype}, {t.count})" for t in topics) or "no topics"
    raise BagError(f"{path}: no camera topics: expected {wanted} messages, found {listed}")


class _OutputQueue:
    """The output bag's writes, run in call order on a worker thread (BackgroundCalls): serialising,
    building the markers, compressing and checksumming overlap with the fusion of the next sets."""

    def __init__(self, writer: BagWriter):
        self.writer = writer
        self.calls = BackgroundCalls(max_pending=256, name=f"replay-writer {writer.path.name}")

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        self.calls.submit(self.writer.write, topic, log_time_ns, bytes(data))  # a copy: the reader's buffer moves on

    def write_converted(self, topic: str, log_time_ns: int, to_msg: Callable[[Any], Any], value: Any) -> None:
        """BagWriter.write_msg(to_msg(value)): value (a muc_ros.geometry.types object) converted on the worker too."""
        self.calls.submit(lambda: self.writer.write_msg(topic, log_time_ns, to_msg(value)))

    def write_built(self, topic: str, log_time_ns: int, build: Callable[[], bytes]) -> None:
        self.calls.submit(lambda: self.writer.write(topic, log_time_ns, build()))


class _BagSink:
    """FusionCore's outputs written into the output bag at now_ns: the bag time at which their set
    was completed (FusionCore's emit_clock sets it)."""

    def __init__(self, out: _OutputQueue, result: ReplayResult):
        self.out, self.result = out, result
        self.now_ns = 0

    def at(self, now_ns: int) -> None:
        self.now_ns = now_ns

    def fused_body(self, body: FusedBody) -> None:
        self.out.write_converted(FUSED_TOPIC, self.now_ns, C.fused_to_msg, body)
        self.result.bodies.append(body)

    def mesh(self, mesh: BodyMesh) -> None:
        self.out.write_converted(MESH_TOPIC, self.now_ns, C.mesh_to_msg, mesh)

    def markers(self, build: Callable[[], bytes]) -> None:
        self.out.write_built(MARKERS_TOPIC, self.now_ns, build)


class _ImageEncoder:
    """Image messages -> ViewEstimates with an encoder backend (image-only bags).

    CameraInfo (full-camera K and binning) gives the simulated backend each camera's intrinsics;
    binned images are scaled back up to the camera's resolution before they reach the backend.
    """

    def __init__(self, backend_name: str, seed: int, ground_truth: Dict[int, BodyGroundTruth], infos: Dict[str, Any]):
        self.backend_name, self.seed, self.ground_truth, self.infos = backend_name, seed, ground_truth, infos
        self._backend = None

    def _backend_for(self):
        if self._backend is None:
            from muc_ros.core.backends import create_backend

            options: Dict[str, Any] = {}
            if self.backend_name in ("simulated", "landmarks"):  # both take the rig's CameraInfo intrinsics
                options["intrinsics"] = {cam: tuple(float(v) for v in (i.k[0], i.k[4], i.k[2], i.k[5]))
                                         for cam, i in self.infos.items() if C.camera_info_intrinsics(i) is not None}
            if self.backend_name == "simulated":
                options["seed"] = self.seed
            self._backend = create_backend(self.backend_name, **options)
        return self._backend

    def estimate(self, camera_id: str, msg) -> Optional[ViewEstimate]:
        stamp = C.stamp_to_ns(msg.header.stamp)
        pixels = C.image_from_msg(msg)
        info = self.infos.get(camera_id)
        if info is not None and (info.binning_x > 1 or info.binning_y > 1):
            pixels = np.repeat(np.repeat(pixels, max(1, info.binning_y), 0), max(1, info.binning_x), 1)
        frame = ImageFrame(stamp_ns=stamp, camera_id=camera_id, frame_id=msg.header.frame_id, pixels=pixels,
                           ground_truth=self.ground_truth.get(stamp))
        return self._backend_for().estimate([frame])[0]


def replay_bag(in_path: Path | str, out_path: Path | str, params: Optional[Dict[str, Any]] = None,
               pipeline=None, inputs: str = "auto", encoder: str = "simulated", encoder_seed: int = 0,
               overwrite: bool = False, progress: Optional[Callable[[int, int], None]] = None,
               batch_size: int = REPLAY_BATCH, workers: int = REPLAY_WORKERS) -> ReplayResult:
    """Run the fusion node's pipeline over the bag at `in_path`; write `out_path` (directory or .mcap).

    params: fusion node parameters (muc_ros.core.params.FUSION_PARAMS names) over their defaults.
    pipeline: a FusionPipeline (default: created from params as the node creates it); its body model
    poses the smoothed mesh and colours the markers.
    inputs: 'views' (fuse the ViewEstimate topics), 'images' (run the encoder on the Image topics
    first) or 'auto' (views when the bag has them). encoder, encoder_seed: backend for images. progress(n, total) gets the number of
    messages handled since its last call and the number the replay reads in all. batch_size: synchronised sets fused
    together (1 = one at a time, as the live node). workers: batches fused at once on threads of their own
    (FusionCore fusion_workers; 1 with batch_size 1). Raises BagError for bags that cannot be used (nothing is left at
    out_path then) and ParameterError for bad parameters.
    """
    in_path, out_path = Path(in_path), Path(out_path)
    params = dict(params or {})
    with BagReader(in_path) as reader:
        topics = reader.topics
        if reader.message_count == 0:
            raise BagError(f"{in_path}: the bag holds no messages")
        inputs, input_topics = _select_inputs(in_path, topics, inputs)
        view_topics = input_topics if inputs == "views" else [f"/{_namespace(t)}/view_estimate" for t in input_topics]
        if inputs == "images":
            params.setdefault("encoder", encoder)  # the fusion checkpoint made for that encoder's tokens
        values = replay_values(params, view_topics)
        settings = FusionSettings.from_params(values)
        missing = [t for t in settings.view_topics if inputs == "views" and t not in input_topics]
        if missing:
            raise BagError(f"{in_path}: view topics {', '.join(missing)} (from the parameters) are not in the bag")
        by_name = {t.name: t for t in topics}
        gt_topics = [t.name for t in topics if t.msgtype == GROUND_TRUTH_TYPE]
        info_topics = [t.name for t in topics if t.msgtype == CAMERA_INFO_TYPE] if inputs == "images" else []
        if pipeline is None:
            pipeline = create_pipeline(values)
        body_model = pipeline.body_model
        pose_body, region, parents = body_model_info(body_model)
        result = ReplayResult(output=out_path, inputs=inputs, view_topics=settings.view_topics,
                              stats=NodeStats("replay"), body_model=body_model)
        for message in reader.messages(gt_topics):
            gt = C.ground_truth_from_msg(reader.deserialize(message))
            result.ground_truth[gt.stamp_ns] = gt
        infos: Dict[str, Any] = {}  # camera id -> its first CameraInfo
        for message in reader.messages(info_topics):
            infos.setdefault(_namespace(message.topic), reader.deserialize(message))
        started = time.perf_counter()
        copied = (settings.view_topics if inputs == "views" else input_topics) + info_topics + gt_topics
        with BagWriter(out_path, overwrite=overwrite) as writer:
            for name in copied:
                writer.add_topic(name, by_name[name].msgtype, qos=by_name[name].qos or (DEFAULT_QOS,))
            if inputs == "images":
                for name in view_topics:
                    writer.add_topic(name, VIEW_TYPE)
            writer.add_topic(FUSED_TOPIC, FUSED_TYPE)
            writer.add_topic(MESH_TOPIC, MESH_TYPE)
            writer.add_topic(MARKERS_TOPIC, MARKERS_TYPE)
            out = _OutputQueue(writer)
            try:
                sink = _BagSink(out, result)
                core = FusionCore(settings, pipeline, sink, result.stats, warn=lambda key, message: None,
                                  pose_body=pose_body, vertex_region=region, parents=parents, batch_size=batch_size,
                                  emit_clock=sink.at, fusion_workers=workers if batch_size > 1 else 1)
                encoder_ = _ImageEncoder(encoder, encoder_seed, result.ground_truth, infos) if inputs == "images" else None
                _run(reader, out, core, encoder_, dict(zip(input_topics, view_topics)), copied, progress)
            except BaseException:
                with contextlib.suppress(Exception):  # the first error is the one to report
                    out.calls.close()
                raise
            out.calls.close()  # every write done (or its error raised) before the bag is finished
        result.wall_s = time.perf_counter() - started
        result.bag_s = reader.duration_ns / 1e9
        result.dropped = Counter(result.stats.drops) + Counter({f"sync_{k}": v for k, v in core.sync.drops.items()})
    return result


def _on_input(reader: BagReader, writer: _OutputQueue, core: FusionCore, encoder: Optional[_ImageEncoder], topic: str,
              message) -> None:
    """One view (or image, through the encoder) into the core; InvalidInput for what cannot be used."""
    try:
        msg = reader.deserialize(message)
    except BagError as exc:
        raise InvalidInput(str(exc), "undecodable") from None
    if encoder is None:
        view = C.view_from_msg(msg)
    else:
        view = encoder.estimate(_namespace(message.topic), msg)
        if view is None:
            core.stats.drop("no_person")
            return
        writer.write_converted(topic, message.log_time_ns, C.view_to_msg, view)
    core.on_view(topic, view, message.log_time_ns)


def _run(reader: BagReader, writer: _OutputQueue, core: FusionCore, encoder: Optional[_ImageEncoder],
         view_topic_of: Dict[str, str], copied: List[str], progress: Optional[Callable[[int, int], None]]) -> None:
    total = sum(t.count for t in reader.topics if t.name in copied)
    handled = 0
    now_ns = 0
    for message in reader.messages(copied):
        now_ns = message.log_time_ns
        writer.write(message.topic, message.log_time_ns, message.data)
        topic = view_topic_of.get(message.topic)
        if topic is not None:
            try:
                _on_input(reader, writer, core, encoder, topic, message)
            except InvalidInput as exc:
                core.reject(topic, exc)
        core.tick(message.log_time_ns)
        handled += 1
        if progress is not None and handled % 64 == 0:
            progress(64, total)
    core.tick(now_ns + core.settings.max_wait_ns)  # the last sets, partial ones included, then the last batch
    core.close()
    if progress is not None:
        progress(handled % 64, total)
