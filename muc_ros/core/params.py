"""Node parameters: names, defaults, descriptions and validation, as plain data (no rclpy).

The nodes declare exactly these (muc_ros.ros.node_params), muc_ros/config/muc.yaml documents each one, and
a value that fails its check stops the node at start with the parameter's name and what is allowed.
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
        super().__init__(f"parameter '{name}': got {value!r}, allowed: {allowed}")
        self.name = name


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default (its type is the parameter's type), description, and either a fixed
    set of choices or a check(value) -> bool described by `allowed`."""

    name: str
    default: Any
    description: str
    choices: Tuple[str, ...] = ()
    check: Optional[Callable[[Any], bool]] = None
    allowed: str = ""

    def validate(self, value: Any) -> Any:
        if self.choices and value not in self.choices:
            raise ParameterError(self.name, value, "one of " + ", ".join(self.choices))
        if self.check is not None and not self.check(value):
            raise ParameterError(self.name, value, self.allowed)
        return value


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v) and v > 0


def _non_negative(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v) and v >= 0


def _unique_names(v) -> bool:
    return len(v) == len(set(v)) and all(isinstance(s, str) and s for s in v)


QOS_RELIABILITY = ("reliable", "best_effort")
NETWORK_PRECISIONS = ("auto", "float32", "bfloat16")  # muc_ros.fusion.precision.PRECISIONS


def qos_specs(prefix: str, what: str, reliability: str = "reliable") -> Tuple[ParamSpec, ...]:
    return (
        ParamSpec(f"{prefix}.reliability", reliability, f"QoS reliability of {what}", choices=QOS_RELIABILITY),
        ParamSpec(f"{prefix}.depth", 10, f"QoS history depth (keep last N) of {what}",
                  check=lambda v: isinstance(v, int) and v >= 1, allowed="an integer >= 1"),
    )


ENCODER_PARAMS: Tuple[ParamSpec, ...] = (
    ParamSpec("camera_id", "", "id of this camera, unique in the rig; published in ViewEstimate.camera_id",
              check=lambda v: bool(v), allowed="a non-empty string"),
    ParamSpec("backend", "simulated", "single-view encoder backend", choices=tuple(backend_names())),
    ParamSpec("checkpoint", "", "encoder checkpoint file ('' = the backend's default, where it has one)"),
    ParamSpec("device", "cpu", "torch device of the encoder, e.g. cpu, cuda, cuda:1",
              check=lambda v: v == "cpu" or v == "cuda" or (v.startswith("cuda:") and v[5:].isdigit()),
              allowed="cpu, cuda or cuda:<index>"),
    ParamSpec("box_source", "full_frame",
              "where the person box comes from: the whole image, or the 'person_box' topic "
              "(geometry_msgs/PolygonStamped, two points: min and max corner in pixels)",
              choices=("full_frame", "topic")),
    ParamSpec("body_model_path", "", "SMPL-X model file (.npz) for backends that pose a body ('' = the "
              "embedded default)"),
    ParamSpec("ground_truth_queue", 30, "simulated backend: images or ground-truth messages kept while "
              "waiting for their partner with the same stamp",
              check=lambda v: isinstance(v, int) and v >= 1, allowed="an integer >= 1"),
    *qos_specs("image_qos", "the image subscription (sensor data: best effort)", "best_effort"),
    *qos_specs("qos", "the view_estimate publisher and the ground_truth subscription"),
)

FUSION_PARAMS: Tuple[ParamSpec, ...] = (
    ParamSpec("view_topics", ["cam0/view_estimate", "cam1/view_estimate", "cam2/view_estimate",
                              "cam3/view_estimate"],
              "ViewEstimate topics to fuse, one per camera (relative names follow the node's namespace)",
              check=lambda v: len(v) >= 1 and _unique_names(v), allowed="a non-empty list of unique topic names"),
    ParamSpec("camera_ids", [""], "camera id expected on each view topic, same order; [''] = take each "
              "topic's id from its first message. A message with another id is dropped (unknown_camera)",
              check=lambda v: v == [""] or _unique_names(v), allowed="[''] or a list of unique non-empty ids"),
    ParamSpec("reference_camera", "", "camera whose optical frame the fused body is expressed in "
              "('' = the first camera)"),
    ParamSpec("slop", 0.02, "widest time spread of a synchronised set, seconds", check=_non_negative,
              allowed="a number >= 0 (seconds)"),
    ParamSpec("queue_size", 10, "messages held per view topic while waiting for a set",
              check=lambda v: isinstance(v, int) and v >= 1, allowed="an integer >= 1"),
    ParamSpec("min_views", 1, "fewest views a partial set may have (a camera is silent or lagging)",
              check=lambda v: isinstance(v, int) and v >= 1, allowed="an integer >= 1 and <= len(view_topics)"),
    ParamSpec("max_wait", 0.1, "seconds a view waits for the others before a partial set is fused",
              check=_non_negative, allowed="a number >= 0 (seconds)"),
    ParamSpec("min_period", 0.02, "shortest time between two frames of one camera, seconds; lets a set go "
              "out as soon as it is complete (0 = wait for the next frame to be sure)", check=_non_negative,
              allowed="a number >= 0 (seconds), below the cameras' frame period"),
    ParamSpec("max_future", 1.0, "views stamped further than this ahead of the node's clock are dropped, "
              "seconds", check=_positive, allowed="a number > 0 (seconds)"),
    ParamSpec("encoder", "simulated", "encoder backend the views come from: picks the shipped fusion checkpoint "
              "made for its token space when fusion_checkpoint is ''", choices=tuple(backend_names())),
    ParamSpec("fusion_checkpoint", "", "fusion network checkpoint ('' = the one shipped for `encoder`)"),
    ParamSpec("body_model_path", "", "SMPL-X model file (.npz) ('' = the embedded default body model)"),
    ParamSpec("fusion_mode", "jrn+srn", "how views are fused", choices=FUSION_MODES),
    ParamSpec("srn_rate", 0.0, "jrn+srn: most SRN passes (UV maps + U-Net: betas and expression weights) per second "
              "of set stamps; the sets between mix their own betas and expression with each camera's last SRN "
              "logits (0 = every set)", check=_non_negative, allowed="a number >= 0 (Hz)"),
    ParamSpec("network_precision", "auto", "precision of the JRN and SRN products: bfloat16 runs them on the "
              "CPU's bf16 units (AMX, AVX-512 BF16) through oneDNN, within a stated tolerance of float32; auto = "
              "bfloat16 only where the CPU has native bf16", choices=NETWORK_PRECISIONS),
    ParamSpec("device", "cpu", "torch device of the fusion network",
              check=lambda v: v == "cpu" or v == "cuda" or (v.startswith("cuda:") and v[5:].isdigit()),
              allowed="cpu, cuda or cuda:<index>"),
    ParamSpec("mesh_rate", 15.0, "most BodyMesh messages per second on 'mesh' (0 = off)", check=_non_negative,
              allowed="a number >= 0 (Hz)"),
    ParamSpec("marker_rate", 10.0, "most MarkerArray messages per second on 'markers' (0 = off)",
              check=_non_negative, allowed="a number >= 0 (Hz)"),
    ParamSpec("marker_face_stride", 1, "draw every N-th mesh face in the markers (1 = full mesh)",
              check=lambda v: isinstance(v, int) and v >= 1, allowed="an integer >= 1"),
    ParamSpec("smoothing.enabled", False, "One-Euro temporal smoothing of the fused parameters"),
    ParamSpec("smoothing.min_cutoff", 1.0, "One-Euro cut-off at rest, Hz (lower = smoother, more lag)",
              check=_positive, allowed="a number > 0 (Hz)"),
    ParamSpec("smoothing.beta", 0.5, "One-Euro speed coefficient (higher = less lag in fast motion)",
              check=_non_negative, allowed="a number >= 0"),
    ParamSpec("smoothing.d_cutoff", 1.0, "One-Euro cut-off of the speed estimate, Hz", check=_positive,
              allowed="a number > 0 (Hz)"),
    ParamSpec("diagnostics_period", 1.0, "seconds between /diagnostics messages", check=_positive,
              allowed="a number > 0 (seconds)"),
    ParamSpec("tf.enabled", True, "publish the body's frame body_<id> on /tf (REP-155: at the hips' mid point, "
              "x forward, z up; parent: the reference camera's optical frame)"),
    ParamSpec("hri.enabled", False, "publish ROS4HRI topics: /humans/bodies/tracked (hri_msgs/IdsList) and "
              "/humans/bodies/<id>/joint_states (sensor_msgs/JointState, human_description's joints)"),
    ParamSpec("hri.lost_after", 1.0, "a body not fused for this long is no longer tracked, and the next one gets "
              "a new id, seconds", check=_positive, allowed="a number > 0 (seconds)"),
    *qos_specs("qos", "the view subscriptions and the fused_body, mesh and markers publishers"),
)


def validate(specs: Sequence[ParamSpec], values: Dict[str, Any]) -> Dict[str, Any]:
    """Check every value against its spec; returns the values; raises ParameterError on the first bad one."""
    for spec in specs:
        spec.validate(values[spec.name])
    return values


def validate_fusion(values: Dict[str, Any]) -> Dict[str, Any]:
    """Fusion parameters, including the checks that relate two of them."""
    validate(FUSION_PARAMS, values)
    topics = values["view_topics"]
    if values["min_views"] > len(topics):
        raise ParameterError("min_views", values["min_views"], f"an integer from 1 to {len(topics)} (len(view_topics))")
    ids = values["camera_ids"]
    if ids != [""] and len(ids) != len(topics):
        raise ParameterError("camera_ids", ids, f"[''] or {len(topics)} ids, one per view topic")
    ref = values["reference_camera"]
    if ref and ids != [""] and ref not in ids:
        raise ParameterError("reference_camera", ref, "'' or one of camera_ids: " + ", ".join(ids))
    return values


def markdown_table(specs: Sequence[ParamSpec]) -> str:
    """The README's parameter table for `specs` (a test keeps the README equal to this)."""
    rows = ["| parameter | default | allowed | description |", "|---|---|---|---|"]
    for spec in specs:
        allowed = ", ".join(spec.choices) if spec.choices else spec.allowed or "any " + type(spec.default).__name__
        rows.append(f"| `{spec.name}` | `{spec.default!r}` | {allowed} | {spec.description} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print("### encoder_node\n\n" + markdown_table(ENCODER_PARAMS) + "\n\n### fusion_node\n\n" + markdown_table(FUSION_PARAMS))
