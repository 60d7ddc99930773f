"""Training: the loop learns (loss goes down), checkpoints carry config + version, resume continues."""

import copy
import dataclasses

import pytest
import torch
import yaml

from muc_ros import __version__
from muc_ros.body import load_body_model
from muc_ros.fusion.model import load_model, read_checkpoint
from muc_ros.fusion.surface import SurfaceMaps
from muc_ros.train.config import load_train_config, parse_train_config
from muc_ros.train.loop import Trainer, random_view_subsets
from muc_ros.train.losses import joint2d_loss, smplx_loss


def _config(tmp_path, **stages):
    return parse_train_config({
        "seed": 3, "output": str(tmp_path / "run"), "threads": 1,
        "data": {"train_samples": 64, "val_samples": 8, "num_cameras": 3, "seed": 5, "cache": str(tmp_path / "cache")},
        "jrn": {"epochs": 3, "batch_size": 8, "lr": 3e-3, "loss_weights": {"jrn": 0.0}, **stages.get("jrn", {})},
        "srn": {"epochs": 2, "batch_size": 16, "lr": 1e-3, "samples": 32, **stages.get("srn", {})},
    })


def _losses(model, maps, data):
    """JRN and SRN training losses on the whole set with every view (fixed, no random subsets)."""
    with torch.no_grad():
        d = data.data
        jrn = model.jrn(d["task_tokens"], d["hand_tokens"], d["camera"], d["pose"], d["mask"])
        jrn_total = smplx_loss(jrn.pose, d["gt_pose"]) + joint2d_loss(jrn.pose, d)  # the shipped recipes' JRN loss
        srn = model.srn(maps.views(jrn.pose, d["betas"], d["expression"]), d["task_tokens"], d["camera"], d["betas"],
                        d["expression"], d["mask"])
        srn_total = smplx_loss(srn.betas, d["gt_betas"]) + smplx_loss(srn.expression, d["gt_expression"])
    return float(jrn_total), float(srn_total)


def test_training_lowers_the_losses_and_writes_checkpoints(tmp_path):
    body = load_body_model()
    trainer = Trainer(_config(tmp_path), body_model=body, progress=False)
    train, _ = trainer.datasets()
    maps = SurfaceMaps(body, trainer.config.model.srn_map_size)
    initial = copy.deepcopy(trainer.model)
    final = trainer.run()
    h = trainer.history
    jrn_before, _ = _losses(initial, maps, train)
    initial.jrn.load_state_dict(trainer.model.jrn.state_dict())  # the SRN stage starts from the trained JRN
    _, srn_before = _losses(initial, maps, train)
    jrn_after, srn_after = _losses(trainer.model, maps, train)
    assert jrn_after < 0.97 * jrn_before and srn_after < 0.97 * srn_before
    blob = read_checkpoint(final)
    assert blob["muc_ros_version"] == __version__ and blob["stage"] == "done"
    assert blob["train_config"]["data"]["train_samples"] == 64 and "optimizer" not in blob
    last = read_checkpoint(str(tmp_path / "run" / "last.pt"))
    assert last["stage"] == "srn" and last["epoch"] == 2 and "optimizer" in last
    model, _ = load_model(final, {"task_tokens": (31, 32), "hand_tokens": (2, 32)})
    assert not model.training
    # resume: one more SRN epoch continues from last.pt, the JRN stage is not repeated
    resumed = Trainer(_config(tmp_path, srn={"epochs": 3}), body_model=body, progress=False)
    resumed.run(resume=True)
    assert "srn_3" in resumed.history and resumed.history["jrn_1"] == h["jrn_1"]
    assert read_checkpoint(str(tmp_path / "run" / "last.pt"))["epoch"] == 3


def test_simulated_data_made_otherwise_is_never_taken_from_the_cache(tmp_path):
    body = load_body_model()
    small = {"train_samples": 4, "val_samples": 2}

    def trainer(**data):
        config = _config(tmp_path)
        config.data = dataclasses.replace(config.data, **small, **data)
        return Trainer(config, body_model=body, progress=False)

    first = trainer()
    first.datasets()
    cached = sorted(p.name for p in (tmp_path / "cache").iterdir())
    assert len(cached) == 2 and trainer()._data_key() == first._data_key()
    other = trainer(noise={"gross_prob": 0.5})
    assert other._data_key() != first._data_key()
    other.datasets()  # made anew beside the first files, which stay as they were
    now = {p.name for p in (tmp_path / "cache").iterdir()}
    assert len(now) == 4 and set(cached) <= now
    assert trainer(view_model="landmarks")._data_key() != first._data_key()


def test_random_view_subsets_keep_at_least_one_valid_view():
    g = torch.Generator().manual_seed(0)
    mask = torch.tensor([[True, True, True, False]] * 200)
    keep = random_view_subsets(mask, g)
    assert torch.all(keep <= mask) and torch.all(keep.sum(1) >= 1)
    assert set(keep.sum(1).tolist()) == {1, 2, 3}


def test_config_validation(tmp_path):
    assert parse_train_config({}).jrn.lr == 3e-5  # the paper's default
    with pytest.raises(ValueError, match="unknown keys.*'epoch'"):
        parse_train_config({"jrn": {"epoch": 3}})
    with pytest.raises(ValueError, match="unknown losses"):
        parse_train_config({"srn": {"loss_weights": {"l2": 1.0}}})
    with pytest.raises(ValueError, match="train_bags is empty"):
        parse_train_config({"data": {"source": "bags"}})
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({"data": {"noise": {"not_a_knob": 1}}}))
    with pytest.raises(ValueError, match="not_a_knob"):
        load_train_config(str(path))
    assert load_train_config("muc_ros/config/train_default.yaml").model.task_tokens == (31, 32)
    with pytest.raises(ValueError, match="rendered_sequences needs data.view_model 'landmarks'"):
        parse_train_config({"data": {"rendered_sequences": 2}})
    with pytest.raises(ValueError, match="rendered_"):
        parse_train_config({"data": {"view_model": "landmarks", "rendered_fps": 0}})
