"""The fusion checkpoint shipped for the landmark backend's token space (muc_ros/data/fusion_landmarks.pt)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.encoder.landmarks.tokens import token_shapes
from muc_ros.fusion.model import CheckpointError, default_checkpoint, load_model
from muc_ros.fusion.pipeline import FusionPipeline
from muc_ros.sim.dataset import generate_samples
from muc_ros.sim.landmark_views import LandmarkViewModel

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model():
    return load_body_model()


def test_the_landmarks_encoder_gets_its_own_shipped_checkpoint():
    path = default_checkpoint("landmarks")
    assert os.path.basename(path) == "fusion_landmarks.pt" and os.path.isfile(path)
    assert os.path.getsize(path) <= 20 * 1024 * 1024
    fusion, blob = load_model(path, token_shapes(), "landmarks")
    assert fusion.token_shapes == {k: tuple(v) for k, v in token_shapes().items()}
    assert blob["train_config"]["data"]["view_model"] == "landmarks"
    with pytest.raises(CheckpointError, match="landmarks"):
        load_model(path, {"task_tokens": (31, 32), "hand_tokens": (2, 32)}, "landmarks")


def test_landmark_views_fuse_with_the_default_checkpoint(model):
    pipe = FusionPipeline.create(body_model=model, encoder_name="landmarks", encoder_token_shapes=token_shapes())
    assert pipe.checkpoint_path == default_checkpoint("landmarks")
    sample = next(iter(generate_samples(model, 1, 3, seed=9, view_model=LandmarkViewModel(model))))
    out = pipe.fuse(sample.views, sample.views[0].camera_id, sample.ground_truth.stamp_ns)
    weights = out.body.joint_weights
    assert weights.shape == (len(sample.views), 52)
    assert np.allclose(weights.sum(0), 1.0, atol=1e-5)
    assert not out.masked
    assert not out.body.params.betas.any()  # every landmark view has neutral betas: their mix is neutral too
