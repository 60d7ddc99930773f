"""The face fit of the landmark backend (face.py): jaw pose and expression from face-mesh points.

Synthetic observations are the body layer's own 51 face landmarks for a known jaw pose and
expression, turned, scaled and shifted like MediaPipe's image-normalised mesh, so the answer is
known; the fit runs through the same code path as on MediaPipe's output.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.encoder.landmarks.face import (
    FIRST_SMPLX_FACE_JOINT,
    MEDIAPIPE_OF_SMPLX_FACE,
    NUM_FACE_MESH,
    NUM_SMPLX_FACE,
    FaceFitter,
    FaceRig,
)
from muc_ros.geometry.rotations import axis_angle_to_matrix

torch.set_num_threads(1)
FACE = slice(FIRST_SMPLX_FACE_JOINT, FIRST_SMPLX_FACE_JOINT + NUM_SMPLX_FACE)


@pytest.fixture(scope="module")
def model():
    return load_body_model()


@pytest.fixture(scope="module")
def fitter(model):
    return FaceFitter(model)


def observed(model, jaw: torch.Tensor, expression: torch.Tensor, seed: int, noise_m: float = 0.0):
    """(B, 51, 3) face points of the body at rest with this jaw / expression, randomly turned
    (head pose), scaled (~2000 px per metre) and shifted, as MediaPipe's mesh would give them;
    and (B, 3, 3) the rotation from the body model frame to those axes."""
    rng = np.random.default_rng(seed)
    points = model(jaw_pose=jaw, expression=expression).joints[:, FACE]
    points = points + torch.as_tensor(rng.normal(0.0, noise_m, points.shape), dtype=torch.float32)
    turn = axis_angle_to_matrix(torch.as_tensor(rng.normal(0.0, 0.4, (len(jaw), 3)), dtype=torch.float32))
    rotation = torch.diag(torch.tensor([1.0, -1.0, -1.0])) @ turn  # model frame (y up) -> camera axes (y down)
    return 2000.0 * points @ rotation.transpose(1, 2) + torch.tensor([300.0, 200.0, 0.0]), rotation


def test_mediapipe_table_is_51_distinct_mesh_points():
    assert MEDIAPIPE_OF_SMPLX_FACE.shape == (NUM_SMPLX_FACE,)
    assert len(set(MEDIAPIPE_OF_SMPLX_FACE.tolist())) == NUM_SMPLX_FACE
    assert MEDIAPIPE_OF_SMPLX_FACE.min() >= 0 and MEDIAPIPE_OF_SMPLX_FACE.max() < NUM_FACE_MESH


def test_rig_reproduces_the_body_models_face_landmarks(model):
    rng = np.random.default_rng(0)
    jaw = torch.as_tensor(rng.uniform(-0.1, 0.5, (6, 3)) * [1.0, 0.2, 0.2], dtype=torch.float32)
    expression = torch.as_tensor(rng.normal(0.0, 1.0, (6, model.num_expression)), dtype=torch.float32)
    points, _ = FaceRig(model).points(axis_angle_to_matrix(jaw), expression)
    truth = model(jaw_pose=jaw, expression=expression).joints[:, FACE]
    assert float((points - truth).norm(dim=-1).max()) < 1e-5


def test_jaw_opening_is_recovered(model, fitter):
    """Jaw only, random head pose and image scale. Measured: mean |error| 0.010 rad (max 0.020) with
    perfect points, 0.014 rad (max 0.032) with 1 mm noise; what remains is the prior and the
    embedded model's "jaw drop" blendshape, which moves the lips like the jaw."""
    jaw = torch.zeros(16, 3)
    jaw[:, 0] = torch.linspace(0.0, 0.45, 16)
    zero = torch.zeros(16, model.num_expression)
    for noise_m, bound in ((0.0, 0.03), (0.001, 0.04)):
        fit = fitter.fit(observed(model, jaw, zero, seed=1, noise_m=noise_m)[0])
        err = (fit.jaw_pose[:, 0] - jaw[:, 0]).abs()
        print(f"jaw opening, {1e3 * noise_m:.0f} mm noise: mean |error| {float(err.mean()):.3f} rad, "
              f"max {float(err.max()):.3f}")
        assert float(err.mean()) < bound
        assert np.corrcoef(fit.jaw_pose[:, 0].numpy(), jaw[:, 0].numpy())[0, 1] > 0.95
        assert float(fit.jaw_pose[:, 1:].abs().max()) < 0.1  # no sideways jaw invented


def test_expression_and_head_rotation_are_recovered(model, fitter):
    """Measured |error| per coefficient with perfect points: 0.20-0.33, cheek puff (5, no fitted
    landmark on the cheeks) 0.54, against 0.66 mean |true value|: the prior (4 mm landmark noise)
    shrinks what 1 mm-per-unit blendshapes show."""
    rng = np.random.default_rng(2)
    jaw = torch.zeros(24, 3)
    jaw[:, 0] = torch.as_tensor(rng.uniform(0.0, 0.4, 24), dtype=torch.float32)
    expression = torch.as_tensor(np.clip(rng.normal(0.0, 0.8, (24, model.num_expression)), -2, 2), dtype=torch.float32)
    obs, rotation = observed(model, jaw, expression, seed=3)
    fit = fitter.fit(obs)
    err = (fit.expression - expression).abs().mean(0).numpy()
    print("expression |error| per coefficient (perfect points): " + " ".join(f"{e:.2f}" for e in err))
    assert float(np.mean(err)) < 0.5 * float(expression.abs().mean())  # better than guessing neutral by half
    assert float(fit.residual_m.max()) < 0.002
    # the fitted head rotation maps the model frame onto the observation's axes
    cos = ((fit.head_rotation.transpose(1, 2) @ rotation).diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2
    angle = torch.acos(cos.clamp(-1.0, 1.0))
    assert float(angle.max()) < 0.05


def test_face_fit_is_deterministic_and_warm_starts(model, fitter):
    jaw = torch.tensor([[0.3, 0.0, 0.0]])
    obs, _ = observed(model, jaw, torch.zeros(1, model.num_expression), seed=4)
    a, b = fitter.fit(obs), fitter.fit(obs)
    assert torch.equal(a.jaw_pose, b.jaw_pose) and torch.equal(a.expression, b.expression)
    warm = fitter.fit(obs, init=(a.jaw_rotation, a.expression))
    assert float((warm.jaw_pose - a.jaw_pose).abs().max()) < 0.01
