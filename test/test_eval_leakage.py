"""The leakage probe: the simulator's cues do not predict its errors beyond the documented ceiling,
and the probe does catch a simulator whose tokens carry the noise level."""

import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.eval.leakage import LEAKAGE_CEILING, leakage_probe, probe_rows
from muc_ros.fusion.data import tensors_from_samples
from muc_ros.fusion.jrn import FIRST_BODY_TOKEN, JAW_TOKEN
from muc_ros.sim.dataset import generate_samples
from muc_ros.sim.tokens import token_shapes


@pytest.fixture(scope="module")
def data():
    body = load_body_model()
    return tensors_from_samples(generate_samples(body, 40, 4, seed=31), body, 4, token_shapes()).data


def test_the_simulator_does_not_leak_its_errors_into_the_cues(data):
    result = leakage_probe(data)
    assert result.rows > 3000
    assert result.r2 < LEAKAGE_CEILING, f"tokens predict the per-joint log error with R^2 {result.r2:.2f}"
    # the target is predictable where the noise level is known: the probe has something to find
    assert result.oracle_r2 > LEAKAGE_CEILING + 0.1


def test_a_leaking_simulator_fails_the_probe(data):
    leaky = dict(data)  # each joint's token carries its noise level, as the old simulator's occlusion cue did
    task, hand = data["task_tokens"].clone(), data["hand_tokens"].clone()
    noisy = torch.log(data["sigma_pose"]) + 0.15 * torch.randn(data["sigma_pose"].shape,
                                                              generator=torch.Generator().manual_seed(0))
    task[:, :, FIRST_BODY_TOKEN:FIRST_BODY_TOKEN + 21, 0] = noisy[..., :21]
    task[:, :, JAW_TOKEN, 0] = noisy[..., 51]
    hand[:, :, :, 0] = torch.stack([noisy[..., 21:36].mean(-1), noisy[..., 36:51].mean(-1)], -1)
    leaky["task_tokens"], leaky["hand_tokens"] = task, hand
    assert leakage_probe(leaky).r2 > LEAKAGE_CEILING + 0.05


def test_probe_rows_are_one_per_valid_view_and_joint(data):
    subset = {k: v[:3] for k, v in data.items()}
    subset["mask"] = subset["mask"].clone()
    subset["mask"][0, 3] = False
    x, y, joint, sample = probe_rows(subset)
    assert len(x) == len(y) == len(joint) == len(sample) == (3 * 4 - 1) * 52
    assert bool(torch.isfinite(x).all() and torch.isfinite(y).all())
    with pytest.raises(ValueError, match="cannot be split"):
        leakage_probe(subset, train_fraction=0.1)
