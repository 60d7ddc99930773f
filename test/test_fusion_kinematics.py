"""forward_kinematics (joints only) reproduces the body layer's skinned joints."""

import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.train.kinematics import forward_kinematics


@pytest.fixture(scope="module")
def body():
    return load_body_model()


def test_matches_the_body_layer(body):
    g = torch.Generator().manual_seed(0)
    b = 4
    betas, expr = torch.randn(b, 10, generator=g), torch.randn(b, 10, generator=g)
    pose = torch.randn(b, 55, 3, generator=g) * 0.4
    transl = torch.randn(b, 3, generator=g)
    rest = body(betas=betas, expression=expr).skinned_joints
    out = body(global_orient=pose[:, 0], body_pose=pose[:, 1:22].flatten(1), jaw_pose=pose[:, 22],
               leye_pose=pose[:, 23], reye_pose=pose[:, 24], left_hand_pose=pose[:, 25:40].flatten(1),
               right_hand_pose=pose[:, 40:55].flatten(1), betas=betas, expression=expr, transl=transl)
    fk = forward_kinematics(rest, pose, transl)
    assert (fk - out.skinned_joints).abs().max() < 1e-5


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="expected"):
        forward_kinematics(torch.zeros(1, 55, 3), torch.zeros(1, 54, 3), torch.zeros(1, 3))
