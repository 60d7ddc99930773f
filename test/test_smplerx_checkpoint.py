"""Loading SMPLer-X checkpoints in the official layout (written here from random s32 weights)."""

from __future__ import annotations

import pytest
import torch

from muc_ros.encoder.smplerx import CheckpointError, build_model, load_checkpoint, save_checkpoint
from muc_ros.encoder.smplerx.checkpoint import detect_size, normalise_keys


@pytest.fixture(scope="module")
def s32_model():
    torch.manual_seed(0)
    return build_model("s32")


@pytest.fixture(scope="module")
def s32_file(s32_model, tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "smpler_x_s32.pth.tar"
    save_checkpoint(s32_model, str(path))
    return str(path)


def assert_same_weights(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k


def test_official_layout_round_trip(s32_model, s32_file):
    raw = torch.load(s32_file, map_location="cpu", weights_only=True)
    assert set(raw) == {"network", "epoch"}
    assert all(k.startswith("module.") for k in raw["network"])
    model, report = load_checkpoint(s32_file)
    assert report.size == "s32" and report.naming == "current"
    assert not report.missing and not report.unexpected and not report.ignored
    assert len(report.fingerprint) == 12 and not next(model.parameters()).is_meta
    assert_same_weights(model, s32_model)
    x = torch.rand(1, 3, 512, 384)
    with torch.no_grad():
        assert torch.allclose(model(x).body_pose, s32_model(x).body_pose)


def test_legacy_naming_and_smplx_buffers(s32_model, tmp_path):
    state = {}
    for k, v in s32_model.state_dict().items():
        k = k.replace("encoder.", "backbone.", 1).replace("body_regressor.", "body_rotation_net.", 1)
        state["module." + k.replace("hand_regressor.", "hand_rotation_net.", 1)] = v
    state["module.smplx_layer.v_template"] = torch.zeros(5, 3)  # some exports keep SMPL-X buffers
    path = tmp_path / "legacy.pth.tar"
    torch.save({"network": state}, path)
    model, report = load_checkpoint(str(path), size="s32")
    assert report.naming == "legacy" and report.ignored == ["smplx_layer.v_template"]
    assert_same_weights(model, s32_model)


def test_wrong_size_names_both(s32_file):
    with pytest.raises(CheckpointError, match=r"is SMPLer-X s32, but size b32 was asked for"):
        load_checkpoint(s32_file, size="b32")


def test_strict_reports_missing_and_unexpected(s32_model, tmp_path):
    state = {"module." + k: v for k, v in s32_model.state_dict().items() if not k.startswith("face_regressor.")}
    state["module.extra_head.weight"] = torch.zeros(2)
    path = tmp_path / "partial.pth.tar"
    torch.save({"network": state}, path)
    with pytest.raises(CheckpointError, match=r"4 missing keys.*face_regressor.*1 unexpected keys.*extra_head"):
        load_checkpoint(str(path))
    model, report = load_checkpoint(str(path), strict=False)
    assert report.missing == sorted(k for k in s32_model.state_dict() if k.startswith("face_regressor."))
    assert report.unexpected == ["extra_head.weight"]
    assert torch.equal(model.encoder.task_tokens, s32_model.encoder.task_tokens)


def test_other_models_are_named():
    small = {"encoder.task_tokens": torch.zeros(1, 80, 8), "encoder.pos_embed": torch.zeros(1, 193, 8)}
    with pytest.raises(CheckpointError, match="SMPLest-X"):
        detect_size(small, "x.pth.tar")
    with pytest.raises(CheckpointError, match="not a SMPLer-X checkpoint.*first keys: backbone.conv1.weight"):
        detect_size({"backbone.conv1.weight": torch.zeros(1)}, "resnet.pth")
    odd = {"encoder.task_tokens": torch.zeros(1, 31, 512), "encoder.pos_embed": torch.zeros(1, 193, 512),
           "encoder.blocks.0.norm1.weight": torch.zeros(512)}
    with pytest.raises(CheckpointError, match="512 wide with 1 blocks, which is no SMPLer-X size"):
        detect_size(odd, "odd.pth")


def test_normalise_keys_strips_prefix_once():
    state, naming, ignored = normalise_keys({"module.backbone.pos_embed": 1, "encoder.task_tokens": 2, "module.smplx_layer.f": 3})
    assert state == {"encoder.pos_embed": 1, "encoder.task_tokens": 2} and naming == "legacy" and ignored == ["smplx_layer.f"]


def test_unreadable_files(tmp_path):
    bad = tmp_path / "truncated.pth.tar"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        load_checkpoint(str(bad))
    with pytest.raises(FileNotFoundError, match="not found"):
        load_checkpoint(str(tmp_path / "absent.pth.tar"))
    weird = tmp_path / "weird.pth.tar"
    torch.save({"network": [1, 2, 3]}, weird)
    with pytest.raises(CheckpointError, match="holds no state dict"):
        load_checkpoint(str(weird))


def test_check_command(s32_file, tmp_path, capsys):
    from muc_ros.cli.main import main

    assert main(["smplerx-check", s32_file, "--size", "s32"]) == 0
    out = capsys.readouterr().out
    assert "SMPLer-X s32 from" in out and "32,008,024 parameters (expected 32,008,024)" in out
    assert main(["smplerx-check", s32_file, "--size", "l32"]) == 2
    assert "is SMPLer-X s32, but size l32 was asked for" in capsys.readouterr().err
    assert main(["smplerx-check", str(tmp_path / "nothing.pth.tar")]) == 2


def test_half_precision_files_load_as_float32(s32_model, tmp_path):
    state = {"module." + k: (v.half() if v.is_floating_point() else v) for k, v in s32_model.state_dict().items()}
    path = tmp_path / "half.pth.tar"
    torch.save({"network": state}, path)
    model, _ = load_checkpoint(str(path))
    assert {p.dtype for p in model.parameters()} == {torch.float32}
    assert torch.allclose(model.encoder.pos_embed, s32_model.encoder.pos_embed, atol=1e-3)
