"""The "smplerx" backend end to end on a random-weight s32 checkpoint in the official layout, alone
and inside the encoder node's core (muc_ros.core.encoder_core, no DDS)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from muc_ros.core.backends import create_backend
from muc_ros.core.diagnostics import NodeStats
from muc_ros.core.encoder_core import EncoderCore
from muc_ros.encoder.base import EncoderUnavailable
from muc_ros.encoder.smplerx import build_model, save_checkpoint
from muc_ros.encoder.smplerx.preprocess import crop_for_box, crop_image
from muc_ros.geometry.types import ImageFrame


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> str:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("smplerx") / "smpler_x_s32.pth.tar"
    save_checkpoint(build_model("s32"), str(path))
    return str(path)


@pytest.fixture(scope="module")
def encoder(checkpoint):
    enc = create_backend("smplerx", checkpoint=checkpoint)
    yield enc
    enc.close()


def person_image(h: int, w: int, seed: int) -> np.ndarray:
    """A noisy background with a bright upright blob: enough structure for a deterministic forward."""
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 60, size=(h, w, 3), dtype=np.uint8)
    img[h // 6 : h - h // 8, w // 2 - w // 10 : w // 2 + w // 10] = (200, 160, 120)
    return img


def frame(camera: str, stamp: int, pixels: np.ndarray) -> ImageFrame:
    return ImageFrame(stamp_ns=stamp, camera_id=camera, frame_id=f"{camera}_optical", pixels=pixels)


def test_refuses_to_start_without_a_checkpoint(tmp_path):
    with pytest.raises(EncoderUnavailable, match=r"needs an official checkpoint.*smpler_x_.*never runs on random weights"):
        create_backend("smplerx")
    with pytest.raises(EncoderUnavailable, match=r"not found: .*absent\.pth\.tar.*checkpoint="):
        create_backend("smplerx", checkpoint=str(tmp_path / "absent.pth.tar"))
    other = tmp_path / "resnet.pth"
    torch.save({"network": {"module.backbone.conv1.weight": torch.zeros(2)}}, other)
    with pytest.raises(EncoderUnavailable, match="not a SMPLer-X checkpoint"):
        create_backend("smplerx", checkpoint=str(other))


def test_device_options_are_checked(checkpoint):
    with pytest.raises(EncoderUnavailable, match="fp16 runs on CUDA only"):
        create_backend("smplerx", checkpoint=checkpoint, fp16=True)
    with pytest.raises(EncoderUnavailable, match="unknown device"):
        create_backend("smplerx", checkpoint=checkpoint, device="tpu7")
    if not torch.cuda.is_available():
        with pytest.raises(EncoderUnavailable, match="sees no CUDA GPU"):
            create_backend("smplerx", checkpoint=checkpoint, device="cuda")


def test_wrong_size_is_refused(checkpoint):
    with pytest.raises(EncoderUnavailable, match="is SMPLer-X s32, but size h32 was asked for"):
        create_backend("smplerx", checkpoint=checkpoint, size="h32")


def test_batched_estimates_for_two_cameras(encoder):
    a = frame("cam0", 10, person_image(480, 640, 1))
    b = frame("cam1", 11, person_image(240, 320, 2))
    views = encoder.estimate([a, b])
    assert [v.camera_id for v in views] == ["cam0", "cam1"]
    assert encoder.name == "smplerx_s32" and encoder.version.endswith(encoder.report.fingerprint)
    for view, fr in zip(views, (a, b)):
        h, w = fr.pixels.shape[:2]
        assert view.stamp_ns == fr.stamp_ns and view.frame_id == fr.frame_id
        assert (view.image_width, view.image_height) == (w, h)
        assert view.task_tokens.shape == encoder.token_shapes["task_tokens"] == (31, 384)
        assert view.hand_tokens.shape == encoder.token_shapes["hand_tokens"] == (40, 512)
        np.testing.assert_allclose(view.body_box, crop_for_box(np.array([0, 0, w, h]), w, h).xyxy)
        assert 0 < view.camera_estimate[2] < 56.4 and view.params.transl[2] > 0
        assert view.validated().params.betas.shape == (10,)
        for box in (view.left_hand_box, view.right_hand_box, view.face_box):
            assert box[2] > box[0] and box[3] > box[1]
    single = encoder.estimate([b])[0]  # batching must not change a camera's result
    np.testing.assert_allclose(single.params.body_pose, views[1].params.body_pose, atol=1e-4)
    np.testing.assert_allclose(single.task_tokens, views[1].task_tokens, atol=1e-4)


def test_outputs_follow_the_network_and_the_message_conventions(encoder):
    fr = frame("cam0", 5, person_image(480, 640, 3))
    view = encoder.estimate([fr])[0]
    h, w = fr.pixels.shape[:2]
    crop = crop_for_box(np.array([0, 0, w, h]), w, h)
    net = encoder.infer(crop_image(fr.pixels, crop)[None])
    np.testing.assert_allclose(view.params.body_pose, net.body_pose[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(view.camera_estimate, net.cam_trans[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(view.face_box, crop.boxes_to_image(net.face_box[0].numpy()), atol=1e-3)
    # published hand poses are relative to the flat hand: the network's offsets plus the mean hand
    with torch.inference_mode():
        mean = encoder.layer(betas=torch.zeros(1, 10)).full_pose[0, 25:55].reshape(2, 45).numpy()
    np.testing.assert_allclose(view.params.left_hand_pose, net.lhand_pose[0].numpy() + mean[0], atol=1e-5)
    np.testing.assert_allclose(view.params.right_hand_pose, net.rhand_pose[0].numpy() + mean[1], atol=1e-5)


def test_topic_boxes(checkpoint):
    enc = create_backend("smplerx", checkpoint=checkpoint, boxes="topic")
    img = person_image(480, 640, 4)
    assert enc.estimate([frame("cam0", 1_000, img)]) == [None]  # no box yet: no person, nothing published
    enc.boxes.update("cam0", 1_000, np.array([200, 40, 440, 470], np.float32))
    view = enc.estimate([frame("cam0", 1_010, img)])[0]
    np.testing.assert_allclose(view.body_box, crop_for_box(np.array([200, 40, 440, 470]), 640, 480).xyxy)
    assert enc.estimate([frame("cam1", 1_010, img)]) == [None]  # boxes are per camera


def test_encoder_core_publishes_smplerx_views_with_the_image_stamp(encoder):
    warnings = []
    stats = NodeStats("encoder_cam0")
    core = EncoderCore("cam0", encoder, stats, warn=lambda key, msg: warnings.append(msg))
    img = np.random.default_rng(0).integers(0, 255, size=(240, 320, 3), dtype=np.uint8)
    views = core.on_image(1_000_000, "cam0_optical", img, now_ns=5)
    assert len(views) == 1
    view = views[0]
    assert (view.stamp_ns, view.frame_id, view.camera_id) == (1_000_000, "cam0_optical", "cam0")
    assert view.encoder_name == "smplerx_s32" and view.task_tokens.shape == (31, 384)
    assert stats.counters["views_published"] == 1
    # a bad image is dropped and counted, the node goes on
    assert core.on_image(2_000_000, "cam0_optical", img.astype(np.float32), now_ns=6) == []
    assert stats.drops["bad_image"] == 1 and warnings
    assert len(core.on_image(3_000_000, "cam0_optical", img, now_ns=7)) == 1
