"""`muc-ros sim`: the topics it promises, rendered images, determinism, atomic output, CLI errors."""

from __future__ import annotations

import numpy as np
import pytest

from muc_ros.bag import convert as C
from muc_ros.bag.images import image_from_msg
from muc_ros.bag.io import BagReader
from muc_ros.cli.main import main
from muc_ros.sim.render import background
from muc_ros.sim.sim_bag import binning_for, write_sim_bag


@pytest.fixture(scope="module")
def body_model():
    from muc_ros.body import load_body_model

    return load_body_model()


def _messages(path):
    with BagReader(path) as r:
        return [(m.topic, m.log_time_ns, m.data) for m in r.messages()]


def test_binning_fits_the_image_size():
    assert binning_for(1280, 720, (320, 240)) == 4
    assert binning_for(640, 480, (320, 240)) == 2
    assert binning_for(1920, 1080, (320, 240)) == 6
    assert binning_for(300, 200, (320, 240)) == 1


def test_sim_bag_topics_images_and_truth(tmp_path, body_model):
    out = tmp_path / "sim"
    summary = write_sim_bag(out, num_cameras=2, seconds=0.3, fps=10, seed=3, image_size=(96, 72), body_model=body_model)
    assert summary.frames == 3
    with BagReader(out) as r:
        counts = {t.name: (t.msgtype, t.count) for t in r.topics}
        assert counts == {
            "/cam0/image": ("sensor_msgs/msg/Image", 3), "/cam0/camera_info": ("sensor_msgs/msg/CameraInfo", 3),
            "/cam0/view_estimate": ("muc_msgs/msg/ViewEstimate", 3),
            "/cam1/image": ("sensor_msgs/msg/Image", 3), "/cam1/camera_info": ("sensor_msgs/msg/CameraInfo", 3),
            "/cam1/view_estimate": ("muc_msgs/msg/ViewEstimate", 3),
            "/ground_truth": ("muc_msgs/msg/BodyGroundTruth", 3),
        }
        by_topic = {}
        for m in r.messages():
            by_topic.setdefault(m.topic, []).append(r.deserialize(m))
    for cam in ("cam0", "cam1"):
        image, info, view = by_topic[f"/{cam}/image"][0], by_topic[f"/{cam}/camera_info"][0], by_topic[f"/{cam}/view_estimate"][0]
        pixels = image_from_msg(image)
        assert image.encoding == "rgb8" and pixels.shape[1] <= 96 and pixels.shape[0] <= 72
        assert (info.width // info.binning_x, info.height // info.binning_y) == (image.width, image.height)
        assert (view.image_width, view.image_height) == (info.width, info.height)
        assert image.header.frame_id == info.header.frame_id == view.header.frame_id == f"{cam}_optical_frame"
        body_pixels = np.any(pixels != background(image.width, image.height), axis=2).mean()
        assert 0.003 < body_pixels < 0.9, f"{cam}: the body covers {body_pixels:.1%} of the image"
        assert C.stamp_to_ns(image.header.stamp) == C.stamp_to_ns(view.header.stamp)
    gt = C.ground_truth_from_msg(by_topic["/ground_truth"][1])
    assert gt.camera_ids == ["cam0", "cam1"] and gt.camera_poses.shape == (2, 4, 4)
    assert gt.stamp_ns - C.stamp_to_ns(by_topic["/ground_truth"][0].header.stamp) == 100_000_000


def test_same_seed_same_bytes_other_seed_other_bag(tmp_path, body_model):
    kwargs = dict(num_cameras=2, seconds=0.2, fps=10, image_size=(64, 48), body_model=body_model)
    for run, seed in (("a", 5), ("b", 5), ("c", 6)):
        (tmp_path / run).mkdir()
        write_sim_bag(tmp_path / run / "sim.mcap", seed=seed, **kwargs)
    a, b, c = (_messages(tmp_path / run / "sim.mcap") for run in "abc")
    assert a == b
    assert (tmp_path / "a" / "sim.mcap").read_bytes() == (tmp_path / "b" / "sim.mcap").read_bytes()
    assert [m[2] for m in a if m[0] == "/cam0/view_estimate"] != [m[2] for m in c if m[0] == "/cam0/view_estimate"]


def test_views_only_bag(tmp_path, body_model):
    write_sim_bag(tmp_path / "v.mcap", num_cameras=3, seconds=0.2, fps=10, seed=1, images=False, body_model=body_model)
    with BagReader(tmp_path / "v.mcap") as r:
        assert sorted(t.name for t in r.topics) == ["/cam0/view_estimate", "/cam1/view_estimate",
                                                    "/cam2/view_estimate", "/ground_truth"]


def test_cli_errors_leave_no_output(tmp_path, capsys):
    assert main(["sim", "--out", str(tmp_path / "missing" / "x.mcap"), "--quiet"]) == 1
    assert "parent directory" in capsys.readouterr().err
    assert main(["sim", "--cameras", "0", "--out", str(tmp_path / "y.mcap"), "--quiet"]) == 1
    assert "cameras >= 1" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(SystemExit):
        main(["sim", "--image-size", "big", "--out", str(tmp_path / "z")])
