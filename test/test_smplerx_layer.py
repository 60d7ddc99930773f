"""SMPLer-X's SMPL-X layer on the project's body model: mesh, 137 projected joints, flat-hand poses."""

from __future__ import annotations

import pytest
import torch

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.model import SmplerXOutput
from muc_ros.encoder.smplerx.smplx_layer import SMPLERX_JOINT_IDX, load_smplerx_layer, run_smplx_layer


@pytest.fixture(scope="module")
def layer():
    return load_smplerx_layer()  # the embedded default body model


def fake_output(b: int, seed: int) -> SmplerXOutput:
    g = torch.Generator().manual_seed(seed)

    def r(*shape, scale=0.3):
        return torch.randn(*shape, generator=g) * scale

    return SmplerXOutput(
        root_pose=r(b, 3), body_pose=r(b, 63), lhand_pose=r(b, 45), rhand_pose=r(b, 45), jaw_pose=r(b, 3),
        betas=r(b, 10), expression=r(b, 10), cam_trans=torch.tensor([[0.1, -0.2, 30.0]] * b),
        joint_img=torch.zeros(b, 65, 3), lhand_box=torch.zeros(b, 4), rhand_box=torch.zeros(b, 4),
        face_box=torch.zeros(b, 4), task_tokens=torch.zeros(b, 31, 8), hand_tokens=torch.zeros(b, 40, 512),
    )


def test_joint_set_is_137_of_144():
    assert len(SMPLERX_JOINT_IDX) == 137 and max(SMPLERX_JOINT_IDX) == 143


def test_layer_outputs_and_projection(layer):
    out = fake_output(2, 0)
    res = run_smplx_layer(out, layer)
    assert res.mesh_cam.shape == (2, layer.num_vertices, 3)
    assert res.joint_proj.shape == (2, 137, 2) and res.full_pose.shape == (2, 55, 3)
    body = layer(global_orient=out.root_pose, body_pose=out.body_pose, left_hand_pose=out.lhand_pose,
                 right_hand_pose=out.rhand_pose, jaw_pose=out.jaw_pose, betas=out.betas, expression=out.expression)
    torch.testing.assert_close(res.mesh_cam, body.vertices + out.cam_trans[:, None])
    torch.testing.assert_close(res.pelvis, body.skinned_joints[:, 0])
    # pelvis (SMPLer-X joint 0) projected by the virtual camera, in output_hm cells
    p = body.joints[:, 0] + out.cam_trans
    u = (p[:, 0] / (p[:, 2] + 1e-4) * C.FOCAL[0] + C.PRINCPT[0]) * 12 / 192
    v = (p[:, 1] / (p[:, 2] + 1e-4) * C.FOCAL[1] + C.PRINCPT[1]) * 16 / 256
    torch.testing.assert_close(res.joint_proj[:, 0], torch.stack((u, v), 1))


def test_hand_poses_come_out_relative_to_the_flat_hand(layer):
    out = fake_output(1, 1)
    res = run_smplx_layer(out, layer)
    zero = fake_output(1, 1)
    zero.lhand_pose = torch.zeros(1, 45)
    zero.rhand_pose = torch.zeros(1, 45)
    mean = run_smplx_layer(zero, layer).full_pose[:, 25:55].reshape(1, 90)
    assert mean.abs().max() > 0.05  # the mean hand is not flat: flat_hand_mean=False is in effect
    torch.testing.assert_close(res.full_pose[:, 25:55].reshape(1, 90), torch.cat((out.lhand_pose, out.rhand_pose), 1) + mean)
