"""Plain data carried between the layers: no rclpy, no torch, numpy only.

These mirror the muc_msgs messages field for field (muc_msgs/msg/*.msg), so converting at
the edges (ros/ for rclpy, bag/ for rosbags/mcap) is a flat copy. Every array is float32 unless said
otherwise; rotations are axis-angle in radians, lengths in metres. Stamps are integer nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Dict, List, Optional, Sequence

import numpy as np

if TYPE_CHECKING:
    from muc_ros.geometry.calibration import CameraCalibration

NS_PER_S = 1_000_000_000  # stamps and durations are integer nanoseconds everywhere
NUM_BODY_JOINTS = 21
NUM_HAND_JOINTS = 15
MAX_BETAS = 300
MAX_EXPRESSION = 100

BOX_FIELDS = ("body_box", "left_hand_box", "right_hand_box", "face_box")  # ViewEstimate's, (4,) pixels

# Fixed sizes of SmplxParams' pose fields (the number of float32 values).
POSE_FIELD_SIZES: Dict[str, int] = {
    "global_orient": 3,
    "body_pose": 3 * NUM_BODY_JOINTS,
    "left_hand_pose": 3 * NUM_HAND_JOINTS,
    "right_hand_pose": 3 * NUM_HAND_JOINTS,
    "jaw_pose": 3,
    "leye_pose": 3,
    "reye_pose": 3,
    "transl": 3,
}


class InvalidInput(ValueError):
    """Input that fails validation. `reason` is a short machine-readable key for drop counters."""

    def __init__(self, message: str, reason: str = "invalid"):
        super().__init__(message)
        self.reason = reason


def _as_f32(name: str, value, size: Optional[int] = None, where: str = "") -> np.ndarray:
    """value as a flat float32 array of `size` values (any size when None); finiteness: _require_finite."""
    arr = np.asarray(value, dtype=np.float32).reshape(-1)
    if size is not None and arr.size != size:
        raise InvalidInput(f"{where}{name}: got {arr.size} values, expected {size}", "wrong_length")
    return arr


def _require_finite(arrays: Dict[str, np.ndarray], where: str = "") -> None:
    """InvalidInput naming the first of `arrays` (name -> array) holding NaN or Inf. One isfinite pass
    over all of them: a check per small array costs several times more (validation runs per message)."""
    if not np.isfinite(np.concatenate([a.reshape(-1) for a in arrays.values()])).all():
        name = next(n for n, a in arrays.items() if not np.isfinite(a).all())
        raise InvalidInput(f"{where}{name}: contains NaN or Inf", "not_finite")


@dataclass
class SmplxParams:
    """SMPL-X parameters of one body (see msg/SmplxParams.msg).

    Pose fields are flat float32 arrays: global_orient (3,), body_pose (63,) = 21 joints x 3,
    left/right_hand_pose (45,) = 15 x 3 relative to the flat hand, jaw/leye/reye_pose (3,), all
    axis-angle in radians; betas (NB,) and expression (NE,) unitless; transl (3,) metres.
    """

    global_orient: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    body_pose: np.ndarray = field(default_factory=lambda: np.zeros(63, np.float32))
    left_hand_pose: np.ndarray = field(default_factory=lambda: np.zeros(45, np.float32))
    right_hand_pose: np.ndarray = field(default_factory=lambda: np.zeros(45, np.float32))
    jaw_pose: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    leye_pose: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    reye_pose: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    betas: np.ndarray = field(default_factory=lambda: np.zeros(10, np.float32))
    expression: np.ndarray = field(default_factory=lambda: np.zeros(10, np.float32))
    transl: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))

    def validated(self, where: str = "") -> "SmplxParams":
        """Return a copy with float32 arrays of the right sizes; raise InvalidInput otherwise."""
        out = {name: _as_f32(name, getattr(self, name), size, where) for name, size in POSE_FIELD_SIZES.items()}
        out["betas"] = _as_f32("betas", self.betas, where=where)
        out["expression"] = _as_f32("expression", self.expression, where=where)
        _require_finite(out, where)
        if out["betas"].size > MAX_BETAS:
            raise InvalidInput(f"{where}betas: got {out['betas'].size} values, at most {MAX_BETAS}", "wrong_length")
        if out["expression"].size > MAX_EXPRESSION:
            raise InvalidInput(
                f"{where}expression: got {out['expression'].size} values, at most {MAX_EXPRESSION}", "wrong_length"
            )
        return SmplxParams(**out)

    def full_pose(self) -> np.ndarray:
        """(55, 3) axis-angle, radians, in SMPL-X joint order (root, body, jaw, eyes, hands)."""
        return np.concatenate(
            [
                self.global_orient,
                self.body_pose,
                self.jaw_pose,
                self.leye_pose,
                self.reye_pose,
                self.left_hand_pose,
                self.right_hand_pose,
            ]
        ).reshape(55, 3).astype(np.float32)

    def copy(self) -> "SmplxParams":
        return SmplxParams(**{f.name: np.array(getattr(self, f.name), dtype=np.float32) for f in fields(self)})


@dataclass
class ViewEstimate:
    """One camera's single-view estimate (see msg/ViewEstimate.msg).

    task_tokens (T, D) and hand_tokens (H, Dh) are float32 arrays, possibly of size 0; boxes are
    (4,) [x_min, y_min, x_max, y_max] in source-image pixels; joint_confidence is (55,) or empty.
    """

    stamp_ns: int
    camera_id: str
    frame_id: str
    params: SmplxParams
    camera_estimate: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    task_tokens: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    hand_tokens: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    body_box: np.ndarray = field(default_factory=lambda: np.zeros(4, np.float32))
    left_hand_box: np.ndarray = field(default_factory=lambda: np.zeros(4, np.float32))
    right_hand_box: np.ndarray = field(default_factory=lambda: np.zeros(4, np.float32))
    face_box: np.ndarray = field(default_factory=lambda: np.zeros(4, np.float32))
    image_width: int = 0
    image_height: int = 0
    joint_confidence: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    encoder_name: str = ""
    encoder_version: str = ""

    def validated(self) -> "ViewEstimate":
        """Return a checked copy (sizes, finiteness, ids); raise InvalidInput naming the field."""
        where = f"ViewEstimate from camera '{self.camera_id}': "
        if not self.camera_id:
            raise InvalidInput("ViewEstimate: empty camera_id", "unknown_camera")
        if self.stamp_ns < 0:
            raise InvalidInput(f"{where}negative stamp {self.stamp_ns} ns", "bad_stamp")
        tokens = {}
        for name in ("task_tokens", "hand_tokens"):
            arr = np.asarray(getattr(self, name), dtype=np.float32)
            if arr.ndim != 2:
                raise InvalidInput(f"{where}{name}: got shape {arr.shape}, expected (num_tokens, dim)", "wrong_length")
            tokens[name] = arr
        conf = _as_f32("joint_confidence", self.joint_confidence, where=where)
        if conf.size not in (0, 55):
            raise InvalidInput(f"{where}joint_confidence: got {conf.size} values, expected 0 or 55", "wrong_length")
        arrays = {**tokens, "joint_confidence": conf,
                  "camera_estimate": _as_f32("camera_estimate", self.camera_estimate, 3, where),
                  **{box: _as_f32(box, getattr(self, box), 4, where) for box in BOX_FIELDS}}
        _require_finite(arrays, where)
        return ViewEstimate(
            stamp_ns=int(self.stamp_ns),
            camera_id=self.camera_id,
            frame_id=self.frame_id,
            params=self.params.validated(where),
            **arrays,
            image_width=int(self.image_width),
            image_height=int(self.image_height),
            encoder_name=self.encoder_name,
            encoder_version=self.encoder_version,
        )


#: the fusion node's fusion_mode choices (FusedBody.fusion_mode): JRN pose + SRN betas / expression,
#: JRN pose + averaged betas / expression, the per-joint chordal L1 median of the views (robust to a
#: gross view, no learning), or everything averaged over the views (fusion.pipeline says how)
FUSION_MODES = ("jrn+srn", "jrn", "median", "average")


@dataclass
class FusedBody:
    """One fused body (see msg/FusedBody.msg).

    joint_weights (V, J) with J = 52 (21 body, 15 + 15 hand joints, jaw); betas_weights (V, NB) and
    expression_weights (V, NE); each column sums to 1 over the V views used.
    """

    stamp_ns: int
    frame_id: str
    params: SmplxParams
    reference_camera_id: str
    camera_ids: List[str]
    view_stamps_ns: List[int]
    joint_weights: np.ndarray
    betas_weights: np.ndarray
    expression_weights: np.ndarray
    fusion_mode: str = ""
    latency_ms: float = 0.0


@dataclass
class BodyMesh:
    """A triangle mesh: vertices (N, 3) float32 metres, faces (F, 3) uint32 (see msg/BodyMesh.msg)."""

    stamp_ns: int
    frame_id: str
    topology_id: str
    vertices: np.ndarray
    faces: np.ndarray


@dataclass
class BodyGroundTruth:
    """True body of one frame (see msg/BodyGroundTruth.msg).

    camera_poses: (C, 4, 4) float64 world_T_camera homogeneous matrices, one per camera id.
    """

    stamp_ns: int
    frame_id: str
    world_params: SmplxParams
    camera_ids: List[str]
    camera_params: List[SmplxParams]
    camera_poses: np.ndarray

    def for_camera(self, camera_id: str) -> SmplxParams:
        try:
            return self.camera_params[self.camera_ids.index(camera_id)]
        except ValueError:
            raise InvalidInput(
                f"ground truth has no camera '{camera_id}' (has {', '.join(self.camera_ids)})", "unknown_camera"
            ) from None


@dataclass
class ImageFrame:
    """One camera image handed to an encoder backend.

    pixels: (H, W, 3) uint8 RGB. camera: this image's calibration (from its CameraInfo: K for this
    image's pixels, binning and ROI applied, and the distortion), None when unknown (backends then
    use their own intrinsics or an assumed field of view). ground_truth is set only where a
    simulated backend needs it.
    """

    stamp_ns: int
    camera_id: str
    frame_id: str
    pixels: np.ndarray
    ground_truth: Optional[BodyGroundTruth] = None
    camera: Optional["CameraCalibration"] = None


def stack_params(params: Sequence[SmplxParams]) -> Dict[str, np.ndarray]:
    """Stack a list of SmplxParams into float32 arrays (B, n) per field name."""
    return {f.name: np.stack([np.asarray(getattr(p, f.name), np.float32) for p in params]) for f in fields(SmplxParams)}
