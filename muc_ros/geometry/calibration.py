"""Camera calibration files -> per-camera intrinsics, distortion, image size and (optional) pose.

Three formats, detected from the file name and content by `read_calibration`:

- Qualisys `.qca.txt` (XML). Focal lengths and principal points are stored in sub-pixel units
  (1/64 pixel) on the sensor; the principal point is relative to the sensor, so the video window's
  `fov_video` left/top offset is subtracted. Distortion coefficients are taken as written
  (Brown-Conrady k1, k2, k3, p1, p2 on normalised coordinates, OpenCV's order k1 k2 p1 p2 k3).
  `transform` holds the camera's position in millimetres in the lab frame and the rotation R with
  x_camera = R (x_lab - position); the Qualisys camera looks along its -z with y up, so x is kept
  and y, z are flipped to reach the REP 103 optical frame (z forward, y down). A "rotated" calibration (portrait video, as in
  ../shared/real) is already expressed in the rotated image's pixels: fov_video spans 1088 x 1920
  there and nothing else changes.
- An OpenCV / ROS camera YAML: ROS `camera_calibration`'s format (`image_width`, `image_height`,
  `camera_name`, `camera_matrix: {rows, cols, data}`, `distortion_model`,
  `distortion_coefficients`) or OpenCV FileStorage's (`%YAML:1.0` header, `!!opencv-matrix`
  nodes named `camera_matrix` / `K`, `distortion_coefficients` / `D`, optional `R` / `rvec`
  (world -> camera, Rodrigues or 3 x 3) and `T` / `tvec` in metres). One camera per file.
- A Pose2Sim-style TOML: one `[cam_N]` table per camera with `name`, `size = [w, h]`,
  `matrix` (3 x 3), `distortions` (k1 k2 p1 p2), `rotation` (Rodrigues, world -> camera),
  `translation` (metres, world -> camera) and `fisheye`; other tables (`[metadata]`) are skipped.

Every reader returns `CameraCalibration`s in the file's camera order. Poses are world_T_camera
(4 x 4, float64, metres) as in muc_ros.geometry.cameras; None where the file has no extrinsics.
A malformed file raises CalibrationError naming the file, the camera and the field.
"""

from __future__ import annotations

import math
import re
import tomllib
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import cv2
import numpy as np
import yaml

from muc_ros.geometry.cameras import Camera

QUALISYS_SUBPIXELS = 64.0
# Qualisys camera frame (looks along -z, y up) -> REP 103 optical frame (z forward, y down)
_QUALISYS_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])
DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant")


class CalibrationError(ValueError):
    """A calibration file that cannot be read; the message names the file, camera and field."""


@dataclass(frozen=True)
class CameraCalibration:
    """One calibrated camera.

    K: (3, 3) float64 intrinsics in pixels of a `width` x `height` image. distortion: (N,) float64
    in OpenCV's order (k1, k2, p1, p2[, k3[, k4, k5, k6]]) for plumb_bob / rational_polynomial, or
    (k1, k2, k3, k4) for equidistant (fisheye). world_T_camera: (4, 4) float64 optical frame ->
    world (metres), or None when the file gives intrinsics only.
    """

    name: str
    width: int
    height: int
    K: np.ndarray
    distortion: np.ndarray
    distortion_model: str = "plumb_bob"
    world_T_camera: Optional[np.ndarray] = None

    def camera(self, camera_id: Optional[str] = None) -> Camera:
        """This calibration as a pinhole Camera (distortion dropped; identity pose when unknown)."""
        pose = np.eye(4) if self.world_T_camera is None else self.world_T_camera
        return Camera(camera_id=camera_id or self.name, width=self.width, height=self.height,
                      fx=float(self.K[0, 0]), fy=float(self.K[1, 1]), cx=float(self.K[0, 2]),
                      cy=float(self.K[1, 2]), world_T_camera=pose.copy())

    def scaled_to(self, width: int, height: int) -> "CameraCalibration":
        """The same camera for images resized to `width` x `height` (K scaled per axis)."""
        if width <= 0 or height <= 0:
            raise CalibrationError(f"camera '{self.name}': cannot scale to {width} x {height} pixels")
        scale = np.diag([width / self.width, height / self.height, 1.0])
        return replace(self, width=int(width), height=int(height), K=scale @ self.K)


def undistort_points(calibration: CameraCalibration, pixels: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of the distorted image -> (N, 2) float32 normalised ray coordinates (x/z, y/z)
    with the lens distortion removed (OpenCV's iterative undistortion; fisheye for 'equidistant')."""
    pts = np.asarray(pixels, np.float64).reshape(-1, 1, 2)
    if not np.any(calibration.distortion):
        k = calibration.K
        return ((pts.reshape(-1, 2) - k[:2, 2]) / [k[0, 0], k[1, 1]]).astype(np.float32)
    if calibration.distortion_model == "equidistant":
        out = cv2.fisheye.undistortPoints(pts, calibration.K, calibration.distortion)
    else:
        out = cv2.undistortPoints(pts, calibration.K, calibration.distortion)
    return out.reshape(-1, 2).astype(np.float32)


def read_calibration(path: "str | Path") -> List[CameraCalibration]:
    """Read a .qca.txt, .toml or .yaml/.yml calibration file (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"calibration file '{path}': cannot read it ({exc})") from None
    name = path.name.lower()
    if name.endswith(".qca.txt") or text.lstrip().startswith("<"):
        return parse_qca(text, str(path))
    if name.endswith(".toml"):
        return parse_pose2sim_toml(text, str(path))
    if name.endswith((".yaml", ".yml")):
        return [parse_camera_yaml(text, str(path))]
    raise CalibrationError(
        f"calibration file '{path}': unknown format (expected a Qualisys .qca.txt, a Pose2Sim .toml, "
        "or an OpenCV / ROS camera .yaml)")


def match_calibrations(calibrations: Sequence[CameraCalibration], names: Sequence[str],
                       source: str = "calibration") -> Dict[str, CameraCalibration]:
    """Pair each camera name with its calibration: by name (case- and separator-insensitive,
    'cam01' == 'cam_01' == 'cam1'), else by order when the counts agree. Raises CalibrationError
    naming the cameras that have none."""
    by_key = {_name_key(c.name): c for c in calibrations}
    matched = {n: by_key[_name_key(n)] for n in names if _name_key(n) in by_key}
    if len(matched) == len(names):
        return matched
    if len(calibrations) == len(names):
        return dict(zip(names, calibrations))
    missing = [n for n in names if n not in matched]
    raise CalibrationError(
        f"{source}: no calibration for camera(s) {', '.join(missing)} (the file has "
        f"{', '.join(c.name for c in calibrations) or 'none'}; name the cameras alike or give one "
        "calibration per camera in the same order)")


def _name_key(name: str) -> str:
    """'Cam_01' -> 'cam1': lower case, separators dropped, leading zeros of numbers dropped."""
    return re.sub(r"\d+", lambda m: str(int(m.group())), re.sub(r"[\s_\-.]", "", name.lower()))


# --- Qualisys --------------------------------------------------------------------------------------

def parse_qca(text: str, source: str = "<qca>") -> List[CameraCalibration]:
    """Qualisys .qca.txt XML text -> one CameraCalibration per camera element, file order."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise CalibrationError(f"{source}: not a Qualisys calibration, XML error {exc}") from None
    cameras = root.findall("cameras/camera")
    if not cameras:
        raise CalibrationError(f"{source}: no <cameras><camera> elements (not a Qualisys .qca.txt?)")
    return [_qca_camera(element, index, source) for index, element in enumerate(cameras)]


def _qca_camera(element, index: int, source: str) -> CameraCalibration:
    name = element.get("serial") or f"camera{index}"
    where = f"{source}, camera '{name}'"
    fov = _child(element, "fov_video", where)
    intrinsic = _child(element, "intrinsic", where)
    transform = _child(element, "transform", where)
    left, top = _attr(fov, "left", where), _attr(fov, "top", where)
    width = int(round(_attr(fov, "right", where) - left + 1))
    height = int(round(_attr(fov, "bottom", where) - top + 1))
    if width <= 0 or height <= 0:
        raise CalibrationError(f"{where}: fov_video gives a {width} x {height} image")
    fu, fv = (_attr(intrinsic, key, where) / QUALISYS_SUBPIXELS for key in ("focalLengthU", "focalLengthV"))
    cu = _attr(intrinsic, "centerPointU", where) / QUALISYS_SUBPIXELS - left
    cv = _attr(intrinsic, "centerPointV", where) / QUALISYS_SUBPIXELS - top
    skew = _attr(intrinsic, "skew", where, default=0.0)
    k = np.array([[fu, skew, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
    k1, k2, k3 = (_attr(intrinsic, f"radialDistortion{i}", where, default=0.0) for i in (1, 2, 3))
    p1, p2 = (_attr(intrinsic, f"tangentalDistortion{i}", where, default=0.0) for i in (1, 2))
    rotation = np.array([[_attr(transform, f"r{i}{j}", where) for j in (1, 2, 3)] for i in (1, 2, 3)])
    position_mm = np.array([_attr(transform, axis, where) for axis in "xyz"])
    world_T_camera = np.eye(4)
    world_T_camera[:3, :3] = _orthonormal(rotation, where).T @ _QUALISYS_TO_OPTICAL
    world_T_camera[:3, 3] = position_mm / 1000.0
    return checked_calibration(CameraCalibration(name=name, width=width, height=height, K=k,
                                      distortion=np.array([k1, k2, p1, p2, k3]),
                                      world_T_camera=world_T_camera), where)


def _child(element, tag: str, where: str):
    child = element.find(tag)
    if child is None:
        raise CalibrationError(f"{where}: missing <{tag}>")
    return child


def _attr(element, key: str, where: str, default: Optional[float] = None) -> float:
    raw = element.get(key)
    if raw is None:
        if default is None:
            raise CalibrationError(f"{where}: <{element.tag}> has no '{key}'")
        return default
    try:
        value = float(raw)
    except ValueError:
        raise CalibrationError(f"{where}: <{element.tag}> {key}='{raw}' is not a number") from None
    if not math.isfinite(value):
        raise CalibrationError(f"{where}: <{element.tag}> {key}='{raw}' is not finite")
    return value


# --- Pose2Sim TOML ---------------------------------------------------------------------------------

def parse_pose2sim_toml(text: str, source: str = "<toml>") -> List[CameraCalibration]:
    """Pose2Sim calibration TOML text -> one CameraCalibration per camera table, file order."""
    try:
        tables = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"{source}: TOML error {exc}") from None
    cameras = [(key, value) for key, value in tables.items() if isinstance(value, dict) and "matrix" in value]
    if not cameras:
        raise CalibrationError(f"{source}: no camera tables (a table with 'matrix', 'size', 'distortions')")
    return [_toml_camera(key, table, source) for key, table in cameras]


def _toml_camera(key: str, table: dict, source: str) -> CameraCalibration:
    name = str(table.get("name", key))
    where = f"{source}, camera '{name}'"
    size = _array(table.get("size"), (2,), "size", where)
    distortion = _array(table.get("distortions", [0.0, 0.0, 0.0, 0.0]), None, "distortions", where)
    pose = None
    if "rotation" in table or "translation" in table:
        pose = _pose_from_world_to_camera(table.get("rotation"), table.get("translation"), where)
    return checked_calibration(CameraCalibration(
        name=name, width=int(round(size[0])), height=int(round(size[1])),
        K=_array(table.get("matrix"), (3, 3), "matrix", where), distortion=distortion,
        distortion_model="equidistant" if table.get("fisheye", False) else "plumb_bob",
        world_T_camera=pose), where)


# --- OpenCV / ROS YAML -----------------------------------------------------------------------------

class _OpenCvLoader(yaml.SafeLoader):
    """SafeLoader that also reads OpenCV FileStorage's `!!opencv-matrix` nodes as (rows, cols) arrays."""


def _opencv_matrix(loader: yaml.SafeLoader, node) -> np.ndarray:
    fields = loader.construct_mapping(node, deep=True)
    return np.asarray(fields.get("data", []), np.float64).reshape(int(fields["rows"]), int(fields["cols"]))


_OpenCvLoader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)

_YAML_KEYS = {
    "K": ("camera_matrix", "K", "cameraMatrix", "intrinsic_matrix"),
    "D": ("distortion_coefficients", "D", "dist_coeffs", "distCoeffs", "distortion"),
    "R": ("R", "rvec", "rotation"),
    "T": ("T", "tvec", "translation"),
}


def parse_camera_yaml(text: str, source: str = "<yaml>") -> CameraCalibration:
    """ROS camera_calibration or OpenCV FileStorage YAML text -> one CameraCalibration."""
    body = re.sub(r"\A\s*%YAML[: ][^\n]*\n", "", text)  # FileStorage's "%YAML:1.0" / "%YAML 1.2"
    body = re.sub(r"^---\s*$", "", body, count=1, flags=re.MULTILINE)
    try:
        data = yaml.load(body, Loader=_OpenCvLoader)  # noqa: S506 (a SafeLoader subclass)
    except (yaml.YAMLError, KeyError, ValueError) as exc:
        raise CalibrationError(f"{source}: YAML error {exc}") from None
    if not isinstance(data, dict):
        raise CalibrationError(f"{source}: expected a mapping of calibration fields")
    name = str(data.get("camera_name", Path(source).name.split(".")[0]))
    where = f"{source}, camera '{name}'"
    values = {field: next((data[k] for k in keys if k in data), None) for field, keys in _YAML_KEYS.items()}
    if values["K"] is None:
        raise CalibrationError(f"{where}: no camera matrix (one of {', '.join(_YAML_KEYS['K'])})")
    width, height = _yaml_size(data, where)
    pose = None
    if values["R"] is not None or values["T"] is not None:
        pose = _pose_from_world_to_camera(values["R"], values["T"], where)
    model = str(data.get("distortion_model", "plumb_bob"))
    return checked_calibration(CameraCalibration(
        name=name, width=width, height=height, K=_array(_ros_matrix(values["K"]), (3, 3), "camera_matrix", where),
        distortion=_array(_ros_matrix(values["D"] if values["D"] is not None else []), None, "distortion", where),
        distortion_model=model, world_T_camera=pose), where)


def _ros_matrix(value):
    """ROS YAML writes matrices as {rows, cols, data}; OpenCV's loader already gave an array."""
    if isinstance(value, dict) and "data" in value:
        return np.asarray(value["data"], np.float64).reshape(int(value.get("rows", 1)), int(value.get("cols", -1)))
    return value


def _yaml_size(data: dict, where: str):
    if "image_width" in data and "image_height" in data:
        return int(data["image_width"]), int(data["image_height"])
    for key in ("image_size", "size", "imageSize"):
        if key in data:
            size = _array(data[key], None, key, where).reshape(-1)
            if size.size == 2:
                return int(size[0]), int(size[1])
    raise CalibrationError(f"{where}: no image size (image_width and image_height, or image_size: [w, h])")


# --- shared checks ---------------------------------------------------------------------------------

def _array(value, shape, field: str, where: str) -> np.ndarray:
    if value is None:
        raise CalibrationError(f"{where}: missing '{field}'")
    try:
        arr = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(f"{where}: '{field}' is not numeric") from None
    if shape is not None:
        if arr.size != int(np.prod(shape)):
            raise CalibrationError(f"{where}: '{field}' has {arr.size} values, expected {'x'.join(map(str, shape))}")
        arr = arr.reshape(shape)
    else:
        arr = arr.reshape(-1)
    if not np.isfinite(arr).all():
        raise CalibrationError(f"{where}: '{field}' contains NaN or Inf")
    return arr


def _orthonormal(rotation: np.ndarray, where: str) -> np.ndarray:
    if abs(np.linalg.det(rotation) - 1.0) > 1e-3 or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3):
        raise CalibrationError(f"{where}: the rotation is not a rotation matrix (det {np.linalg.det(rotation):.4f})")
    return rotation


def _pose_from_world_to_camera(rotation, translation, where: str) -> np.ndarray:
    """OpenCV extrinsics (x_cam = R x_world + t; R as Rodrigues (3,) or (3, 3)) -> world_T_camera."""
    rot = _array(rotation if rotation is not None else [0.0, 0.0, 0.0], None, "rotation", where)
    if rot.size == 3:
        rot = cv2.Rodrigues(rot.reshape(3, 1))[0]
    elif rot.size == 9:
        rot = _orthonormal(rot.reshape(3, 3), where)
    else:
        raise CalibrationError(f"{where}: 'rotation' has {rot.size} values, expected 3 (Rodrigues) or 9 (matrix)")
    t = _array(translation if translation is not None else [0.0, 0.0, 0.0], (3,), "translation", where)
    out = np.eye(4)
    out[:3, :3] = rot.T
    out[:3, 3] = -rot.T @ t
    return out


def checked_calibration(calibration: CameraCalibration, where: str) -> CameraCalibration:
    """`calibration` when its size, K and distortion are usable; CalibrationError naming `where` otherwise."""
    c = calibration
    if c.width <= 0 or c.height <= 0:
        raise CalibrationError(f"{where}: image size {c.width} x {c.height}, expected positive")
    if not (c.K[0, 0] > 0 and c.K[1, 1] > 0) or not np.allclose(c.K[2], [0.0, 0.0, 1.0]):
        raise CalibrationError(f"{where}: camera matrix {c.K.tolist()} is not a pinhole K (fx, fy > 0, last row 0 0 1)")
    if c.distortion_model not in DISTORTION_MODELS:
        raise CalibrationError(f"{where}: distortion model '{c.distortion_model}', expected one of "
                               f"{', '.join(DISTORTION_MODELS)}")
    allowed = (4,) if c.distortion_model == "equidistant" else (0, 4, 5, 8, 12, 14)
    if c.distortion.size not in allowed:
        raise CalibrationError(f"{where}: {c.distortion.size} distortion coefficients for "
                               f"{c.distortion_model}, expected {' or '.join(map(str, allowed))}")
    return c
