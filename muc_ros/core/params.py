"""Node parameters: names, types, defaults, ranges, descriptions and validation, as plain data (no rclpy).

One validation path: the nodes declare exactly these (muc_ros.ros.node_params) and check every value
at start and every live change with ParamSpec.validate / validate_fusion; offline replay, the demo and
eval check theirs with the same functions. muc_ros/config/muc.yaml documents each one. A value that
fails stops the node (or the command) with exit status 2, the parameter's name and what is allowed;
a live change that fails is refused with that reason and the old value is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Dict, Optional, Sequence, Tuple

from muc_ros.core.backends import backend_names
from muc_ros.geometry.types import FUSION_MODES


class ParameterError(ValueError):
    """An invalid parameter value: names the parameter, the value and what is allowed."""

    def __init__(self, name: str, value: Any, allowed: str):
        super().__init__(f"parameter '{name}': got {value!r}{_type_note(value)}, allowed: {allowed}")
        self.name = name


def _type_note(value: Any) -> str:
    kind = {bool: "a bool", int: "an integer", float: "a float", str: "a string"}.get(type(value))
    return f" ({kind})" if kind else ""


#: the value types of ROS parameters that muc_ros uses; a spec's default fixes which one it has
_KIND_WORDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
               list: "a list of strings"}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter. The default's type is the parameter's type: bool, int, float (an integer is
    accepted and converted), str or a list of strings; nothing converts between them (no 'false'
    string for a bool, no true for a number).

    Then, in this order: `choices` (strings), the range low..high (numbers; low excluded when
    low_open), `topics` (a list of valid ROS topic names), and check(value) -> bool, which
    `allowed` describes. unit: of a number, for messages and tables. live: the node takes a new
    value while it runs (ros2 param set); the others are read-only.
    """

    name: str
    default: Any
    description: str
    choices: Tuple[str, ...] = ()
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    unit: str = ""
    topics: bool = False
    check: Optional[Callable[[Any], bool]] = None
    allowed: str = ""
    live: bool = False

    @property
    def kind(self) -> type:
        return type(self.default)

    def allowed_text(self) -> str:
        """What the parameter accepts, in words (messages, the README table, the descriptor)."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.allowed:
            return self.allowed
        words = _KIND_WORDS[self.kind]
        if self.topics:
            words = "a list of unique ROS topic names"
        if self.low is not None and self.high is not None and not self.low_open:
            words += f" from {self.low:g} to {self.high:g}"
        elif self.low is not None:
            words += f" {'>' if self.low_open else '>='} {self.low:g}" + (f" and <= {self.high:g}" if self.high is not None else "")
        return words + (f" ({self.unit})" if self.unit else "")

    def validate(self, value: Any) -> Any:
        """The value in its canonical form (float for a number, list for a list); ParameterError if
        it has the wrong type or breaks a rule."""
        value = self._typed(value)
        if self.choices and value not in self.choices:
            raise ParameterError(self.name, value, self.allowed_text())
        if self.kind in (int, float) and not self._in_range(value):
            raise ParameterError(self.name, value, self.allowed_text())
        if self.topics:
            for topic in value:
                problem = topic_name_error(topic)
                if problem:
                    raise ParameterError(self.name, value, f"ROS topic names: '{topic}' {problem}")
        if self.check is not None and not self.check(value):
            raise ParameterError(self.name, value, self.allowed_text())
        return value

    def _typed(self, value: Any) -> Any:
        kind = self.kind
        if kind is float and type(value) is int:
            value = float(value)
        if kind is list and isinstance(value, tuple):
            value = list(value)
        if type(value) is not kind or (kind is list and not all(type(v) is str for v in value)):
            raise ParameterError(self.name, value, self.allowed_text())
        if kind is float and not math.isfinite(value):
            raise ParameterError(self.name, value, self.allowed_text())
        return value

    def _in_range(self, value: float) -> bool:
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            return False
        return self.high is None or value <= self.high


def topic_name_error(name: str) -> str:
    """'' for a valid ROS 2 topic name (relative, absolute or '~/...'), else what is wrong with it.

    The rules of rcl_validate_topic_name: not empty, no trailing '/', no '//', only letters, digits,
    '_' and '/', '~' only as the first character and followed by '/', no token starting with a
    digit. Substitutions ('{node}') are refused: they are not expanded here.
    """
    if not isinstance(name, str) or not name:
        return "is empty"
    if name.endswith("/"):
        return "ends with '/'"
    if "//" in name:
        return "contains '//'"
    for i, ch in enumerate(name):
        if ch == "~":
            if i != 0:
                return f"has '~' at position {i} (only allowed first)"
            if len(name) > 1 and name[1] != "/":
                return "has '~' not followed by '/'"
        elif not (ch.isascii() and (ch.isalnum() or ch in "_/")):
            return f"contains {ch!r} (allowed: letters, digits, '_', '/', a leading '~')"
    for token in name.lstrip("~").split("/"):
        if token and token[0].isdigit():
            return f"has a token starting with a digit ('{token}')"
    return ""


def expand_topic_name(name: str, namespace: str = "/", node_name: str = "") -> str:
    """A valid topic name made absolute the way rcl does: '~' = the node's name in its namespace,
    relative names under the namespace."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    if name.startswith("~"):
        return f"{ns}/{node_name}{name[1:]}"
    return name if name.startswith("/") else f"{ns}/{name}"


def _unique_names(v) -> bool:
    return len(v) == len(set(v)) and all(s for s in v)


def _device(v: str) -> bool:
    return v == "cpu" or v == "cuda" or (v.startswith("cuda:") and v[5:].isdigit())


QOS_RELIABILITY = ("reliable", "best_effort")
MAX_SECONDS = 3600.0
MAX_RATE_HZ = 1000.0
MAX_COUNT = 100_000
NETWORK_PRECISIONS = ("auto", "float32", "bfloat16")  # muc_ros.fusion.precision.PRECISIONS


def qos_specs(prefix: str, what: str, reliability: str = "reliable") -> Tuple[ParamSpec, ...]:
    return (
        ParamSpec(f"{prefix}.reliability", reliability, f"QoS reliability of {what}", choices=QOS_RELIABILITY),
        ParamSpec(f"{prefix}.depth", 10, f"QoS history depth (keep last N) of {what}", low=1, high=MAX_COUNT),
    )


ENCODER_PARAMS: Tuple[ParamSpec, ...] = (
    ParamSpec("camera_id", "", "id of this camera, unique in the rig; published in ViewEstimate.camera_id",
              check=bool, allowed="a non-empty string"),
    ParamSpec("backend", "simulated", "single-view encoder backend", choices=tuple(backend_names())),
    ParamSpec("checkpoint", "", "encoder checkpoint file ('' = the backend's default, where it has one)"),
    ParamSpec("device", "cpu", "torch device of the encoder, e.g. cpu, cuda, cuda:1", check=_device,
              allowed="cpu, cuda or cuda:<index>"),
    ParamSpec("box_source", "full_frame",
              "where the person box comes from: the whole image, or the 'person_box' topic "
              "(geometry_msgs/PolygonStamped, two points: min and max corner in pixels)",
              choices=("full_frame", "topic")),
    ParamSpec("body_model_path", "", "SMPL-X model file (.npz) for backends that pose a body ('' = the "
              "embedded default)"),
    ParamSpec("image_transport", "raw", "how images arrive, as image_transport names it: 'raw' subscribes "
              "`image` (sensor_msgs/Image, any sensor_msgs/image_encodings colour or mono format), 'compressed' "
              "subscribes `image/compressed` (sensor_msgs/CompressedImage, jpeg or png)",
              choices=("raw", "compressed")),
    ParamSpec("camera_info_topic", "camera_info", "sensor_msgs/CameraInfo topic of this camera (K, D, binning, "
              "ROI), paired with each image by the nearest stamp ('' = none: assume the backend's field of view)"),
    ParamSpec("camera_info_wait", 1.0, "seconds of images that wait for the first CameraInfo before the "
              "encoder goes on with its assumed field of view", low=0, high=MAX_SECONDS, unit="seconds"),
    ParamSpec("ground_truth_queue", 30, "simulated backend: images or ground-truth messages kept while "
              "waiting for their partner with the same stamp", low=1, high=MAX_COUNT),
    ParamSpec("max_stamp_jump", 0.25, "largest step one image may move the camera's stamps, seconds: an image "
              "further ahead of the previous one (beyond the time between their arrivals) or behind it waits for "
              "the next image; a lone outlier is dropped (stamp_outlier), a confirmed jump back (bag loop, seek, "
              "restart) starts the camera over (time_jumps)", low=0.0, low_open=True, high=MAX_SECONDS,
              unit="seconds"),
    *qos_specs("image_qos", "the image subscription (sensor data: best effort)", "best_effort"),
    *qos_specs("qos", "the view_estimate publisher and the ground_truth subscription"),
)

FUSION_PARAMS: Tuple[ParamSpec, ...] = (
    ParamSpec("view_topics", ["cam0/view_estimate", "cam1/view_estimate", "cam2/view_estimate",
                              "cam3/view_estimate"],
              "ViewEstimate topics to fuse, one per camera (relative names follow the node's namespace)",
              topics=True, check=lambda v: len(v) >= 1 and _unique_names(v),
              allowed="a non-empty list of unique ROS topic names"),
    ParamSpec("camera_ids", [""], "camera id expected on each view topic, same order; [''] = take each "
              "topic's id from its first 3 agreeing messages. A message with another id is dropped (unknown_camera)",
              check=lambda v: v == [""] or _unique_names(v), allowed="[''] or a list of unique non-empty ids"),
    ParamSpec("reference_camera", "", "camera whose optical frame the fused body is expressed in "
              "('' = the first camera)"),
    ParamSpec("slop", 0.02, "widest time spread of a synchronised set, seconds", low=0.0, high=10.0,
              unit="seconds", live=True),
    ParamSpec("queue_size", 10, "messages held per view topic while waiting for a set", low=1, high=10_000,
              live=True),
    ParamSpec("min_views", 1, "fewest views a partial set may have (a camera is silent or lagging)", low=1,
              high=1024, allowed="an integer from 1 to len(view_topics)", live=True),
    ParamSpec("max_wait", 0.1, "seconds a view waits for the others before a partial set is fused",
              low=0.0, high=10.0, unit="seconds", live=True),
    ParamSpec("min_period", 0.02, "shortest time between two frames of one camera, seconds; lets a set go "
              "out as soon as it is complete (0 = wait for the next frame to be sure)", low=0.0, high=10.0,
              allowed="a number from 0 to 10 (seconds), below the cameras' frame period", live=True),
    ParamSpec("max_future", 1.0, "views stamped further than this ahead of the node's clock are dropped, "
              "seconds", low=0.0, low_open=True, high=MAX_SECONDS, unit="seconds"),
    ParamSpec("max_stamp_jump", 0.25, "largest step one view may move its camera's stamps, seconds: a view further "
              "ahead of the previous one (beyond the time between their arrivals) or behind it waits for the "
              "camera's next view; a lone outlier is dropped (stamp_outlier), a confirmed jump back (bag loop, "
              "seek, restart) or a clock going back resets synchroniser, smoothing and rate limits (time_jumps)",
              low=0.0, low_open=True, high=MAX_SECONDS, unit="seconds"),
    ParamSpec("max_message_size", 4 * 1024 * 1024, "views larger than this many bytes (serialized) are dropped on "
              "arrival, before any decoding (drops.oversized); a ViewEstimate with SMPLer-X tokens takes ~100 kB",
              low=1024, high=2**31 - 1, unit="bytes"),
    ParamSpec("max_queue_delay", 0.5, "views that waited longer than this in the subscription queue (from their "
              "reception by DDS to being taken) are dropped undecoded (drops.stale), so after a burst or a stall the "
              "node catches up at once, seconds", low=0.0, low_open=True, high=MAX_SECONDS, unit="seconds"),
    ParamSpec("fusion_queue", 10, "completed sets that may wait for the fusion network, which runs beside the "
              "reception; when another set completes, the oldest waiting one is dropped (drops.overload), so a "
              "burst leaves no backlog", low=1, high=MAX_COUNT),
    ParamSpec("encoder", "simulated", "encoder backend the views come from: picks the shipped fusion checkpoint "
              "made for its token space when fusion_checkpoint is ''", choices=tuple(backend_names())),
    ParamSpec("fusion_checkpoint", "", "fusion network checkpoint ('' = the one shipped for `encoder`)"),
    ParamSpec("body_model_path", "", "SMPL-X model file (.npz) ('' = the embedded default body model)"),
    ParamSpec("fusion_mode", "jrn+srn", "how views are fused", choices=FUSION_MODES, live=True),
    ParamSpec("srn_rate", 0.0, "jrn+srn: most SRN passes (UV maps + U-Net: betas and expression weights) per second "
              "of set stamps; the sets between mix their own betas and expression with each camera's last SRN "
              "logits (0 = every set)", low=0.0, high=MAX_RATE_HZ, unit="Hz"),
    ParamSpec("network_precision", "auto", "precision of the JRN and SRN products: bfloat16 runs them on the "
              "CPU's bf16 units (AMX, AVX-512 BF16) through oneDNN, within a stated tolerance of float32; auto = "
              "bfloat16 only where the CPU has native bf16", choices=NETWORK_PRECISIONS),
    ParamSpec("device", "cpu", "torch device of the fusion network", check=_device,
              allowed="cpu, cuda or cuda:<index>"),
    ParamSpec("mesh_rate", 15.0, "most BodyMesh messages per second on 'mesh' (0 = off)", low=0.0,
              high=MAX_RATE_HZ, unit="Hz", live=True),
    ParamSpec("marker_rate", 10.0, "most MarkerArray messages per second on 'markers' (0 = off)", low=0.0,
              high=MAX_RATE_HZ, unit="Hz", live=True),
    ParamSpec("marker_face_stride", 1, "draw every N-th mesh face in the markers (1 = full mesh)", low=1,
              high=MAX_COUNT, live=True),
    ParamSpec("smoothing.enabled", False, "One-Euro temporal smoothing of the fused parameters", live=True),
    ParamSpec("smoothing.min_cutoff", 1.0, "One-Euro cut-off at rest, Hz (lower = smoother, more lag)",
              low=0.0, low_open=True, high=MAX_RATE_HZ, unit="Hz", live=True),
    ParamSpec("smoothing.beta", 0.5, "One-Euro speed coefficient (higher = less lag in fast motion)",
              low=0.0, high=MAX_RATE_HZ, live=True),
    ParamSpec("smoothing.d_cutoff", 1.0, "One-Euro cut-off of the speed estimate, Hz", low=0.0, low_open=True,
              high=MAX_RATE_HZ, unit="Hz", live=True),
    ParamSpec("diagnostics_period", 1.0, "seconds between /diagnostics messages", low=0.0, low_open=True,
              high=MAX_SECONDS, unit="seconds"),
    ParamSpec("tf.enabled", True, "publish the body's frame body_<id> on /tf (REP-155: at the hips' mid point, "
              "x forward, z up; parent: the reference camera's optical frame)"),
    ParamSpec("hri.enabled", False, "publish ROS4HRI topics: /humans/bodies/tracked (hri_msgs/IdsList) and "
              "/humans/bodies/<id>/joint_states (sensor_msgs/JointState, human_description's joints)"),
    ParamSpec("hri.lost_after", 1.0, "a body not fused for this long is no longer tracked, and the next one gets "
              "a new id, seconds", low=0.0, low_open=True, high=MAX_SECONDS, unit="seconds"),
    *qos_specs("qos", "the view subscriptions and the fused_body, mesh and markers publishers"),
)

#: parameters every rclpy node has (rclpy declares them): accepted in parameter files and by replay,
#: which has no clock of its own to switch (the bag's log time is its clock)
BUILTIN_NODE_PARAMS: Tuple[ParamSpec, ...] = (
    ParamSpec("use_sim_time", False, "take the time from /clock (rclpy)"),
    ParamSpec("start_type_description_service", True, "offer the type description service (rclpy)"),
)


def validate(specs: Sequence[ParamSpec], values: Dict[str, Any]) -> Dict[str, Any]:
    """Every value checked against its spec; returns them in canonical form (ints as floats for
    numbers, ...); raises ParameterError on the first bad one."""
    return {**values, **{spec.name: spec.validate(values[spec.name]) for spec in specs}}


def validate_fusion(values: Dict[str, Any], namespace: str = "/", node_name: str = "fusion_node") -> Dict[str, Any]:
    """Fusion parameters, including the checks that relate two of them; view topics are compared as
    the node in `namespace` resolves them (a relative and an absolute name of one topic are refused)."""
    values = validate(FUSION_PARAMS, values)
    topics = values["view_topics"]
    resolved: Dict[str, str] = {}
    for topic in topics:
        full = expand_topic_name(topic, namespace, node_name)
        if full in resolved:
            raise ParameterError("view_topics", topics, f"unique topics: '{resolved[full]}' and '{topic}' are both "
                                                        f"{full} in namespace {namespace}")
        resolved[full] = topic
    if values["min_views"] > len(topics):
        raise ParameterError("min_views", values["min_views"], f"an integer from 1 to {len(topics)} (len(view_topics))")
    ids = values["camera_ids"]
    if ids != [""] and len(ids) != len(topics):
        raise ParameterError("camera_ids", ids, f"[''] or {len(topics)} ids, one per view topic")
    ref = values["reference_camera"]
    if ref and ids != [""] and ref not in ids:
        raise ParameterError("reference_camera", ref, "'' or one of camera_ids: " + ", ".join(ids))
    return values


def node_values(specs: Sequence[ParamSpec], given: Dict[str, Any], node: str) -> Dict[str, Any]:
    """The defaults of `specs` updated with `given` (a parameter file, -p options), for an offline run
    of `node`: a name that is neither one of specs nor an rclpy built-in is refused (a typo would
    otherwise be ignored); built-ins are type-checked and dropped."""
    values = {spec.name: spec.default for spec in specs}
    builtin = {spec.name: spec for spec in BUILTIN_NODE_PARAMS}
    for name, value in given.items():
        if name in builtin:
            builtin[name].validate(value)
        elif name not in values:
            raise ParameterError(name, value, f"a {node} parameter: " + ", ".join(sorted(values)))
        else:
            values[name] = value
    return values


def markdown_table(specs: Sequence[ParamSpec]) -> str:
    """The README's parameter table for `specs` (a test keeps the README equal to this)."""
    rows = ["| parameter | default | allowed | live | description |", "|---|---|---|---|---|"]
    for spec in specs:
        rows.append(f"| `{spec.name}` | `{spec.default!r}` | {spec.allowed_text()} | {'yes' if spec.live else ''} "
                    f"| {spec.description} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print("### encoder_node\n\n" + markdown_table(ENCODER_PARAMS) + "\n\n### fusion_node\n\n" + markdown_table(FUSION_PARAMS))
