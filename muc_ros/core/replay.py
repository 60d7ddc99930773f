"""Offline replay: the live pipeline (encoders, synchroniser, fusion) run over a bag, no DDS.

Messages are taken in log-time order and go through the fusion node's own core
(muc_ros.core.fusion_core.FusionCore: validation, synchroniser, FusionPipeline, smoothing, output
rate limits) with the bag's log time as the clock, where the live node uses its node clock. Unlike
the node, which fuses each set as it completes, replay fuses the sets in batches (FusionCore
batch_size; FusionPipeline.fuse_prepared): several times the throughput, the same outputs in the same
order (to float rounding). With ViewEstimate topics in the bag only fusion runs (the fusion
checkpoint is the one shipped for the views' encoder_name unless the parameters name one); with
images only, an encoder backend turns every image into a ViewEstimate first through the encoder
node's own core (muc_ros.core.encoder_core.EncoderCore: every raw encoding and CompressedImage,
each camera's CameraInfo), so the backend sees exactly what the live node would give it (the
simulated backend reads the true body from the bag's ground-truth topic). The output bag holds
the inputs used plus FusedBody, the mesh and the RViz markers, each written at the log time its
synchronised set was completed. Warnings go to `warn(key, message)`, the first of each kind at least.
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
from muc_ros.core.encoder_core import EncoderCore
from muc_ros.core.fusion_core import FusionCore, FusionSettings, body_model_info, create_pipeline
from muc_ros.core.params import FUSION_PARAMS, expand_topic_name, node_values, validate_fusion
from muc_ros.geometry.types import BodyGroundTruth, BodyMesh, FusedBody, InvalidInput, ViewEstimate

VIEW_TYPE = C.VIEW_TYPE
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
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
    encoder: str = ""
    #: warning kind -> (how many, the first message)
    warnings: Dict[str, Tuple[int, str]] = field(default_factory=dict)

    @property
    def fused(self) -> int:
        return len(self.bodies)

    def warn(self, key: str, message: str) -> bool:
        """Record a warning; True for the first of its kind (key without what follows a ':')."""
        kind = key.split(":")[0]
        count, first = self.warnings.get(kind, (0, message))
        self.warnings[kind] = (count + 1, first)
        return count == 0

    def nothing_fused(self) -> str:
        """Why nothing was fused: the warnings' kinds and counts with the first message of each."""
        reasons = [f"{kind} x{count}: {first}" for kind, (count, first) in sorted(self.warnings.items())]
        if self.stats.counters.get("frames_without_person"):
            reasons.append(f"{self.stats.counters['frames_without_person']} images without a person")
        return "nothing was fused" + (" (" + "; ".join(reasons) + ")" if reasons else "")

    @property
    def realtime_factor(self) -> float:
        """Bag duration / wall time: how many times faster than real time the replay ran."""
        return self.bag_s / self.wall_s if self.wall_s > 0 else float("inf")


def _namespace(topic: str) -> str:
    """'/cam0/image' -> 'cam0' (the camera namespace of a per-camera topic)."""
    parts = [p for p in topic.split("/") if p]
    return parts[-2] if len(parts) >= 2 else parts[0]


INPUT_KINDS = ("auto", "views", "images")
IMAGE_TRANSPORTS = ("auto", "raw", "compressed")


@dataclass(frozen=True)
class CameraStream:
    """One camera's images in a bag: its id (the image topic's namespace), image topic and type,
    CameraInfo topic (image_transport's sibling 'camera_info', '' when the bag has none) and the
    ViewEstimate topic replay writes for it."""

    camera_id: str
    image_topic: str
    image_type: str
    info_topic: str
    view_topic: str


def image_streams(topics: Sequence[TopicSummary], transport: str = "auto") -> List[CameraStream]:
    """The bag's cameras: per image base topic the raw Image topic or `<base>/compressed`
    (image_transport's names); 'auto' takes the raw one where both are there."""
    if transport not in IMAGE_TRANSPORTS:
        raise ValueError(f"image_transport: got '{transport}', allowed: {', '.join(IMAGE_TRANSPORTS)}")
    present = {t.name: t.msgtype for t in topics if t.count}
    raw = {n for n, ty in present.items() if ty == IMAGE_TYPE}
    compressed = {(n[: -len("/compressed")] if n.endswith("/compressed") else n): n
                  for n, ty in present.items() if ty == COMPRESSED_TYPE}
    streams = []
    for base in sorted(raw | set(compressed)):
        if base in raw and transport in ("auto", "raw"):
            topic, kind = base, IMAGE_TYPE
        elif base in compressed and transport in ("auto", "compressed"):
            topic, kind = compressed[base], COMPRESSED_TYPE
        else:
            continue
        info = base.rsplit("/", 1)[0] + "/camera_info"
        camera = _namespace(base)
        streams.append(CameraStream(camera, topic, kind, info if present.get(info) == CAMERA_INFO_TYPE else "",
                                    f"/{camera}/view_estimate"))
    duplicated = sorted(c for c, n in Counter(s.camera_id for s in streams).items() if n > 1)
    if duplicated:
        raise BagError(f"image topics of camera '{duplicated[0]}': "
                       f"{', '.join(s.image_topic for s in streams if s.camera_id == duplicated[0])} "
                       "(one image topic per camera namespace)")
    return streams


def _select_inputs(path: Path, topics: Sequence[TopicSummary], kind: str,
                   transport: str = "auto") -> Tuple[str, List[str], List[CameraStream]]:
    """('views', ViewEstimate topics, []) or ('images', their view topics, camera streams); kind
    'auto' prefers views."""
    if kind not in INPUT_KINDS:
        raise ValueError(f"inputs: got '{kind}', allowed: {', '.join(INPUT_KINDS)}")
    views = [t.name for t in topics if t.msgtype == VIEW_TYPE and t.count]
    if kind in ("auto", "views") and views:
        return "views", views, []
    streams = image_streams(topics, transport) if kind in ("auto", "images") else []
    if streams:
        return "images", [s.view_topic for s in streams], streams
    wanted = {"auto": f"{VIEW_TYPE}, {IMAGE_TYPE} or {COMPRESSED_TYPE}", "views": VIEW_TYPE,
              "images": f"{IMAGE_TYPE} or {COMPRESSED_TYPE}"}[kind]
    listed = ", ".join(f"{t.name} ({t.msgtype}, {t.count})" for t in topics) or "no topics"
    raise BagError(f"{path}: no camera topics: expected {wanted} messages, found {listed}")


def encoder_of_views(reader: BagReader, view_topics: Sequence[str]) -> Tuple[str, Dict[str, tuple]]:
    """(encoder_name, {'task_tokens': shape, 'hand_tokens': shape}) of the first ViewEstimate in the bag."""
    for message in reader.messages(list(view_topics)):
        msg = reader.deserialize(message)
        shapes = {name: tuple(int(v) for v in np.asarray(getattr(msg, f"{name}_shape")).reshape(-1))
                  for name in ("task_tokens", "hand_tokens")}
        return str(msg.encoder_name), shapes
    return "", {}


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


def replay_bag(in_path: Path | str, out_path: Path | str, params: Optional[Dict[str, Any]] = None,
               pipeline=None, inputs: str = "auto", encoder: Optional[str] = None, encoder_seed: int = 0,
               overwrite: bool = False, progress: Optional[Callable[[int, int], None]] = None,
               batch_size: int = REPLAY_BATCH, workers: int = REPLAY_WORKERS, image_transport: str = "auto",
               warn: Optional[Callable[[str], None]] = None) -> ReplayResult:
    """Run the fusion node's pipeline over the bag at `in_path`; write `out_path` (directory or .mcap).

    params: fusion node parameters (muc_ros.core.params.FUSION_PARAMS names) over their defaults;
    without `encoder` among them the views' encoder_name (or, for images, the encoder backend) picks
    the shipped fusion checkpoint. pipeline: a FusionPipeline (default: created from params as the
    node creates it); its body model poses the smoothed mesh and colours the markers.
    inputs: 'views' (fuse the ViewEstimate topics), 'images' (run the encoder on the image topics
    first) or 'auto' (views when the bag has them). image_transport: 'raw' (sensor_msgs/Image),
    'compressed' (`<image>/compressed` CompressedImage) or 'auto' (raw where both are there).
    encoder: backend for images (None: 'simulated' when the bag has ground truth, else 'landmarks');
    encoder_seed: the simulated backend's seed. progress(n, total) gets the number of messages
    handled since its last call and the number the replay reads in all. batch_size: synchronised
    sets fused together (1 = one at a time, as the live node). workers: batches fused at once on
    threads of their own (FusionCore fusion_workers; 1 with batch_size 1). warn(message): called
    with the first warning of every kind (all are counted in ReplayResult.warnings). Raises BagError
    for bags that cannot be used (nothing is left at out_path then), ParameterError for bad
    parameters and CheckpointError when the fusion checkpoint does not fit the views' tokens.
    """
    from muc_ros.fusion.model import check_token_shapes

    in_path, out_path = Path(in_path), Path(out_path)
    params = dict(params or {})
    output = BagWriter(out_path, overwrite=overwrite, inputs=[in_path])  # refuses to replace the input, first
    with BagReader(in_path, verify=True) as reader:
        topics = reader.topics
        if reader.message_count == 0:
            raise BagError(f"{in_path}: the bag holds no messages")
        inputs, view_topics, streams = _select_inputs(in_path, topics, inputs, image_transport)
        gt_topics = [t.name for t in topics if t.msgtype == GROUND_TRUTH_TYPE]
        view_shapes: Dict[str, tuple] = {}
        if inputs == "images":
            encoder = encoder or ("simulated" if any(t.count for t in topics if t.name in gt_topics) else "landmarks")
            params.setdefault("encoder", encoder)  # the fusion checkpoint made for that encoder's tokens
        else:
            view_encoder, view_shapes = encoder_of_views(reader, view_topics)
            if "encoder" not in params and not params.get("fusion_checkpoint"):
                from muc_ros.core.backends import backend_names

                if view_encoder not in backend_names():
                    raise BagError(f"{in_path}: the views come from encoder '{view_encoder}', which has no shipped "
                                   "fusion checkpoint: give one with -p fusion_checkpoint:=PATH (or -p encoder:=NAME "
                                   f"of {', '.join(backend_names())})")
                params["encoder"] = view_encoder
        values = replay_values(params, view_topics)
        settings = FusionSettings.from_params(values)
        missing = [t for t in settings.view_topics if inputs == "views" and t not in view_topics]
        if missing:
            raise BagError(f"{in_path}: view topics {', '.join(missing)} (from the parameters) are not in the bag")
        by_name = {t.name: t for t in topics}
        if pipeline is None:
            pipeline = create_pipeline(values)
        if view_shapes and pipeline.expected_token_shapes:
            check_token_shapes(pipeline.expected_token_shapes, view_shapes,
                               pipeline.checkpoint_path or values["fusion_checkpoint"],
                               f"the bag's views (encoder '{params.get('encoder', '')}')")
        body_model = pipeline.body_model
        pose_body, region, parents = body_model_info(body_model)
        result = ReplayResult(output=out_path, inputs=inputs, view_topics=settings.view_topics,
                              stats=NodeStats("replay"), body_model=body_model, encoder=params.get("encoder", ""))

        def on_warning(key: str, message: str) -> None:
            if result.warn(key, message) and warn is not None:
                warn(message)

        for message in reader.messages(gt_topics):
            gt = C.ground_truth_from_msg(reader.deserialize(message))
            result.ground_truth[gt.stamp_ns] = gt
        started = time.perf_counter()
        info_topics = [s.info_topic for s in streams if s.info_topic]
        copied = (settings.view_topics if inputs == "views" else [s.image_topic for s in streams]) + info_topics \
            + gt_topics
        with output as writer:
            for name in copied:
                writer.add_topic(name, by_name[name].msgtype, qos=by_name[name].qos or (DEFAULT_QOS,))
            for stream in streams:
                writer.add_topic(stream.view_topic, VIEW_TYPE)
            writer.add_topic(FUSED_TOPIC, FUSED_TYPE)
            writer.add_topic(MESH_TOPIC, MESH_TYPE)
            writer.add_topic(MARKERS_TOPIC, MARKERS_TYPE)
            out = _OutputQueue(writer)
            backend = _create_backend(encoder, encoder_seed) if streams else None
            try:
                sink = _BagSink(out, result)
                core = FusionCore(settings, pipeline, sink, result.stats, warn=on_warning,
                                  pose_body=pose_body, vertex_region=region, parents=parents, batch_size=batch_size,
                                  emit_clock=sink.at, fusion_workers=workers if batch_size > 1 else 1)
                cameras = _camera_cores(streams, backend, encoder == "simulated", result.stats, on_warning)
                _run(reader, out, core, cameras, copied, progress)
            except BaseException:
                with contextlib.suppress(Exception):  # the first error is the one to report
                    out.calls.close()
                raise
            finally:
                if backend is not None:
                    backend.close()
            out.calls.close()  # every write done (or its error raised) before the bag is finished
            result.dropped = Counter(result.stats.drops) + Counter({f"sync_{k}": v for k, v in core.sync.drops.items()})
            if not result.bodies:  # a bag that decodes to nothing usable is an error, not an empty output
                raise BagError(f"{in_path}: {result.nothing_fused()}")
        result.wall_s = time.perf_counter() - started
        result.bag_s = reader.duration_ns / 1e9
    return result


@dataclass
class _Camera:
    """A camera stream of the bag with the encoder core that turns its images into views."""

    stream: CameraStream
    core: EncoderCore


def _create_backend(encoder: str, seed: int):
    from muc_ros.core.backends import create_backend

    return create_backend(encoder, **({"seed": seed} if encoder == "simulated" else {}))


def _camera_cores(streams: Sequence[CameraStream], backend, needs_truth: bool, stats: NodeStats,
                  warn: Callable[[str, str], None]) -> Dict[str, _Camera]:
    """Topic (image or camera_info) -> its camera, each with an EncoderCore of its own around the one
    backend (it keeps each camera's tracking state apart)."""
    out: Dict[str, _Camera] = {}
    for stream in streams:
        camera = _Camera(stream, EncoderCore(stream.camera_id, backend, stats, warn, needs_ground_truth=needs_truth,
                                             use_camera_info=bool(stream.info_topic),
                                             camera_info_source=stream.info_topic))
        out[stream.image_topic] = camera
        if stream.info_topic:
            out[stream.info_topic] = camera
    return out


def _deliver(writer: _OutputQueue, core: FusionCore, camera: _Camera, views: Sequence[ViewEstimate],
             log_time_ns: int) -> None:
    for view in views:
        writer.write_converted(camera.stream.view_topic, log_time_ns, C.view_to_msg, view)
        core.on_view(camera.stream.view_topic, view, log_time_ns)


def _on_message(reader: BagReader, writer: _OutputQueue, core: FusionCore, cameras: Dict[str, _Camera],
                message) -> None:
    """One view, image, CameraInfo or ground truth into the cores; InvalidInput for what cannot be used.

    A view's size is checked before it is decoded, as the live node does (max_message_size)."""
    if message.topic in core.settings.view_topics and message.topic not in cameras:
        if core.accept_size(message.topic, len(message.data)):
            core.on_view(message.topic, C.view_from_cdr(message.data, f"{reader.path}: topic {message.topic}, message "
                                                                      f"at log time {message.log_time_ns} ns: "),
                         message.log_time_ns)
        return
    try:
        msg = reader.deserialize(message)
    except BagError as exc:
        raise InvalidInput(str(exc), "undecodable") from None
    if message.topic in cameras:
        camera = cameras[message.topic]
        if message.topic == camera.stream.info_topic:
            views = camera.core.on_camera_info_msg(msg, message.log_time_ns)
        else:
            views = camera.core.on_image_msg(msg, message.log_time_ns)
        _deliver(writer, core, camera, views, message.log_time_ns)
    else:  # ground truth, for a simulated backend
        truth = C.ground_truth_from_msg(msg)
        for camera in {id(c): c for c in cameras.values()}.values():
            if camera.core.needs_ground_truth:
                _deliver(writer, core, camera, camera.core.on_ground_truth(truth, message.log_time_ns),
                         message.log_time_ns)


def _run(reader: BagReader, writer: _OutputQueue, core: FusionCore, cameras: Dict[str, _Camera], copied: List[str],
         progress: Optional[Callable[[int, int], None]]) -> None:
    total = sum(t.count for t in reader.topics if t.name in copied)
    fused_topics = set(core.settings.view_topics) | set(cameras)
    gt_for_cameras = any(c.core.needs_ground_truth for c in cameras.values())
    handled = 0
    now_ns = 0
    for message in reader.messages(copied):
        now_ns = message.log_time_ns
        writer.write(message.topic, message.log_time_ns, message.data)
        if message.topic in fused_topics or (gt_for_cameras and message.msgtype == GROUND_TRUTH_TYPE):
            try:
                _on_message(reader, writer, core, cameras, message)
            except InvalidInput as exc:
                camera = cameras.get(message.topic)
                if camera is not None:
                    camera.core.reject(message.topic, exc)
                else:
                    core.reject(message.topic, exc)
        core.tick(message.log_time_ns)
        handled += 1
        if progress is not None and handled % 64 == 0:
            progress(64, total)
    for camera in {id(c): c for c in cameras.values()}.values():
        _deliver(writer, core, camera, camera.core.flush(), now_ns)
    core.tick(now_ns + core.settings.max_wait_ns)  # the last sets, partial ones included, then the last batch
    core.close()
    if progress is not None:
        progress(handled % 64, total)
