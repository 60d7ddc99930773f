"""`muc-ros replay`: the fusion node's core over a bag, offline, with the bag's time as the clock."""

from __future__ import annotations

import subprocess
import sys
from collections import defaultdict

import numpy as np
import pytest
from compare import FUSED_ATOL, assert_close
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from muc_ros.bag import convert as C
from muc_ros.bag.io import BagError, BagReader, BagWriter
from muc_ros.cli.main import main
from muc_ros.core.param_file import node_parameters
from muc_ros.core.params import ParameterError
from muc_ros.core.replay import replay_bag
from muc_ros.sim.sim_bag import write_sim_bag

SEED = 2


@pytest.fixture(scope="module")
def body_model():
    from muc_ros.body import load_body_model

    return load_body_model()


@pytest.fixture(scope="module")
def pipeline(body_model):
    from muc_ros.fusion.pipeline import FusionPipeline

    return FusionPipeline.create(mode="average", body_model=body_model)


@pytest.fixture(scope="module")
def views_bag(tmp_path_factory, body_model):
    path = tmp_path_factory.mktemp("replay") / "views.mcap"
    write_sim_bag(path, num_cameras=3, seconds=0.6, fps=10, seed=SEED, images=False, body_model=body_model)
    return path


@pytest.fixture(scope="module")
def image_bag(tmp_path_factory, body_model):
    """A sim bag with its view_estimate topics removed (images, camera info, ground truth), and the original."""
    root = tmp_path_factory.mktemp("images")
    write_sim_bag(root / "full.mcap", num_cameras=2, seconds=0.3, fps=10, seed=SEED, image_size=(80, 60),
                  body_model=body_model)
    _copy(root / "full.mcap", root / "images.mcap", keep=lambda topic: not topic.endswith("view_estimate"))
    return root / "images.mcap", root / "full.mcap"


def _copy(src, dst, keep=lambda topic: True, edit=lambda message, data: data):
    with BagReader(src) as r, BagWriter(dst) as w:
        for t in r.topics:
            if keep(t.name):
                w.add_topic(t.name, t.msgtype, qos=t.qos)
        for m in r.messages():
            if keep(m.topic):
                w.write(m.topic, m.log_time_ns, edit(m, m.data))


def _topics(path):
    with BagReader(path) as r:
        out = defaultdict(list)
        for m in r.messages():
            out[m.topic].append(m)
        return out, r


def _views(path, topic):
    return [C.view_from_msg(m) for m in _decoded(path, topic)]


def _decoded(path, topic):
    with BagReader(path) as r:
        return [r.deserialize(m) for m in r.messages([topic])]


def test_replay_fuses_every_frame_like_the_pipeline(tmp_path, views_bag, pipeline):
    result = replay_bag(views_bag, tmp_path / "out", pipeline=pipeline)
    out, _ = _topics(tmp_path / "out")
    inputs, _ = _topics(views_bag)
    assert set(out) == {"/cam0/view_estimate", "/cam1/view_estimate", "/cam2/view_estimate", "/ground_truth",
                        "/fused_body", "/mesh", "/markers"}
    for topic in ("/cam0/view_estimate", "/ground_truth"):
        assert [m.data for m in out[topic]] == [m.data for m in inputs[topic]], f"{topic} not copied unchanged"
    fused = [C.fused_from_msg(m) for m in _decoded(tmp_path / "out", "/fused_body")]
    assert len(fused) == result.fused == 6 and result.stats.counters["partial_sets"] == 0
    views = defaultdict(list)
    for m in _decoded(views_bag, "/cam0/view_estimate") + _decoded(views_bag, "/cam1/view_estimate") + \
            _decoded(views_bag, "/cam2/view_estimate"):
        v = C.view_from_msg(m)
        views[v.stamp_ns].append(v)
    assert [b.stamp_ns for b in fused] == sorted(views)
    for body in fused:
        direct = pipeline.fuse(sorted(views[body.stamp_ns], key=lambda v: v.camera_id), "cam0", body.stamp_ns).body
        assert body.camera_ids == ["cam0", "cam1", "cam2"] and body.reference_camera_id == "cam0"
        for name in C.SMPLX_FIELDS:
            np.testing.assert_allclose(getattr(body.params, name), getattr(direct.params, name), atol=1e-6)
    # outputs are written at the bag time their set was complete: never before the newest view
    for m, body in zip(out["/fused_body"], fused):
        assert m.log_time_ns >= max(body.view_stamps_ns)
    assert 0 < len(out["/mesh"]) <= len(fused) and 0 < len(out["/markers"]) <= len(fused)
    assert result.realtime_factor > 0 and result.bag_s == pytest.approx(0.5)


def test_replay_output_decodes_without_our_msg_files(tmp_path, views_bag, pipeline):
    replay_bag(views_bag, tmp_path / "out.mcap", pipeline=pipeline, params={"marker_face_stride": 64})
    with open(tmp_path / "out.mcap", "rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    by_type = defaultdict(list)
    for schema, _, _, msg in decoded:
        assert schema.encoding == "ros2msg"
        by_type[schema.name].append(msg)
    marker = by_type["visualization_msgs/msg/MarkerArray"][0].markers[0]
    assert marker.type == 11 and len(marker.points) % 3 == 0 and len(marker.points) > 0
    mesh = by_type["muc_msgs/msg/BodyMesh"][0]
    assert len(mesh.vertices) == 3 * mesh.num_vertices
    assert len(by_type["muc_msgs/msg/FusedBody"]) == 6


def test_replay_from_images_reproduces_the_simulated_estimates(tmp_path, image_bag, pipeline):
    images, full = image_bag
    result = replay_bag(images, tmp_path / "out", pipeline=pipeline, encoder_seed=SEED)
    assert result.inputs == "images" and result.fused == 3
    out, _ = _topics(tmp_path / "out")
    # the simulator poses both cameras' bodies in one batch, replay one image at a time: the same
    # estimates to float rounding (compare.py), stamps, ids and frames exactly
    for cam in ("cam0", "cam1"):
        assert_close(_views(tmp_path / "out", f"/{cam}/view_estimate"), _views(full, f"/{cam}/view_estimate"), cam)
    assert len(out["/cam0/image"]) == 3 and len(out["/cam0/camera_info"]) == 3
    forced = replay_bag(full, tmp_path / "forced.mcap", pipeline=pipeline, inputs="images", encoder_seed=SEED)
    assert forced.inputs == "images"
    assert_close(_views(tmp_path / "forced.mcap", "/cam1/view_estimate"), _views(full, "/cam1/view_estimate"))
    _copy(full, tmp_path / "views_only.mcap", keep=lambda topic: topic.endswith("view_estimate"))
    with pytest.raises(BagError, match="no camera topics: expected sensor_msgs/msg/Image or sensor_msgs/msg/CompressedImage messages"):
        replay_bag(tmp_path / "views_only.mcap", tmp_path / "x.mcap", pipeline=pipeline, inputs="images")


def _gapped(views_bag, path):
    """views_bag with cam2 silent after its third view: sets of 3, 3, 3, 2, 2, 2 views."""
    with BagReader(views_bag) as r:
        late = sorted({m.log_time_ns for m in r.messages(["/cam2/view_estimate"])})[3:]
    with BagReader(views_bag) as r, BagWriter(path) as w:
        for t in r.topics:
            w.add_topic(t.name, t.msgtype, qos=t.qos)
        for m in r.messages():
            if not (m.topic == "/cam2/view_estimate" and m.log_time_ns in late):
                w.write(m.topic, m.log_time_ns, m.data)
    return path


def test_silent_camera_gives_partial_sets(tmp_path, views_bag, pipeline):
    gapped = _gapped(views_bag, tmp_path / "gapped.mcap")
    result = replay_bag(gapped, tmp_path / "out", pipeline=pipeline)
    fused = [C.fused_from_msg(m) for m in _decoded(tmp_path / "out", "/fused_body")]
    assert len(fused) == 6 and result.stats.counters["partial_sets"] == 3
    assert [len(b.camera_ids) for b in fused] == [3, 3, 3, 2, 2, 2]
    with pytest.raises(ParameterError, match="min_views"):
        replay_bag(gapped, tmp_path / "bad", pipeline=pipeline, params={"min_views": 0})


@pytest.mark.parametrize("srn_rate", [0.0, 4.0])
def test_batched_replay_writes_what_one_set_at_a_time_writes(tmp_path, views_bag, body_model, srn_rate):
    """srn_rate 4 Hz (sets at 10 Hz): the SRN runs on sets 0 and 3, the others reuse its logits, batched
    or not (sets 4 and 5 in a later batch than their source)."""
    from muc_ros.fusion.pipeline import FusionPipeline

    srn = FusionPipeline.create(body_model=body_model, srn_rate=srn_rate)  # jrn+srn: padding reaches the SRN
    gapped = _gapped(views_bag, tmp_path / "gapped.mcap")
    runs = {}
    for batch in (1, 4):  # batches of 3, 3, 3, 2 views (padded to 3) and 2, 2
        result = replay_bag(gapped, tmp_path / f"b{batch}.mcap", pipeline=srn, batch_size=batch)
        runs[batch] = result, _topics(tmp_path / f"b{batch}.mcap")[0]
    (one, one_out), (many, many_out) = runs[1], runs[4]
    assert many.fused == one.fused == 6 and many.stats.counters == one.stats.counters
    assert set(many_out) == set(one_out)
    for topic in one_out:  # every output at the same log time, in the same order
        assert [m.log_time_ns for m in many_out[topic]] == [m.log_time_ns for m in one_out[topic]], topic
    for a, b in zip(one.bodies, many.bodies):
        assert (a.stamp_ns, a.camera_ids, a.reference_camera_id) == (b.stamp_ns, b.camera_ids, b.reference_camera_id)
        for name in C.SMPLX_FIELDS:
            np.testing.assert_allclose(getattr(b.params, name), getattr(a.params, name), atol=FUSED_ATOL)
        np.testing.assert_allclose(b.betas_weights, a.betas_weights, atol=FUSED_ATOL)
    assert [len(b.camera_ids) for b in many.bodies] == [3, 3, 3, 2, 2, 2]
    reused = [np.allclose(b.betas_weights, one.bodies[k].betas_weights[:len(b.camera_ids)], atol=1e-6)
              for b, k in zip(one.bodies[1:], (0, 0, 2, 3, 3))]
    assert reused == ([True, True, False, True, True] if srn_rate else [False] * 5)


def test_bad_views_are_dropped_and_counted(tmp_path, views_bag, pipeline):
    store_msgs = _decoded(views_bag, "/cam1/view_estimate")
    bad_stamp = C.stamp_to_ns(store_msgs[2].header.stamp)
    from muc_ros.bag.typestore import muc_typestore

    store = muc_typestore()

    def edit(message, data):
        if message.topic == "/cam2/view_estimate" and message.log_time_ns == bad_stamp:
            return b"\x00\x01\x00\x00 truncated"
        if message.topic != "/cam1/view_estimate":
            return data
        msg = store.deserialize_cdr(data, message.msgtype)
        if C.stamp_to_ns(msg.header.stamp) == bad_stamp:
            msg.params.body_pose = np.where(np.arange(63) == 0, np.nan, msg.params.body_pose).astype(np.float32)
        return bytes(store.serialize_cdr(msg, message.msgtype))

    _copy(views_bag, tmp_path / "nan.mcap", edit=edit)
    result = replay_bag(tmp_path / "nan.mcap", tmp_path / "out", pipeline=pipeline)
    fused = [C.fused_from_msg(m) for m in _decoded(tmp_path / "out", "/fused_body")]
    assert result.dropped["not_finite"] == 1 and result.dropped["undecodable"] == 1
    assert len(fused) == 6 and [len(b.camera_ids) for b in fused] == [3, 3, 1, 3, 3, 3]


def test_bags_replay_cannot_use(tmp_path, pipeline):
    with BagWriter(tmp_path / "empty.mcap") as w:
        w.add_topic("/cam0/view_estimate", "muc_msgs/msg/ViewEstimate")
    with pytest.raises(BagError, match="empty.mcap: the bag holds no messages"):
        replay_bag(tmp_path / "empty.mcap", tmp_path / "o1", pipeline=pipeline)
    with BagWriter(tmp_path / "nocam.mcap") as w:
        w.add_topic("/chatter", "std_msgs/msg/String")
        w.write_msg("/chatter", 1, C._T("std_msgs/msg/String")(data="hi"))
    with pytest.raises(BagError, match=r"nocam.mcap: no camera topics: .*found /chatter \(std_msgs/msg/String, 1\)"):
        replay_bag(tmp_path / "nocam.mcap", tmp_path / "o2", pipeline=pipeline)
    with pytest.raises(BagError, match="nothere: no such file"):
        replay_bag(tmp_path / "nothere", tmp_path / "o3", pipeline=pipeline)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.mcap", "nocam.mcap"]


def test_a_failed_write_stops_replay_and_leaves_no_output(tmp_path, views_bag, pipeline, monkeypatch):
    """Writes run on the replay's writer thread; their error still ends the replay, with nothing left."""
    real_write = BagWriter.write

    def disk_full_at_markers(self, topic, log_time_ns, data):
        if topic == "/markers":
            raise BagError(f"{self.path}: writing failed: OSError: [Errno 28] No space left on device")
        real_write(self, topic, log_time_ns, data)

    monkeypatch.setattr(BagWriter, "write", disk_full_at_markers)
    with pytest.raises(BagError, match="out.mcap: writing failed: .*No space left"):
        replay_bag(views_bag, tmp_path / "out.mcap", pipeline=pipeline)
    assert list(tmp_path.iterdir()) == []


def test_params_file_and_unknown_parameter(tmp_path, views_bag, pipeline):
    (tmp_path / "p.yaml").write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n    slop: 0.001\n"
                                     "fusion_node:\n  ros__parameters:\n    smoothing:\n      enabled: true\n")
    params = node_parameters(tmp_path / "p.yaml", "/fusion_node")
    assert params == {"use_sim_time": True, "slop": 0.001, "smoothing.enabled": True}
    result = replay_bag(views_bag, tmp_path / "smooth", pipeline=pipeline, params=params)
    assert result.fused == 6
    with pytest.raises(ParameterError, match="parameter 'no_such_thing'"):
        replay_bag(views_bag, tmp_path / "x", pipeline=pipeline, params={"no_such_thing": 1})


@pytest.mark.parametrize("param, words", [
    ("smoothing.enabled:='false'", "parameter 'smoothing.enabled': got 'false' (a string), allowed: true or false"),
    ("slop:=true", "parameter 'slop': got True (a bool), allowed: a number from 0 to 10 (seconds)"),
    ("device:=0", "parameter 'device': got 0 (an integer), allowed: cpu, cuda or cuda:<index>"),
    ("view_topics:=cam0/view_estimate", "parameter 'view_topics': got 'cam0/view_estimate' (a string)"),
    ("view_topics:=[bad name!]", "'bad name!' contains ' '"),
    ("view_topics:=[cam0/view_estimate, /cam0/view_estimate]", "are both /cam0/view_estimate"),
    ("queue_size:=2.5", "parameter 'queue_size': got 2.5 (a float), allowed: an integer from 1 to 10000"),
])
def test_cli_refuses_a_parameter_of_the_wrong_type_with_exit_2(tmp_path, views_bag, capsys, param, words):
    assert main(["replay", str(views_bag), "--out", str(tmp_path / "o.mcap"), "-p", param, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "o.mcap").exists()


def test_cli_takes_a_standard_ros_params_file(tmp_path, views_bag, capsys):
    (tmp_path / "p.yaml").write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                                     "/fusion_node:\n  ros__parameters:\n    fusion_mode: average\n"
                                     "/**/encoder_node:\n  ros__parameters:\n    backend: simulated\n")
    assert main(["replay", str(views_bag), "--out", str(tmp_path / "o.mcap"), "--params-file",
                 str(tmp_path / "p.yaml"), "--quiet"]) == 0
    assert "6 fused bodies" in capsys.readouterr().out
    (tmp_path / "q.yaml").write_text("/**/fusion_node:\n  ros__parameters:\n    fusion_mode: [average]\n")
    assert main(["replay", str(views_bag), "--out", str(tmp_path / "q.mcap"), "--params-file",
                 str(tmp_path / "q.yaml"), "--quiet"]) == 2
    assert "parameter 'fusion_mode': got ['average']" in capsys.readouterr().err


def test_cli_prints_speed_and_metrics(tmp_path, views_bag, capsys):
    assert main(["replay", str(views_bag), "--out", str(tmp_path / "o.mcap"), "-p", "fusion_mode:=average",
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "6 fused bodies" in text and "x real time" in text
    assert "| PA-MPJPE |" in text and "| PA-MPVPE hands |" in text and "body geodesic" in text
    rows = {line.split("|")[1].strip(): float(line.split("|")[2]) for line in text.splitlines()
            if line.startswith("| ") and line[2:3].isalpha() and line.split("|")[2].strip()[:1].isdigit()}
    # the baselines fuse the same views: the average baseline is the fused "average" body itself
    assert set(rows) == {"fused (average)", "average", "chordal_mean", "median", "confidence", "confidence_median"}
    assert abs(rows["fused (average)"] - rows["average"]) < 1e-6 * max(1.0, rows["average"]) + 0.05
    assert "strongest baseline" in text
    assert main(["replay", str(tmp_path / "none.mcap"), "--out", str(tmp_path / "p.mcap"), "--quiet"]) == 1
    assert "none.mcap: no such file or directory; no output written" in capsys.readouterr().err


@pytest.mark.parametrize("option", ["--threads", "--workers"])
def test_cli_refuses_a_thread_count_below_one(tmp_path, views_bag, capsys, option):
    with pytest.raises(SystemExit) as exit_info:
        main(["replay", str(views_bag), "--out", str(tmp_path / "o.mcap"), option, "0"])
    assert exit_info.value.code == 2
    assert f"argument {option}: got '0', expected an integer >= 1" in capsys.readouterr().err
    assert not (tmp_path / "o.mcap").exists()


def test_cli_with_one_worker_writes_what_two_write(tmp_path, views_bag):
    for workers in ("1", "2"):
        assert main(["replay", str(views_bag), "--out", str(tmp_path / f"w{workers}.mcap"), "--workers", workers,
                     "--quiet"]) == 0
    one, two = (_decoded(tmp_path / f"w{w}.mcap", "/fused_body") for w in ("1", "2"))
    assert [C.fused_from_msg(m).stamp_ns for m in one] == [C.fused_from_msg(m).stamp_ns for m in two]
    for a, b in zip(one, two):
        np.testing.assert_allclose(C.fused_from_msg(a).params.body_pose, C.fused_from_msg(b).params.body_pose,
                                   atol=1e-6)


@pytest.mark.graph
def test_offline_replay_does_not_load_rclpy():
    code = "import sys, muc_ros.core.replay, muc_ros.sim.sim_bag, muc_ros.bag.info; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr


def test_a_bag_whose_views_all_fail_to_decode_is_an_error(tmp_path, views_bag, pipeline, capsys):
    """Every ViewEstimate cut short: an error naming the bag (the first view that does not decode, or the
    drops), not '0 fused bodies'."""
    cut = tmp_path / "cut.mcap"
    _copy(views_bag, cut, edit=lambda m, data: data[:len(data) // 2] if m.topic.endswith("view_estimate") else data)
    with pytest.raises(BagError, match=r"cut.mcap: .*(nothing was fused \(undecodable x18|cannot decode)"):
        replay_bag(cut, tmp_path / "out.mcap", pipeline=pipeline)
    assert main(["replay", str(cut), "--out", str(tmp_path / "out.mcap"), "-p", "fusion_mode:=average", "--quiet"]) == 1
    assert "cut.mcap" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.mcap"]
