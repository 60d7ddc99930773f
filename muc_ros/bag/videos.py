"""Synchronised video files -> a rosbag2 MCAP bag of camera topics (`muc-ros bag from-videos`).

One camera per file. Frame i of every file gets the same stamp, start + i / fps, where fps is
`fps` or the first file's container rate and start is the first file's modification time (whole
seconds; the same files give the same bag). Per camera `name`:
- `/<name>/image` (sensor_msgs/Image rgb8) or `/<name>/image/compressed` (sensor_msgs/CompressedImage
  jpeg, as image_transport names it), frame id `<name>_optical_frame`, sensor-data QoS;
- `/<name>/camera_info` (sensor_msgs/CameraInfo with K and D for the written image size) for
  every frame, when a calibration for the camera is given (muc_ros.geometry.calibration).
The bag ends with the shortest file (or `max_frames`).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import cv2
import numpy as np

from muc_ros.bag import convert as C
from muc_ros.bag.images import compressed_to_msg, image_to_msg
from muc_ros.bag.io import BagError, BagWriter, make_qos
from muc_ros.bag.outputs import check_output
from muc_ros.geometry.calibration import CameraCalibration

SENSOR_QOS = make_qos(reliable=False, depth=5)
IMAGE_FORMATS = ("raw", "jpeg")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class VideoError(BagError):
    """A video that cannot be read (the message names the file and what is wrong)."""


@dataclass
class VideoSource:
    """One opened video: its file, camera name, container frame rate and native size (pixels)."""

    path: Path
    name: str
    fps: float
    width: int
    height: int
    frames: int  # as the container states it (may be 0 or approximate)
    capture: cv2.VideoCapture

    def read(self) -> Optional[np.ndarray]:
        """The next frame as (H, W, 3) uint8 RGB, or None at the end."""
        ok, bgr = self.capture.read()
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB) if ok and bgr is not None else None


@dataclass
class VideoBagSummary:
    """What from_videos wrote: the bag, camera names, frames per camera, rate, image size per camera."""

    path: Path
    names: List[str]
    frames: int
    fps: float
    sizes: Dict[str, tuple]
    calibrated: List[str]


def default_names(count: int) -> List[str]:
    return [f"cam{i}" for i in range(count)]


def check_names(names: Sequence[str], count: int) -> List[str]:
    """Camera names for `count` files: valid ROS name tokens, unique, one per file (ValueError otherwise)."""
    names = list(names)
    if len(names) != count:
        raise ValueError(f"--names: {len(names)} names for {count} videos (give one per video, in the same order)")
    bad = [n for n in names if not _NAME.match(n)]
    if bad:
        raise ValueError(f"--names: '{bad[0]}' is not a ROS name (letters, digits, '_', starting with a letter)")
    if len(set(names)) != len(names):
        raise ValueError(f"--names: repeated names in {', '.join(names)}")
    return names


def open_video(path: Path, name: str) -> VideoSource:
    if not path.is_file():
        raise VideoError(f"{path}: no such video file")
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise VideoError(f"{path}: OpenCV cannot open it as a video")
    width, height = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
    if width <= 0 or height <= 0:
        capture.release()
        raise VideoError(f"{path}: the video has no frame size (is it a video?)")
    fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
    return VideoSource(path, name, fps if math.isfinite(fps) else 0.0, width, height,
                       int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0), capture)


def output_size(width: int, height: int, scale: float) -> tuple:
    """(width, height) of a frame scaled by `scale`, rounded to even pixels (chroma-subsampled encodings)."""
    return max(2, 2 * round(width * scale / 2)), max(2, 2 * round(height * scale / 2))


def from_videos(out: Path | str, videos: Sequence[Path | str], names: Optional[Sequence[str]] = None,
                fps: Optional[float] = None, start_s: float = 0.0, max_frames: Optional[int] = None,
                calibrations: Optional[Dict[str, CameraCalibration]] = None, image_format: str = "raw",
                scale: float = 1.0, jpeg_quality: int = 90, overwrite: bool = False,
                progress: Optional[Callable[[int, Optional[int]], None]] = None,
                encoding: str = "rgb8", inputs: Sequence[Path | str] = ()) -> VideoBagSummary:
    """Write the bag (see the module docstring). calibrations: camera name -> calibration (of any image
    size with the video's aspect; K is scaled to the written size). progress(n, total) after each
    frame (total None when the containers do not say). encoding: of the raw images (one of
    muc_ros.bag.images.WRITE_ENCODINGS, e.g. yuv422_yuy2 as a USB camera sends it). inputs: other
    files the bag is made from (calibration files): `out` may be none of them nor of the videos
    (OutputOverlapError, muc_ros.bag.outputs.check_output). Raises VideoError for unreadable
    videos, ValueError for bad arguments."""
    videos = [Path(v) for v in videos]
    if not videos:
        raise ValueError("from-videos: give at least one video file")
    names = check_names(names or default_names(len(videos)), len(videos))
    check_output(out, [*videos, *inputs])
    if image_format not in IMAGE_FORMATS:
        raise ValueError(f"--image-format: got '{image_format}', expected one of {', '.join(IMAGE_FORMATS)}")
    if not (scale > 0 and math.isfinite(scale)) or start_s < 0 or (fps is not None and not fps > 0) \
            or (max_frames is not None and max_frames < 1):
        raise ValueError(f"from-videos: need --scale > 0, --start >= 0, --fps > 0, --max-frames >= 1; got scale={scale}, "
                         f"start={start_s}, fps={fps}, max-frames={max_frames}")
    calibrations = dict(calibrations or {})
    sources: List[VideoSource] = []
    try:
        for path, name in zip(videos, names):
            sources.append(open_video(path, name))
        rate = fps or sources[0].fps
        if not rate > 0:
            raise VideoError(f"{sources[0].path}: the container states no frame rate; give it with --fps")
        for source in sources:  # skip to --start on each file's own clock
            for _ in range(int(round(start_s * (source.fps or rate)))):
                if not source.capture.grab():
                    raise VideoError(f"{source.path}: shorter than --start {start_s} s")
        stamp0 = int(os.stat(sources[0].path).st_mtime) * C.NS_PER_S + int(round(start_s * C.NS_PER_S))
        return _write(Path(out), sources, rate, stamp0, max_frames, calibrations, image_format, scale, jpeg_quality,
                      overwrite, progress, encoding)
    finally:
        for source in sources:
            source.capture.release()


def _write(out: Path, sources: List[VideoSource], rate: float, stamp0: int, max_frames: Optional[int],
           calibrations: Dict[str, CameraCalibration], image_format: str, scale: float, jpeg_quality: int,
           overwrite: bool, progress, encoding: str) -> VideoBagSummary:
    sizes = {s.name: output_size(s.width, s.height, scale) for s in sources}
    infos: Dict[str, CameraCalibration] = {}
    for s in sources:
        if s.name in calibrations:
            infos[s.name] = _fit(calibrations[s.name], s, sizes[s.name])
    known = [s.frames for s in sources if s.frames > 0]
    bounds = known + ([max_frames] if max_frames else [])
    total = min(bounds) if bounds else None
    image_topic = "image" if image_format == "raw" else "image/compressed"
    image_type = "sensor_msgs/msg/Image" if image_format == "raw" else "sensor_msgs/msg/CompressedImage"
    frames = 0
    with BagWriter(out, overwrite=overwrite, inputs=[s.path for s in sources]) as writer:
        for s in sources:
            writer.add_topic(f"/{s.name}/{image_topic}", image_type, qos=[SENSOR_QOS])
            if s.name in infos:
                writer.add_topic(f"/{s.name}/camera_info", "sensor_msgs/msg/CameraInfo", qos=[SENSOR_QOS])
        while max_frames is None or frames < max_frames:
            pixels = [s.read() for s in sources]
            if any(p is None for p in pixels):
                break
            stamp = stamp0 + int(round(frames * C.NS_PER_S / rate))
            for s, rgb in zip(sources, pixels):
                frame_id = f"{s.name}_optical_frame"
                if rgb.shape[1::-1] != sizes[s.name]:
                    rgb = cv2.resize(rgb, sizes[s.name], interpolation=cv2.INTER_AREA)
                if s.name in infos:
                    c = infos[s.name]
                    writer.write_msg(f"/{s.name}/camera_info", stamp, C.camera_info_to_msg(
                        stamp, frame_id, c.width, c.height, c.K, c.distortion, c.distortion_model))
                msg = image_to_msg(stamp, frame_id, rgb, encoding) if image_format == "raw" else \
                    compressed_to_msg(stamp, frame_id, rgb, "jpeg", jpeg_quality)
                writer.write_msg(f"/{s.name}/{image_topic}", stamp, msg)
            frames += 1
            if progress is not None:
                progress(1, total)
    if frames == 0:
        raise VideoError(f"{sources[0].path}: no frame could be read (after --start)")
    return VideoBagSummary(out, [s.name for s in sources], frames, rate, sizes, sorted(infos))


def _fit(calibration: CameraCalibration, source: VideoSource, size: tuple) -> CameraCalibration:
    """The calibration for frames of `size`; refused when its aspect differs from the video's."""
    ratio_video = source.width / source.height
    ratio_calib = calibration.width / calibration.height
    if abs(ratio_video / ratio_calib - 1.0) > 0.01:
        raise ValueError(f"calibration of camera '{source.name}' is for {calibration.width} x {calibration.height} "
                         f"pixels, but {source.path.name} is {source.width} x {source.height} (another aspect ratio: "
                         "wrong camera, or a rotated or cropped video)")
    return calibration.scaled_to(*size)
