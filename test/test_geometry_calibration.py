"""Calibration readers: Qualisys .qca.txt, OpenCV / ROS YAML, Pose2Sim TOML -> CameraCalibration."""

from __future__ import annotations

import pathlib

import cv2
import numpy as np
import pytest

from muc_ros.geometry.calibration import (CalibrationError, CameraCalibration, match_calibrations,
                                          parse_camera_yaml, parse_pose2sim_toml, parse_qca, read_calibration)
from muc_ros.geometry.cameras import look_at
from real_data import REAL_DIR

K = np.array([[1200.0, 0.0, 500.0], [0.0, 1190.0, 950.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.05, 0.12, 0.001, -0.0005, 0.0])
POSE = look_at(np.array([2.0, -1.5, 1.6]), np.array([0.0, 0.0, 1.0]))
POINTS = np.array([[0.0, 0.0, 1.0], [0.3, -0.2, 1.5], [-0.4, 0.25, 0.2]])


def _opencv_pixels(calib: CameraCalibration, points: np.ndarray) -> np.ndarray:
    """Lab points (N, 3) -> (N, 2) pixels through cv2.projectPoints (the oracle), distortion included."""
    camera_T_world = np.linalg.inv(calib.world_T_camera)
    rvec, _ = cv2.Rodrigues(camera_T_world[:3, :3])
    pixels, _ = cv2.projectPoints(points, rvec, camera_T_world[:3, 3], calib.K, calib.distortion)
    return pixels.reshape(-1, 2)


def _qca_text(pose: np.ndarray, k: np.ndarray, dist: np.ndarray, left: int = 0, top: int = 0) -> str:
    """A Qualisys calibration of one camera with the given optical-frame pose (the format's own units)."""
    lab_R_qcam = pose[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # Qualisys camera: -z forward, y up
    r = lab_R_qcam.T  # the file holds x_qcam = R (x_lab - position)
    rot = " ".join(f'r{i + 1}{j + 1}="{float(r[i, j])!r}"' for i in range(3) for j in range(3))
    x, y, z = (float(v) for v in pose[:3, 3] * 1000.0)
    k, dist = k.tolist(), dist.tolist()
    return f"""<?xml version='1.0' encoding='ASCII'?>
<calibration source="test"><cameras>
  <camera active="1" serial="cam_07" viewrotation="0">
    <fov_video bottom="{top + 1919}" left="{left}" right="{left + 1087}" top="{top}"/>
    <transform {rot} x="{x!r}" y="{y!r}" z="{z!r}"/>
    <intrinsic centerPointU="{(k[0][2] + left) * 64!r}" centerPointV="{(k[1][2] + top) * 64!r}"
      focalLengthU="{k[0][0] * 64!r}" focalLengthV="{k[1][1] * 64!r}" radialDistortion1="{dist[0]!r}"
      radialDistortion2="{dist[1]!r}" radialDistortion3="{dist[4]!r}" tangentalDistortion1="{dist[2]!r}"
      tangentalDistortion2="{dist[3]!r}" skew="0"/>
  </camera>
</cameras></calibration>"""


def test_qca_units_offsets_and_pose() -> None:
    (calib,) = parse_qca(_qca_text(POSE, K, DIST, left=16, top=8), "test.qca.txt")
    assert (calib.name, calib.width, calib.height) == ("cam_07", 1088, 1920)
    np.testing.assert_allclose(calib.K, K, atol=1e-9)  # 1/64-pixel units and the window offset undone
    np.testing.assert_allclose(calib.distortion, DIST)
    np.testing.assert_allclose(calib.world_T_camera, POSE, atol=1e-9)


def test_real_qualisys_cameras_look_at_the_subject() -> None:
    """../shared/real: every camera's optical axis passes near the lab origin and the subject at
    (0, 0, 1 m) projects inside the portrait 1088 x 1920 image, upright (lab up = image up)."""
    path = REAL_DIR / "calibration" / "Calib.qca.txt"
    if not path.exists():
        pytest.skip(f"{path} is not on this machine")
    cameras = read_calibration(path)
    assert [c.name for c in cameras] == ["cam01", "cam02", "cam03", "cam04"]
    for calib in cameras:
        assert (calib.width, calib.height) == (1088, 1920)
        assert 1600 < calib.K[0, 0] < 1750 and abs(calib.K[0, 0] - calib.K[1, 1]) < 5
        cam = calib.camera()
        u, v = cam.project(cam.to_camera(np.array([0.0, 0.0, 1.0])))
        assert 0 < u < 1088 and 0 < v < 1920, (calib.name, u, v)
        head, feet = cam.project(cam.to_camera(np.array([[0.0, 0.0, 1.7], [0.0, 0.0, 0.0]])))
        assert head[1] < feet[1]  # image y points down the lab's z axis
        assert 2.0 < np.linalg.norm(cam.center) < 5.0  # millimetres -> metres


def test_pose2sim_toml_projects_like_opencv() -> None:
    camera_T_world = np.linalg.inv(POSE)
    rvec = cv2.Rodrigues(camera_T_world[:3, :3])[0].ravel()
    text = f"""
[cam_01]
name = "cam01"
size = [ 1088.0, 1920.0,]
matrix = {K.tolist()}
distortions = {DIST[:4].tolist()}
rotation = {rvec.tolist()}
translation = {camera_T_world[:3, 3].tolist()}
fisheye = false

[metadata]
adjusted = false
error = 0.0
"""
    (calib,) = parse_pose2sim_toml(text, "calib.toml")
    assert (calib.name, calib.width, calib.height, calib.distortion_model) == ("cam01", 1088, 1920, "plumb_bob")
    np.testing.assert_allclose(calib.world_T_camera, POSE, atol=1e-9)
    cam = calib.camera()
    undistorted = cam.project(cam.to_camera(POINTS))
    pinhole = cv2.projectPoints(POINTS, rvec, camera_T_world[:3, 3], K, np.zeros(4))[0].reshape(-1, 2)
    np.testing.assert_allclose(undistorted, pinhole, atol=1e-6)


def test_ros_camera_yaml() -> None:
    text = f"""image_width: 640
image_height: 480
camera_name: front_cam
camera_matrix:
  rows: 3
  cols: 3
  data: {K.ravel().tolist()}
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: {DIST.tolist()}
rectification_matrix: {{rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}}
projection_matrix: {{rows: 3, cols: 4, data: [1200, 0, 500, 0, 0, 1190, 950, 0, 0, 0, 1, 0]}}
"""
    calib = parse_camera_yaml(text, "front.yaml")
    assert (calib.name, calib.width, calib.height, calib.world_T_camera) == ("front_cam", 640, 480, None)
    np.testing.assert_allclose(calib.K, K)
    np.testing.assert_allclose(calib.distortion, DIST)


def test_opencv_filestorage_yaml_with_extrinsics(tmp_path: pathlib.Path) -> None:
    """A file written by OpenCV's own cv2.FileStorage (%YAML:1.0, !!opencv-matrix) reads back."""
    camera_T_world = np.linalg.inv(POSE)
    path = tmp_path / "cam.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1088)
    fs.write("image_height", 1920)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", DIST.reshape(1, 5))
    fs.write("rvec", cv2.Rodrigues(camera_T_world[:3, :3])[0])
    fs.write("tvec", camera_T_world[:3, 3].reshape(3, 1))
    fs.release()
    (calib,) = read_calibration(path)
    assert (calib.name, calib.width, calib.height) == ("cam", 1088, 1920)
    np.testing.assert_allclose(calib.K, K)
    np.testing.assert_allclose(calib.distortion, DIST)
    np.testing.assert_allclose(calib.world_T_camera, POSE, atol=1e-6)
    projected = _opencv_pixels(calib, POINTS)
    assert np.all((projected > 0) & (projected < [1088, 1920]))


def test_scaled_to_halves_the_pixels() -> None:
    calib = CameraCalibration("c", 1088, 1920, K, DIST)
    half = calib.scaled_to(544, 960)
    np.testing.assert_allclose(half.K[:2], K[:2] / 2)
    assert (half.width, half.height) == (544, 960)
    with pytest.raises(CalibrationError, match="cannot scale"):
        calib.scaled_to(0, 960)


def test_match_by_name_then_by_order() -> None:
    calibs = [CameraCalibration(n, 10, 10, K, DIST) for n in ("cam_01", "cam_02")]
    assert {k: v.name for k, v in match_calibrations(calibs, ["cam2", "CAM01"]).items()} == {
        "cam2": "cam_02", "CAM01": "cam_01"}
    assert {k: v.name for k, v in match_calibrations(calibs, ["left", "right"]).items()} == {
        "left": "cam_01", "right": "cam_02"}
    with pytest.raises(CalibrationError, match=r"camera\(s\) c3.*cam_01, cam_02"):
        match_calibrations(calibs, ["cam01", "cam02", "c3"])


@pytest.mark.parametrize("mutate, message", [
    (lambda t: t.replace('focalLengthU="', 'focalLengthU="x'), "focalLengthU='x.*not a number"),
    (lambda t: t.replace("<transform ", "<transformX "), "missing <transform>"),
    (lambda t: t.replace('r11="', 'r11="5'), "not a rotation matrix"),
    (lambda t: t.replace('focalLengthV="', 'focalLengthV="nan'), "not a number|not finite"),
    (lambda t: t[: len(t) // 2], "XML error"),
])
def test_qca_errors_name_the_camera_and_field(mutate, message) -> None:
    with pytest.raises(CalibrationError, match=message) as info:
        parse_qca(mutate(_qca_text(POSE, K, DIST)), "lab.qca.txt")
    assert "lab.qca.txt" in str(info.value)


def test_other_errors(tmp_path: pathlib.Path) -> None:
    with pytest.raises(CalibrationError, match="no camera matrix"):
        parse_camera_yaml("image_width: 1\nimage_height: 1\n", "a.yaml")
    with pytest.raises(CalibrationError, match="no image size"):
        parse_camera_yaml(f"camera_matrix: {K.ravel().tolist()}\n", "a.yaml")
    with pytest.raises(CalibrationError, match="'matrix' has 4 values"):
        parse_pose2sim_toml("[cam_1]\nsize = [10, 10]\nmatrix = [1, 0, 0, 1]\n", "c.toml")
    with pytest.raises(CalibrationError, match="3 distortion coefficients"):
        parse_pose2sim_toml(f"[cam_1]\nsize = [10, 10]\nmatrix = {K.tolist()}\ndistortions = [0, 0, 0]\n", "c.toml")
    with pytest.raises(CalibrationError, match="not a pinhole K"):
        parse_pose2sim_toml("[cam_1]\nsize = [10, 10]\nmatrix = [[0,0,0],[0,0,0],[0,0,1]]\n", "c.toml")
    odd = tmp_path / "calib.json"
    odd.write_text("{}")
    with pytest.raises(CalibrationError, match="unknown format"):
        read_calibration(odd)
    with pytest.raises(CalibrationError, match="cannot read"):
        read_calibration(tmp_path / "missing.toml")
