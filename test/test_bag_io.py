"""Bag reading/writing: conversions, schemas other tools can decode, QoS metadata, damaged files."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from muc_ros.bag import convert as C
from muc_ros.bag.images import image_from_msg, image_to_msg
from muc_ros.bag.io import BagError, BagReader, BagWriter, make_qos
from muc_ros.bag.typestore import SOURCE_MSG_DIR, UnknownMessageType, build_typestore, ensure_type, muc_typestore
from muc_ros.geometry.types import BodyGroundTruth, BodyMesh, FusedBody, InvalidInput, SmplxParams, ViewEstimate

VIEW_TOPIC = "/cam0/view_estimate"
GT_TOPIC = "/ground_truth"


def _params(seed: int) -> SmplxParams:
    rng = np.random.default_rng(seed)
    p = SmplxParams()
    for name in C.SMPLX_FIELDS:
        setattr(p, name, rng.normal(0, 0.3, np.asarray(getattr(p, name)).size).astype(np.float32))
    return p


def _view(i: int) -> ViewEstimate:
    return ViewEstimate(stamp_ns=1_000_000_000 + i * 33_333_333, camera_id="cam0", frame_id="cam0_optical_frame",
                        params=_params(i), camera_estimate=np.array([0.1, 0.2, 9.0], np.float32),
                        task_tokens=np.arange(12, dtype=np.float32).reshape(3, 4) * i,
                        hand_tokens=np.zeros((0, 0), np.float32), body_box=np.array([1, 2, 30, 40], np.float32),
                        image_width=320, image_height=240, joint_confidence=np.full(55, 0.5, np.float32),
                        encoder_name="simulated", encoder_version="1")


def _rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _ground_truth(i: int) -> BodyGroundTruth:
    poses = np.stack([np.eye(4), np.eye(4)])
    poses[1, :3, :3] = _rotation(2.5)
    poses[1, :3, 3] = [1.0, -0.5, 3.0]
    return BodyGroundTruth(stamp_ns=1_000_000_000 + i, frame_id="world", world_params=_params(100 + i),
                           camera_ids=["cam0", "cam1"], camera_params=[_params(200 + i), _params(300 + i)],
                           camera_poses=poses)


def _assert_params_equal(a: SmplxParams, b: SmplxParams) -> None:
    for name in C.SMPLX_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _through_cdr(msg):
    store = muc_typestore()
    return store.deserialize_cdr(store.serialize_cdr(msg, msg.__msgtype__), msg.__msgtype__)


def test_view_estimate_round_trip():
    view = _view(3)
    back = C.view_from_msg(_through_cdr(C.view_to_msg(view)))
    assert (back.stamp_ns, back.camera_id, back.frame_id) == (view.stamp_ns, "cam0", "cam0_optical_frame")
    _assert_params_equal(back.params, view.params)
    np.testing.assert_array_equal(back.task_tokens, view.task_tokens)
    assert back.hand_tokens.shape == (0, 0)
    np.testing.assert_array_equal(back.joint_confidence, view.joint_confidence)
    assert (back.image_width, back.encoder_name) == (320, "simulated")


def test_fused_body_and_mesh_round_trip():
    body = FusedBody(stamp_ns=5_000_000_123, frame_id="cam1_optical_frame", params=_params(1),
                     reference_camera_id="cam1", camera_ids=["cam0", "cam1"], view_stamps_ns=[5_000_000_000, 5_000_000_123],
                     joint_weights=np.full((2, 52), 0.5, np.float32), betas_weights=np.full((2, 10), 0.5, np.float32),
                     expression_weights=np.full((2, 10), 0.5, np.float32), fusion_mode="jrn+srn", latency_ms=3.5)
    back = C.fused_from_msg(_through_cdr(C.fused_to_msg(body)))
    assert back.view_stamps_ns == body.view_stamps_ns and back.camera_ids == ["cam0", "cam1"]
    assert back.joint_weights.shape == (2, 52) and back.latency_ms == 3.5
    _assert_params_equal(back.params, body.params)
    mesh = BodyMesh(stamp_ns=7, frame_id="f", topology_id="t", vertices=np.random.rand(5, 3).astype(np.float32),
                    faces=np.array([[0, 1, 2], [2, 3, 4]], np.uint32))
    mback = C.mesh_from_msg(_through_cdr(C.mesh_to_msg(mesh)))
    np.testing.assert_array_equal(mback.vertices, mesh.vertices)
    np.testing.assert_array_equal(mback.faces, mesh.faces)


def test_ground_truth_round_trip_keeps_camera_poses():
    gt = _ground_truth(0)
    back = C.ground_truth_from_msg(_through_cdr(C.ground_truth_to_msg(gt)))
    np.testing.assert_allclose(back.camera_poses, gt.camera_poses, atol=1e-12)
    _assert_params_equal(back.for_camera("cam1"), gt.camera_params[1])


def test_bad_messages_raise_invalid_input_naming_the_field():
    msg = C.view_to_msg(_view(0))
    msg.task_tokens_shape = np.array([5, 4], np.uint32)
    with pytest.raises(InvalidInput, match="task_tokens: shape \\[5, 4\\] does not hold 12 values"):
        C.view_from_msg(msg)
    msg = C.view_to_msg(_view(0))
    msg.params.body_pose[3] = np.nan
    with pytest.raises(InvalidInput, match="camera 'cam0'.*body_pose: contains NaN"):
        C.view_from_msg(msg)


def test_image_conversions():
    pixels = np.random.default_rng(0).integers(0, 255, (4, 6, 3), dtype=np.uint8)
    msg = image_to_msg(1, "cam0_optical_frame", pixels)
    np.testing.assert_array_equal(image_from_msg(_through_cdr(msg)), pixels)
    bgr = image_to_msg(1, "f", pixels[..., ::-1])
    bgr.encoding = "bgr8"
    np.testing.assert_array_equal(image_from_msg(bgr), pixels)
    bgr.encoding = "16UC1"
    with pytest.raises(InvalidInput, match="encoding '16UC1' cannot be read"):
        image_from_msg(bgr)


def test_muc_types_hash_like_rosidl():
    """rosbags' RIHS01 of every muc_msgs type equals the hash rosidl generated at build time."""
    store = muc_typestore()
    share = sys.prefix + "/share/muc_msgs/msg"
    for path in sorted(SOURCE_MSG_DIR.glob("*.msg")):
        name = f"muc_msgs/msg/{path.stem}"
        rosidl = json.load(open(f"{share}/{path.stem}.json"))["type_hashes"]
        expected = next(h["hash_string"] for h in rosidl if h["type_name"] == name)
        assert store.hash_rihs01(name) == expected, name


def test_source_and_installed_definitions_agree():
    source = build_typestore(SOURCE_MSG_DIR)
    for path in SOURCE_MSG_DIR.glob("*.msg"):
        name = f"muc_msgs/msg/{path.stem}"
        assert source.hash_rihs01(name) == muc_typestore().hash_rihs01(name), name


def _write_sample(path, n: int = 20) -> None:
    with BagWriter(path) as w:
        w.add_topic(VIEW_TOPIC, "muc_msgs/msg/ViewEstimate", qos=[make_qos(reliable=False, depth=5)])
        w.add_topic(GT_TOPIC, "muc_msgs/msg/BodyGroundTruth", qos=[make_qos(transient_local=True, depth=1)])
        for i in range(n):
            view = _view(i)
            w.write_msg(VIEW_TOPIC, view.stamp_ns, C.view_to_msg(view))
            w.write_msg(GT_TOPIC, view.stamp_ns, C.ground_truth_to_msg(_ground_truth(i)))


@pytest.mark.parametrize("name", ["bag", "bag.mcap"])
def test_written_bag_reads_back(tmp_path, name):
    path = tmp_path / name
    _write_sample(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name], "temporary files left beside the output"
    with BagReader(path) as r:
        assert [(t.name, t.msgtype, t.count) for t in r.topics] == [
            (VIEW_TOPIC, "muc_msgs/msg/ViewEstimate", 20), (GT_TOPIC, "muc_msgs/msg/BodyGroundTruth", 20)]
        assert r.duration_ns == 19 * 33_333_333
        qos = {t.name: t.qos[0] for t in r.topics}
        assert qos[VIEW_TOPIC].reliability.name == "BEST_EFFORT" and qos[VIEW_TOPIC].depth == 5
        assert qos[GT_TOPIC].durability.name == "TRANSIENT_LOCAL"
        views = [C.view_from_msg(r.deserialize(m)) for m in r.messages([VIEW_TOPIC])]
    assert [v.stamp_ns for v in views] == [_view(i).stamp_ns for i in range(20)]
    np.testing.assert_array_equal(views[7].task_tokens, _view(7).task_tokens)


def test_directory_bag_metadata_has_qos_and_hashes(tmp_path):
    _write_sample(tmp_path / "bag")
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["relative_file_paths"] == ["bag.mcap"]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    view_meta = topics[VIEW_TOPIC]["topic_metadata"]
    assert view_meta["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert view_meta["type_description_hash"] == muc_typestore().hash_rihs01("muc_msgs/msg/ViewEstimate")
    assert topics[VIEW_TOPIC]["message_count"] == 20


def test_schemas_hold_full_definitions_and_decode_with_mcap_ros2(tmp_path):
    """mcap-ros2-support decodes every message from the file's own ros2msg schema (no .msg files)."""
    path = tmp_path / "bag.mcap"
    _write_sample(path, n=3)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages())
    assert len(decoded) == 6
    for schema, channel, _message, _msg in decoded:
        assert schema.encoding == "ros2msg"
        text = schema.data.decode()
        assert "MSG: muc_msgs/SmplxParams" in text and "MSG: std_msgs/Header" in text
        assert "MSG: builtin_interfaces/Time" in text
        assert "offered_qos_profiles" in channel.metadata
    gt = next(m for s, _, _, m in decoded if s.name == "muc_msgs/msg/BodyGroundTruth")
    assert list(gt.camera_ids) == ["cam0", "cam1"]
    assert abs(gt.camera_poses[1].position.z - 3.0) < 1e-12
    np.testing.assert_allclose(gt.camera_params[1].betas, _params(300).betas)
    view = next(m for s, _, _, m in decoded if s.name == "muc_msgs/msg/ViewEstimate")
    assert list(view.task_tokens_shape) == [3, 4]


@pytest.mark.parametrize("name", ["bag", "bag.mcap"])
def test_rosbags_decodes_from_the_bag_definitions_alone(tmp_path, name):
    """rosbags' AnyReader with a plain Jazzy store (no muc_msgs) learns our types from the bag."""
    path = tmp_path / name
    _write_sample(path, n=4)
    store = get_typestore(Stores.ROS2_JAZZY)
    assert "muc_msgs/msg/ViewEstimate" not in store.types
    with AnyReader([path], default_typestore=store) as reader:
        msgs = [reader.deserialize(raw, conn.msgtype) for conn, _, raw in reader.messages()]
    views = [m for m in msgs if m.__msgtype__ == "muc_msgs/msg/ViewEstimate"]
    assert len(views) == 4 and views[2].camera_id == "cam0"
    np.testing.assert_array_equal(views[2].params.body_pose, _view(2).params.body_pose)


def test_writer_failure_leaves_nothing_behind(tmp_path):
    path = tmp_path / "out.mcap"
    with pytest.raises(RuntimeError, match="boom"):
        with BagWriter(path) as w:
            w.add_topic(VIEW_TOPIC, "muc_msgs/msg/ViewEstimate")
            w.write_msg(VIEW_TOPIC, 1, C.view_to_msg(_view(0)))
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_background_calls_keep_order_and_raise_the_first_error():
    from muc_ros.core.background import BackgroundCalls

    seen = []
    calls = BackgroundCalls(max_pending=2)
    for i in range(100):
        calls.submit(seen.append, i)
    calls.close()
    assert seen == list(range(100))

    def fail_on_three(i):
        if i == 3:
            raise ValueError(f"bad {i}")
        seen.append(i)

    seen.clear()
    calls = BackgroundCalls()
    for i in range(6):
        calls.submit(fail_on_three, i)
    with pytest.raises(ValueError, match="bad 3"):
        calls.close()
    assert seen == [0, 1, 2]  # nothing after the failing call
    with pytest.raises(ValueError, match="max_pending"):
        BackgroundCalls(max_pending=0)


def test_writer_refuses_existing_output_and_unknown_types(tmp_path):
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagError, match="taken: exists already"):
        BagWriter(tmp_path / "taken")
    with pytest.raises(BagError, match="topic /x: unknown message type 'nopkg/msg/Nothing'"):
        with BagWriter(tmp_path / "out") as w:
            w.add_topic("/x", "nopkg/msg/Nothing")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_ensure_type_loads_definitions_from_share(tmp_path, monkeypatch):
    msg_dir = tmp_path / "share" / "mypkg" / "msg"
    msg_dir.mkdir(parents=True)
    (msg_dir / "Inner.msg").write_text("float64 value\n")
    (msg_dir / "Outer.msg").write_text("std_msgs/Header header\nmypkg/Inner[] inner\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    store = build_typestore()
    assert ensure_type(store, "mypkg/Outer") == "mypkg/msg/Outer"
    assert "MSG: mypkg/Inner" in store.generate_msgdef("mypkg/msg/Outer", ros_version=2)[0]
    with pytest.raises(UnknownMessageType, match="not a ROS message type name"):
        ensure_type(store, "no slashes")


@pytest.fixture
def sample_bytes(tmp_path) -> bytes:
    _write_sample(tmp_path / "good.mcap", n=200)
    return (tmp_path / "good.mcap").read_bytes()


def _read_all(path) -> int:
    with BagReader(path) as r:
        return sum(1 for _ in r.messages())


def test_truncated_mcap_names_file_and_position(tmp_path, sample_bytes):
    path = tmp_path / "cut.mcap"
    path.write_bytes(sample_bytes[: len(sample_bytes) // 2])
    with pytest.raises(BagError) as err:
        _read_all(path)
    text = str(err.value)
    assert str(path) in text and f"is {len(sample_bytes) // 2} bytes" in text
    assert "the last complete MCAP record ends at byte" in text


def test_corrupt_chunk_is_reported_not_silently_short(tmp_path, sample_bytes):
    data = bytearray(sample_bytes)
    middle = len(data) // 3
    data[middle: middle + 64] = b"\xa5" * 64
    path = tmp_path / "bad.mcap"
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match=f"{path}: corrupt"):
        _read_all(path)


@pytest.mark.parametrize("content,expected", [(b"", "empty"), (b"not an mcap at all" * 5, "magic")])
def test_empty_or_foreign_file(tmp_path, content, expected):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with pytest.raises(BagError, match=f"{path}: .*{expected}"):
        _read_all(path)


def test_missing_path(tmp_path):
    with pytest.raises(BagError, match="nothing.mcap: no such file or directory"):
        BagReader(tmp_path / "nothing.mcap")


def test_bag_without_messages(tmp_path):
    with BagWriter(tmp_path / "empty") as w:
        w.add_topic(VIEW_TOPIC, "muc_msgs/msg/ViewEstimate")
    with BagReader(tmp_path / "empty") as r:
        assert r.message_count == 0 and r.duration_ns == 0 and list(r.messages()) == []
        assert [t.count for t in r.topics] == [0]


def test_chunks_are_zstd_level_1_as_rosbag2_writes_them_and_other_mcap_writers_keep_their_level(tmp_path):
    import zstandard
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader
    from mcap.writer import Writer as McapWriter

    from muc_ros.bag.zstd_level import ROSBAG2_ZSTD_LEVEL

    path = tmp_path / "views.mcap"
    with BagWriter(path) as writer:
        writer.add_topic(VIEW_TOPIC, "muc_msgs/msg/ViewEstimate")
        for i in range(1200):  # several 1 MB chunks
            writer.write_msg(VIEW_TOPIC, 1_000_000_000 + i, C.view_to_msg(_view(i)))
    plain = tmp_path / "plain.mcap"
    with open(plain, "wb") as f:  # an mcap Writer of the user's, outside BagWriter, in the same process
        other = McapWriter(f)
        other.start()
        channel = other.register_channel("/x", "raw", 0)
        for i in range(200):
            other.add_message(channel, i, np.full(2048, i % 7, np.float64).tobytes() + bytes(range(256)) * 8, i)
        other.finish()

    def chunks(p):
        with open(p, "rb") as f:
            return [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]

    ours, theirs = chunks(path), chunks(plain)
    assert len(ours) >= 2 and all(c.compression == "zstd" for c in ours + theirs)
    for chunk in ours:
        raw = zstandard.ZstdDecompressor().decompress(chunk.data)
        assert chunk.data == zstandard.ZstdCompressor(level=ROSBAG2_ZSTD_LEVEL).compress(raw)
        assert chunk.data != zstandard.compress(raw)  # level 3, the mcap library's
    for chunk in theirs:
        assert chunk.data == zstandard.compress(zstandard.ZstdDecompressor().decompress(chunk.data))
    with BagReader(path) as reader:
        assert [C.view_from_msg(reader.deserialize(m)).stamp_ns for m in reader.messages([VIEW_TOPIC])][-1] \
            == _view(1199).stamp_ns
