"""Replay of what real cameras record: CompressedImage and yuv422_yuy2 bags through the encoder node's
core, an unreadable encoding, and the fusion checkpoint chosen from the views' encoder_name."""

from __future__ import annotations

import pytest

from muc_ros.bag.images import compressed_to_msg, image_from_msg, image_to_msg
from muc_ros.bag.io import BagReader, BagWriter
from muc_ros.bag.typestore import muc_typestore
from muc_ros.cli.main import main
from muc_ros.cli.replay import two_significant
from muc_ros.core.replay import replay_bag
from muc_ros.fusion.model import CheckpointError
from muc_ros.sim.sim_bag import write_sim_bag

SEED = 3


@pytest.fixture(scope="module")
def sim_parts():
    """(average-mode pipeline, its body model: the embedded default)."""
    from muc_ros.fusion.pipeline import FusionPipeline

    pipeline = FusionPipeline.create(mode="average")
    return pipeline, pipeline.body_model


@pytest.fixture(scope="module")
def pipeline(sim_parts):
    return sim_parts[0]


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory, sim_parts):
    path = tmp_path_factory.mktemp("cams") / "full.mcap"
    write_sim_bag(path, num_cameras=2, seconds=0.3, fps=10, seed=SEED, image_size=(80, 60), body_model=sim_parts[1])
    return path


def _rewrite(src, dst, image=None, view=None):
    """Copy `src` without its view estimates; images through image(msg) -> (topic, type, msg), views
    through view(msg) (then they are kept)."""
    store = muc_typestore()
    with BagReader(src) as r, BagWriter(dst) as w:
        added = set()
        for m in r.messages():
            topic, msgtype, data = m.topic, m.msgtype, m.data
            if msgtype == "sensor_msgs/msg/Image" and image is not None:
                topic, msgtype, msg = image(r.deserialize(m), m.topic)
                data = store.serialize_cdr(msg, msgtype)
            elif msgtype == "muc_msgs/msg/ViewEstimate":
                if view is None:
                    continue
                msg = view(r.deserialize(m))
                data = store.serialize_cdr(msg, msgtype)
            if topic not in added:
                w.add_topic(topic, msgtype)
                added.add(topic)
            w.write(topic, m.log_time_ns, bytes(data))


def _views(path):
    with BagReader(path) as r:
        return {t: [m.data for m in r.messages([t])] for t in ("/cam0/view_estimate", "/cam1/view_estimate")}


@pytest.mark.parametrize("kind", ["compressed", "yuv422_yuy2"])
def test_compressed_and_yuyv_bags_replay_like_raw(tmp_path, sim_bag, pipeline, kind):
    """The simulated encoder's views from a png CompressedImage bag (found under <image>/compressed by
    itself) and from a yuv422_yuy2 bag are the bag's own: same frames, same CameraInfo, one path."""
    def convert(msg, topic):
        rgb = image_from_msg(msg)
        stamp = int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)
        if kind == "compressed":
            return topic + "/compressed", "sensor_msgs/msg/CompressedImage", \
                compressed_to_msg(stamp, msg.header.frame_id, rgb, "png")
        return topic, "sensor_msgs/msg/Image", image_to_msg(stamp, msg.header.frame_id, rgb, kind)

    bag = tmp_path / f"{kind}.mcap"
    _rewrite(sim_bag, bag, image=convert)
    result = replay_bag(bag, tmp_path / "out.mcap", pipeline=pipeline, encoder_seed=SEED)
    assert result.inputs == "images" and result.encoder == "simulated" and result.fused == 3
    assert _views(tmp_path / "out.mcap") == _views(sim_bag)
    assert result.stats.notes["intrinsics"] == "camera_info"


def test_an_unreadable_encoding_fuses_nothing_and_exits_1_naming_it(tmp_path, sim_bag, capsys):
    def depth(msg, topic):
        msg.encoding = "32FC1"
        return topic, "sensor_msgs/msg/Image", msg

    bag = tmp_path / "depth.mcap"
    _rewrite(sim_bag, bag, image=depth)
    assert main(["replay", str(bag), "--out", str(tmp_path / "out.mcap"), "--quiet", "-p", "fusion_mode:=average",
                 "--encoder-seed", str(SEED)]) == 1
    err = capsys.readouterr().err
    assert "nothing was fused" in err and "encoding '32FC1'" in err and "bad_encoding x6" in err
    assert err.count("warning: camera") == 1  # the first warning of its kind, shown as it happened


def test_views_pick_their_checkpoint_and_a_mismatch_names_both_token_shapes(tmp_path, sim_bag, capsys):
    views = tmp_path / "views.mcap"
    _rewrite(sim_bag, views, view=lambda msg: msg)
    result = replay_bag(views, tmp_path / "out.mcap", params={"fusion_mode": "jrn"})
    assert result.encoder == "simulated" and result.fused == 3  # the checkpoint for the views' encoder

    def relabel(msg):
        msg.encoder_name = "landmarks"
        return msg

    lying = tmp_path / "lying.mcap"
    _rewrite(sim_bag, lying, view=relabel)
    with pytest.raises(CheckpointError, match=r"task_tokens \(\d+, \d+\).*task_tokens \(\d+, \d+\)") as err:
        replay_bag(lying, tmp_path / "x.mcap", params={"fusion_mode": "jrn"})
    assert "encoder 'landmarks'" in str(err.value)
    # a fusion checkpoint that does not fit the views is a configuration error (exit 2), as every bad checkpoint
    assert main(["replay", str(lying), "--out", str(tmp_path / "y.mcap"), "--quiet", "-p", "fusion_mode:=jrn"]) == 2
    assert "hand_tokens" in capsys.readouterr().err


def test_real_time_factor_has_two_significant_digits():
    assert [two_significant(v) for v in (0.003812, 0.0873, 1.54, 12.3, 154.0)] == ["0.0038", "0.087", "1.5", "12",
                                                                                    "150"]
