"""`muc-ros bag from-videos`: videos the test makes itself, and the real footage when it is there."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import pytest

from muc_ros.bag.images import image_from_msg
from muc_ros.bag.io import BagReader
from muc_ros.bag.outputs import OutputOverlapError
from muc_ros.bag.videos import VideoError, from_videos, output_size
from muc_ros.cli.main import main
from muc_ros.geometry.calibration import CameraCalibration
from real_data import REAL_DIR, REAL_VIDEOS

W, H, FPS = 64, 48, 25.0
K = np.array([[80.0, 0.0, 32.0], [0.0, 80.0, 24.0], [0.0, 0.0, 1.0]])


def _video(path: Path, frames: int, level: int) -> Path:
    """An MJPG .avi whose frame i is grey `level` with a white bar at x = 4 i (to check frame order)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (W, H))
    assert writer.isOpened()
    for i in range(frames):
        frame = np.full((H, W, 3), level, np.uint8)
        frame[:, 4 * i:4 * i + 4] = 255
        writer.write(frame)
    writer.release()
    return path


def _messages(path: Path):
    by_topic = defaultdict(list)
    with BagReader(path) as reader:
        types = {t.name: t.msgtype for t in reader.topics}
        for m in reader.messages():
            by_topic[m.topic].append((m.log_time_ns, reader.deserialize(m)))
    return types, by_topic


def test_frames_get_one_stamp_per_index_and_camera_info_follows_the_scale(tmp_path: Path) -> None:
    a, b = _video(tmp_path / "a.avi", 6, 60), _video(tmp_path / "b.avi", 5, 120)
    calib = {"left": CameraCalibration("left", W, H, K, np.array([0.1, 0.0, 0.0, 0.0, 0.0]))}
    summary = from_videos(tmp_path / "out.mcap", [a, b], names=["left", "right"], calibrations=calib, scale=0.5)
    assert (summary.frames, summary.fps, summary.calibrated) == (5, FPS, ["left"])  # the shorter file ends it
    types, msgs = _messages(tmp_path / "out.mcap")
    assert types == {"/left/image": "sensor_msgs/msg/Image", "/right/image": "sensor_msgs/msg/Image",
                     "/left/camera_info": "sensor_msgs/msg/CameraInfo"}
    stamps = [[int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec) for _, m in msgs[t]]
              for t in ("/left/image", "/right/image", "/left/camera_info")]
    assert stamps[0] == stamps[1] == stamps[2] and np.allclose(np.diff(stamps[0]), 1e9 / FPS)
    left = [image_from_msg(m) for _, m in msgs["/left/image"]]
    assert left[0].shape == (H // 2, W // 2, 3) and abs(int(left[0][0, -1, 0]) - 60) < 12
    assert [int(np.argmax(img[H // 4, :, 0])) // 2 for img in left] == [0, 1, 2, 3, 4]  # bar moves 2 px a frame
    info = msgs["/left/camera_info"][0][1]
    assert (info.width, info.height) == (W // 2, H // 2) and info.k[0] == pytest.approx(40.0)
    assert info.d[0] == pytest.approx(0.1) and msgs["/left/image"][0][1].header.frame_id == "left_optical_frame"


def test_jpeg_start_max_frames_and_fps(tmp_path: Path) -> None:
    a = _video(tmp_path / "a.avi", 8, 90)
    summary = from_videos(tmp_path / "out", [a], fps=10.0, start_s=0.08, max_frames=3, image_format="jpeg")
    assert summary.frames == 3 and summary.names == ["cam0"]
    types, msgs = _messages(tmp_path / "out")
    assert types == {"/cam0/image/compressed": "sensor_msgs/msg/CompressedImage"}
    images = [image_from_msg(m) for _, m in msgs["/cam0/image/compressed"]]
    assert [int(np.argmax(img[H // 2, :, 0])) // 4 for img in images] == [2, 3, 4]  # 0.08 s at 25 fps = 2 frames
    times = [t for t, _ in msgs["/cam0/image/compressed"]]
    assert np.allclose(np.diff(times), 1e8)  # --fps 10


def test_bad_inputs(tmp_path: Path) -> None:
    a = _video(tmp_path / "a.avi", 2, 10)
    with pytest.raises(VideoError, match="no such video"):
        from_videos(tmp_path / "o.mcap", [tmp_path / "missing.mp4"])
    (tmp_path / "text.mp4").write_text("not a video")
    with pytest.raises(VideoError, match="text.mp4"):
        from_videos(tmp_path / "o.mcap", [tmp_path / "text.mp4"])
    with pytest.raises(ValueError, match="2 names for 1 videos"):
        from_videos(tmp_path / "o.mcap", [a], names=["x", "y"])
    with pytest.raises(ValueError, match="'1cam' is not a ROS name"):
        from_videos(tmp_path / "o.mcap", [a], names=["1cam"])
    portrait = CameraCalibration("cam0", H, W, K, np.zeros(5))
    with pytest.raises(ValueError, match="another aspect ratio"):
        from_videos(tmp_path / "o.mcap", [a], calibrations={"cam0": portrait})
    with pytest.raises(OutputOverlapError, match="is the input"):
        from_videos(a, [a], overwrite=True)
    (tmp_path / "calib").mkdir()
    with pytest.raises(OutputOverlapError, match="is inside the input"):
        from_videos(tmp_path / "calib" / "o.mcap", [a], inputs=[tmp_path / "calib"])
    assert main(["bag", "from-videos", "--out", str(a), str(a), "--force", "--quiet"]) == 2  # a usage error
    assert a.stat().st_size > 0
    with pytest.raises(VideoError, match="shorter than --start"):
        from_videos(tmp_path / "o.mcap", [a], start_s=5.0)
    assert output_size(1088, 1920, 0.5) == (544, 960) and output_size(1087, 1919, 1.0) == (1088, 1920)


def test_command_on_the_real_footage(tmp_path: Path, capsys) -> None:
    """The real 4-camera footage with its Qualisys calibration, through the command line."""
    if len(REAL_VIDEOS) != 4:
        pytest.skip(f"the real footage is not at {REAL_DIR}")
    out = tmp_path / "real.mcap"
    args = ["bag", "from-videos", "--out", str(out), *map(str, REAL_VIDEOS), "--calibration",
            str(REAL_DIR / "calibration" / "Calib.qca.txt"), "--scale", "0.25", "--max-frames", "2", "--quiet"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "2 frames per camera at 60 fps" in printed and "camera_info for cam0, cam1, cam2, cam3" in printed
    assert "-p min_period:=0.0150 -p slop:=0.0083" in printed  # 60 fps: below the default min_period
    types, msgs = _messages(out)
    assert sorted(types) == sorted([f"/cam{i}/{t}" for i in range(4) for t in ("image", "camera_info")])
    info = msgs["/cam0/camera_info"][0][1]
    assert (info.width, info.height) == (272, 480) and info.k[0] == pytest.approx(107599.671875 / 64 / 4, rel=1e-3)
    assert main(args) == 1 and "exists" in capsys.readouterr().err  # never replaced without --force
    assert main(args[:-1] + ["--names", "a", "b", "--quiet"]) == 2  # 2 names for 4 videos: a usage error
