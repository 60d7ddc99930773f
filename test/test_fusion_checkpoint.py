"""Fusion checkpoints load without running code, and every bad one is refused naming the file and the
reason: by load_model, by `muc-ros replay` and `muc-ros eval` (exit 2), by the fusion node at start."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from muc_ros.cli.main import main
from muc_ros.fusion.consensus import NUM_CUES
from muc_ros.fusion.model import (CHECKPOINT_FORMAT, ENCODER_CHECKPOINTS, CheckpointError, ModelConfig, MucFusion,
                                  load_model, read_checkpoint, save_checkpoint)


class _Payload:
    """Unpickling this creates the file at `path`: what a malicious checkpoint would do."""

    def __init__(self, path: str):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "fusion.pt"
    save_checkpoint(str(path), MucFusion(ModelConfig()), {"note": "test", "sizes": (1, 2)}, "done", 3, {"loss": 1})
    return path


def test_the_format_is_plain_values_and_tensors(small):
    blob = torch.load(small, weights_only=True)
    assert blob["format"] == CHECKPOINT_FORMAT == "muc_ros.fusion/2"
    assert blob["model_config"]["task_tokens"] == [31, 32] and blob["epoch"] == 3 and blob["metrics"] == {"loss": 1.0}
    model, _ = load_model(str(small))
    assert model.config == ModelConfig()
    with pytest.raises(TypeError, match=r"checkpoint\['train_config'\]\['path'\]: a PosixPath"):
        save_checkpoint(str(small.parent / "bad.pt"), model, {"path": Path("x")}, "done", 0)
    assert not (small.parent / "bad.pt").exists()


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_a_malicious_pickle_is_refused_without_running(tmp_path):
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "model_config": _Payload(str(marker)), "state_dict": {}}, evil)
    with pytest.raises(CheckpointError, match=r"evil.pt: refused, it holds Python objects"):
        load_model(str(evil))
    plain = tmp_path / "evil.pkl"
    plain.write_bytes(pickle.dumps(_Payload(str(marker))))
    with pytest.raises(CheckpointError, match="evil.pkl"):
        load_model(str(plain))
    assert not marker.exists()


def _variant(small: Path, tmp_path: Path, name: str, change) -> str:
    blob = torch.load(small, weights_only=True)
    changed = change(blob)
    blob = changed if isinstance(changed, dict) else blob  # a change in place returns what it popped, or None
    torch.save(blob, tmp_path / name)
    return str(tmp_path / name)


@pytest.mark.parametrize("name, change, words", [
    ("no_key.pt", lambda b: b["state_dict"].pop("jrn.body_embed"), "weights do not fit its model_config: .*jrn.body_embed"),
    ("garbage_config.pt", lambda b: b.update(model_config={"task_tokens": "lots"}), r"model_config\['task_tokens'\]"),
    ("not_a_dict.pt", lambda b: b.update(model_config=[1, 2]), "model_config is a list"),
    ("tag_only.pt", lambda b: {"format": CHECKPOINT_FORMAT}, "no model_config and no state_dict"),
    ("bad_sizes.pt", lambda b: b["model_config"].update(task_tokens=[3, 32]), "JRN: needs at least"),
    ("wrong_shape.pt", lambda b: b["state_dict"].update({"jrn.body_embed": torch.zeros(2, 2)}), "size mismatch"),
    ("other_format.pt", lambda b: b.update(format="something/else"), "not a muc_ros fusion checkpoint"),
    ("bad_flag.pt", lambda b: b["model_config"].update(consensus=1), r"model_config\['consensus'\]: got 1, expected true"),
    ("negative.pt", lambda b: b["model_config"].update(robust_iterations=-1), "a non-negative integer"),
])
def test_bad_checkpoints_are_refused_naming_file_and_reason(small, tmp_path, name, change, words):
    path = _variant(small, tmp_path, name, change)
    with pytest.raises(CheckpointError, match=f"{name}.*{words}"):
        load_model(path)


def test_a_checkpoint_from_before_the_consensus_loads_without_it(small, tmp_path):
    def older(blob):
        for key in ("consensus", "robust_iterations"):
            blob["model_config"].pop(key)
        blob["state_dict"].pop("jrn.log_residual_scale")
        for name in ("mlp_body", "mlp_hand"):  # first layers without the consensus cues' inputs
            weight = f"jrn.{name}.0.weight"
            blob["state_dict"][weight] = blob["state_dict"][weight][:, :-NUM_CUES]
    model, _ = load_model(_variant(small, tmp_path, "older.pt", older))
    assert model.config.consensus is False and model.config.robust_iterations == 0


def test_files_that_are_no_checkpoint_are_refused(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    (tmp_path / "dir.pt").mkdir()
    for name, words in [("junk.pt", "cannot be read as a torch file"), ("dir.pt", "not found .a directory"),
                        ("missing.pt", "not found")]:
        with pytest.raises(CheckpointError, match=f"{name}: {words}"):
            read_checkpoint(str(tmp_path / name))


def test_the_landmarks_checkpoint_is_refused_for_simulated_views():
    with pytest.raises(CheckpointError, match=r"fusion_landmarks.pt was trained on task_tokens \(31, 16\)"):
        load_model(ENCODER_CHECKPOINTS["landmarks"], {"task_tokens": (31, 32), "hand_tokens": (2, 32)}, "simulated")


def test_commands_exit_2_naming_the_checkpoint(small, tmp_path, capsys):
    bad = _variant(small, tmp_path, "no_key.pt", lambda b: b["state_dict"].pop("jrn.body_embed"))
    assert main(["eval", "--checkpoint", bad, "--samples", "2", "--out", str(tmp_path / "e"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "no_key.pt" in err and "jrn.body_embed" in err and "Traceback" not in err
    assert not (tmp_path / "e").exists()


def test_replay_exits_2_naming_the_checkpoint(small, tmp_path, capsys):
    from muc_ros.sim.sim_bag import write_sim_bag

    bag = tmp_path / "views.mcap"
    write_sim_bag(str(bag), num_cameras=2, seconds=0.2, fps=10.0, seed=1, images=False)
    garbage = _variant(small, tmp_path, "garbage_config.pt", lambda b: b.update(model_config={"task_tokens": "x"}))
    assert main(["replay", str(bag), "--out", str(tmp_path / "o.mcap"), "-p", f"fusion_checkpoint:={garbage}",
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "garbage_config.pt" in err and "model_config['task_tokens']" in err and "Traceback" not in err
    assert not (tmp_path / "o.mcap").exists()


@pytest.mark.graph
def test_the_fusion_node_refuses_a_checkpoint_for_other_tokens_at_start(ros_domain_env):
    landmarks = ENCODER_CHECKPOINTS["landmarks"]
    proc = subprocess.run([sys.executable, "-m", "muc_ros.ros.fusion_node", "--ros-args", "-p",
                           f"fusion_checkpoint:={landmarks}"], capture_output=True, text=True, timeout=120,
                          env=ros_domain_env)
    assert proc.returncode == 2, proc.stderr
    assert os.path.basename(landmarks) in proc.stderr and "(31, 16)" in proc.stderr
    assert "Traceback" not in proc.stderr
