"""rosbags message objects <-> muc_ros.geometry.types, field for field (no rclpy).

Each `*_to_msg` builds a rosbags message of the muc_typestore(); each `*_from_msg` accepts any object
with the message's attributes (rosbags or rclpy) and returns validated muc_ros.geometry.types.
Stamps are integer nanoseconds; arrays float32 unless the message says otherwise.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from muc_ros.bag.typestore import muc_typestore
from muc_ros.geometry.calibration import CalibrationError, CameraCalibration, checked_calibration
from muc_ros.geometry.types import (NS_PER_S, BodyGroundTruth, BodyMesh, FusedBody, InvalidInput, SmplxParams,
                                    ViewEstimate)


SMPLX_FIELDS = (
    "global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "leye_pose",
    "reye_pose", "betas", "expression", "transl",
)


def message_type(name: str):
    """The rosbags message class of `name` ('sensor_msgs/msg/Image') in muc_typestore()."""
    return muc_typestore().types[name]


_T = message_type


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int):
    """Integer nanoseconds (>= 0) -> builtin_interfaces/Time."""
    if ns < 0:
        raise InvalidInput(f"stamp {ns} ns is negative", "bad_stamp")
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return _T("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


def header(stamp_ns: int, frame_id: str):
    return _T("std_msgs/msg/Header")(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def _f32(values) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=np.float32).reshape(-1))


def _u32(values) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=np.uint32).reshape(-1))


# --- SmplxParams -----------------------------------------------------------------------------------

def params_to_msg(params: SmplxParams):
    return _T("muc_msgs/msg/SmplxParams")(**{name: _f32(getattr(params, name)) for name in SMPLX_FIELDS})


def params_from_msg(msg, where: str = "") -> SmplxParams:
    return _unchecked_params(msg).validated(where)


def _unchecked_params(msg) -> SmplxParams:
    """The message's arrays as they are; validated() by whoever embeds them (a view checks its params)."""
    return SmplxParams(**{name: np.asarray(getattr(msg, name), np.float32) for name in SMPLX_FIELDS})


# --- ViewEstimate ----------------------------------------------------------------------------------

def _tokens_from(flat, shape, name: str, where: str) -> np.ndarray:
    flat = np.asarray(flat, np.float32)
    shape = tuple(int(s) for s in np.asarray(shape).reshape(-1))
    if not shape:
        if flat.size:
            raise InvalidInput(f"{where}{name}: {flat.size} values but an empty shape", "wrong_length")
        return np.zeros((0, 0), np.float32)
    if len(shape) != 2 or shape[0] * shape[1] != flat.size:
        raise InvalidInput(f"{where}{name}: shape {list(shape)} does not hold {flat.size} values", "wrong_length")
    return flat.reshape(shape)


def _token_shape(tokens: np.ndarray) -> np.ndarray:
    tokens = np.asarray(tokens)
    return _u32([]) if tokens.size == 0 else _u32(tokens.shape)


def view_to_msg(view: ViewEstimate):
    return _T("muc_msgs/msg/ViewEstimate")(
        header=header(view.stamp_ns, view.frame_id),
        camera_id=view.camera_id,
        params=params_to_msg(view.params),
        camera_estimate=_f32(view.camera_estimate),
        task_tokens=_f32(view.task_tokens),
        task_tokens_shape=_token_shape(view.task_tokens),
        hand_tokens=_f32(view.hand_tokens),
        hand_tokens_shape=_token_shape(view.hand_tokens),
        body_box=_f32(view.body_box),
        left_hand_box=_f32(view.left_hand_box),
        right_hand_box=_f32(view.right_hand_box),
        face_box=_f32(view.face_box),
        image_width=int(view.image_width),
        image_height=int(view.image_height),
        joint_confidence=_f32(view.joint_confidence),
        encoder_name=view.encoder_name,
        encoder_version=view.encoder_version,
    )


VIEW_TYPE = "muc_msgs/msg/ViewEstimate"


def from_cdr(data: bytes | memoryview, msgtype: str, where: str = ""):
    """Serialized CDR bytes -> message object of the muc type store (the fields rclpy's have);
    InvalidInput 'undecodable' for bytes that are no `msgtype` (cut short, a sequence length past the
    end, ...), naming `where` and the size."""
    try:
        return muc_typestore().deserialize_cdr(data, msgtype)
    except Exception as exc:  # noqa: BLE001 -- any failure to parse untrusted bytes is the sender's
        raise InvalidInput(f"{where}{len(data)} bytes do not decode as a {msgtype}: {type(exc).__name__}: {exc}",
                           "undecodable") from None


def view_from_cdr(data: bytes | memoryview, where: str = "") -> ViewEstimate:
    """Serialized ViewEstimate bytes -> ViewEstimate, validated (InvalidInput, see from_cdr)."""
    return view_from_msg(from_cdr(data, VIEW_TYPE, where))


def view_from_msg(msg) -> ViewEstimate:
    where = f"ViewEstimate from camera '{msg.camera_id}': "
    return ViewEstimate(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        camera_id=msg.camera_id,
        frame_id=msg.header.frame_id,
        params=_unchecked_params(msg.params),  # checked with the view, below
        camera_estimate=np.asarray(msg.camera_estimate, np.float32),
        task_tokens=_tokens_from(msg.task_tokens, msg.task_tokens_shape, "task_tokens", where),
        hand_tokens=_tokens_from(msg.hand_tokens, msg.hand_tokens_shape, "hand_tokens", where),
        body_box=np.asarray(msg.body_box, np.float32),
        left_hand_box=np.asarray(msg.left_hand_box, np.float32),
        right_hand_box=np.asarray(msg.right_hand_box, np.float32),
        face_box=np.asarray(msg.face_box, np.float32),
        image_width=int(msg.image_width),
        image_height=int(msg.image_height),
        joint_confidence=np.asarray(msg.joint_confidence, np.float32),
        encoder_name=msg.encoder_name,
        encoder_version=msg.encoder_version,
    ).validated()


# --- FusedBody -------------------------------------------------------------------------------------

def fused_to_msg(body: FusedBody):
    joint_weights = np.asarray(body.joint_weights, np.float32)
    return _T("muc_msgs/msg/FusedBody")(
        header=header(body.stamp_ns, body.frame_id),
        params=params_to_msg(body.params),
        reference_camera_id=body.reference_camera_id,
        camera_ids=list(body.camera_ids),
        view_stamps=[ns_to_stamp(ns) for ns in body.view_stamps_ns],
        num_weight_joints=int(joint_weights.shape[1]) if joint_weights.ndim == 2 else 0,
        joint_weights=_f32(joint_weights),
        betas_weights=_f32(body.betas_weights),
        expression_weights=_f32(body.expression_weights),
        fusion_mode=body.fusion_mode,
        latency_ms=float(body.latency_ms),
    )


def _rows(flat, num_views: int, name: str) -> np.ndarray:
    flat = np.asarray(flat, np.float32)
    if num_views == 0 or flat.size % num_views:
        raise InvalidInput(f"FusedBody {name}: {flat.size} values do not split into {num_views} views", "wrong_length")
    return flat.reshape(num_views, -1)


def fused_from_msg(msg) -> FusedBody:
    views = len(msg.camera_ids)
    if len(msg.view_stamps) != views:
        raise InvalidInput(f"FusedBody: {len(msg.view_stamps)} view_stamps for {views} camera_ids", "wrong_length")
    return FusedBody(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        frame_id=msg.header.frame_id,
        params=params_from_msg(msg.params, "FusedBody: "),
        reference_camera_id=msg.reference_camera_id,
        camera_ids=list(msg.camera_ids),
        view_stamps_ns=[stamp_to_ns(s) for s in msg.view_stamps],
        joint_weights=_rows(msg.joint_weights, views, "joint_weights"),
        betas_weights=_rows(msg.betas_weights, views, "betas_weights"),
        expression_weights=_rows(msg.expression_weights, views, "expression_weights"),
        fusion_mode=msg.fusion_mode,
        latency_ms=float(msg.latency_ms),
    )


# --- BodyMesh --------------------------------------------------------------------------------------

def mesh_to_msg(mesh: BodyMesh):
    vertices = np.asarray(mesh.vertices, np.float32).reshape(-1, 3)
    return _T("muc_msgs/msg/BodyMesh")(
        header=header(mesh.stamp_ns, mesh.frame_id),
        topology_id=mesh.topology_id,
        num_vertices=int(vertices.shape[0]),
        vertices=_f32(vertices),
        faces=_u32(mesh.faces),
    )


def mesh_from_msg(msg) -> BodyMesh:
    vertices = np.asarray(msg.vertices, np.float32)
    faces = np.asarray(msg.faces, np.uint32)
    if vertices.size != 3 * int(msg.num_vertices) or faces.size % 3:
        raise InvalidInput(
            f"BodyMesh: {vertices.size} vertex values for num_vertices={msg.num_vertices}, {faces.size} face indices",
            "wrong_length",
        )
    return BodyMesh(stamp_ns=stamp_to_ns(msg.header.stamp), frame_id=msg.header.frame_id,
                    topology_id=msg.topology_id, vertices=vertices.reshape(-1, 3), faces=faces.reshape(-1, 3))


# --- BodyGroundTruth -------------------------------------------------------------------------------

# The rotation maths is torch's (geometry.rotations), imported where a pose is converted, so that the
# bag tools and `muc-ros --help`, which import this module, do not load torch.

def _pose_msg(matrix: np.ndarray):
    from muc_ros.geometry.rotations import matrix_to_quaternion_np

    w, x, y, z = matrix_to_quaternion_np(matrix[:3, :3])
    px, py, pz = (float(v) for v in matrix[:3, 3])
    return _T("geometry_msgs/msg/Pose")(
        position=_T("geometry_msgs/msg/Point")(x=px, y=py, z=pz),
        orientation=_T("geometry_msgs/msg/Quaternion")(x=float(x), y=float(y), z=float(z), w=float(w)),
    )


def _pose_matrix(pose) -> np.ndarray:
    from muc_ros.geometry.rotations import quaternion_to_matrix_np

    o = pose.orientation
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix_np([o.w, o.x, o.y, o.z])
    out[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return out


def ground_truth_to_msg(gt: BodyGroundTruth):
    return _T("muc_msgs/msg/BodyGroundTruth")(
        header=header(gt.stamp_ns, gt.frame_id),
        world_params=params_to_msg(gt.world_params),
        camera_ids=list(gt.camera_ids),
        camera_params=[params_to_msg(p) for p in gt.camera_params],
        camera_poses=[_pose_msg(m) for m in np.asarray(gt.camera_poses, np.float64).reshape(-1, 4, 4)],
    )


def ground_truth_from_msg(msg) -> BodyGroundTruth:
    n = len(msg.camera_ids)
    if len(msg.camera_params) != n or len(msg.camera_poses) != n:
        raise InvalidInput(
            f"BodyGroundTruth: {n} camera_ids, {len(msg.camera_params)} camera_params, "
            f"{len(msg.camera_poses)} camera_poses (expected equal)", "wrong_length")
    return BodyGroundTruth(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        frame_id=msg.header.frame_id,
        world_params=params_from_msg(msg.world_params, "BodyGroundTruth world_params: "),
        camera_ids=list(msg.camera_ids),
        camera_params=[params_from_msg(p, f"BodyGroundTruth camera '{c}': ")
                       for c, p in zip(msg.camera_ids, msg.camera_params)],
        camera_poses=np.stack([_pose_matrix(p) for p in msg.camera_poses]) if n else np.zeros((0, 4, 4)),
    )


# --- sensor_msgs -----------------------------------------------------------------------------------

def camera_info_to_msg(stamp_ns: int, frame_id: str, width: int, height: int, intrinsics: np.ndarray,
                       distortion: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0), distortion_model: str = "plumb_bob"):
    """sensor_msgs/CameraInfo of an unbinned, uncropped camera: K (3, 3) pixels, D in OpenCV's order."""
    k = np.asarray(intrinsics, np.float64).reshape(3, 3)
    p = np.zeros((3, 4))
    p[:, :3] = k
    return _T("sensor_msgs/msg/CameraInfo")(
        header=header(stamp_ns, frame_id), height=int(height), width=int(width), distortion_model=distortion_model,
        d=np.asarray(distortion, np.float64).reshape(-1), k=k.reshape(-1), r=np.eye(3).reshape(-1), p=p.reshape(-1),
        binning_x=0, binning_y=0,
        roi=_T("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


def camera_info_intrinsics(msg) -> Optional[np.ndarray]:
    """(3, 3) K of a sensor_msgs/CameraInfo, or None when it is all zeros (uncalibrated)."""
    k = np.asarray(msg.k, np.float64).reshape(3, 3)
    return None if not np.any(k) else k


def camera_info_from_msg(msg, camera_id: str = "") -> Optional[CameraCalibration]:
    """sensor_msgs/CameraInfo -> the calibration of the images it describes, or None when K is all
    zeros (an uncalibrated camera).

    As image_geometry's PinholeCameraModel: K is the full sensor's; binning_x / binning_y (0 or 1 =
    none) divide it and the image size, the ROI's offset moves the principal point and its size
    (when not 0) is the image's. D stays as given (normalised coordinates). Raises InvalidInput
    (reason "bad_camera_info") for NaN, a non-pinhole K, an unknown model or a wrong D length.
    """
    where = f"CameraInfo (frame '{msg.header.frame_id}')"
    k = np.asarray(msg.k, np.float64).reshape(-1)
    d = np.asarray(msg.d, np.float64).reshape(-1)
    if k.size != 9 or not np.all(np.isfinite(k)) or not np.all(np.isfinite(d)):
        raise InvalidInput(f"{where}: k must be 9 finite numbers and d finite", "bad_camera_info")
    if not np.any(k):
        return None
    bx, by = max(1, int(msg.binning_x)), max(1, int(msg.binning_y))
    roi = msg.roi
    width = int(roi.width) if int(roi.width) else int(msg.width)
    height = int(roi.height) if int(roi.height) else int(msg.height)
    scale = np.array([[1.0 / bx, 0.0, -float(roi.x_offset) / bx], [0.0, 1.0 / by, -float(roi.y_offset) / by],
                      [0.0, 0.0, 1.0]])
    model = str(msg.distortion_model) or "plumb_bob"
    calibration = CameraCalibration(name=camera_id or msg.header.frame_id, width=width // bx, height=height // by,
                                    K=scale @ k.reshape(3, 3), distortion=d, distortion_model=model)
    try:
        return checked_calibration(calibration, where)
    except CalibrationError as exc:
        raise InvalidInput(str(exc), "bad_camera_info") from None
