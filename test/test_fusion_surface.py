"""SurfaceMaps: the SRN's normal maps equal the body layer's UVNormalMapper output, faster."""

import torch

from muc_ros.body import load_body_model
from muc_ros.body.uv import UVNormalMapper
from muc_ros.fusion.surface import SurfaceMaps


def test_maps_equal_the_uv_mapper_and_carry_gradients():
    body = load_body_model()
    maps = SurfaceMaps(body, 32)
    g = torch.Generator().manual_seed(0)
    pose = torch.randn(2, 52, 3, generator=g) * 0.3
    betas = torch.randn(2, 10, generator=g).requires_grad_(True)
    expr = torch.randn(2, 10, generator=g)
    stack = maps(pose, betas, expr)
    assert stack.shape == (2, 6, 32, 32)
    verts = body(body_pose=pose[:, :21].flatten(1), left_hand_pose=pose[:, 21:36].flatten(1),
                 right_hand_pose=pose[:, 36:51].flatten(1), jaw_pose=pose[:, 51], betas=betas, expression=expr).vertices
    ref = UVNormalMapper.from_model(body, size=32, face_size=32)(verts)
    assert torch.allclose(stack[:, :3], ref.body, atol=1e-5) and torch.allclose(stack[:, 3:], ref.face, atol=1e-5)
    stack.sum().backward()
    assert betas.grad.abs().sum() > 0
    views = maps.views(pose, torch.stack([betas.detach(), -betas.detach()], 1), torch.stack([expr, expr], 1))
    assert views.shape == (2, 2, 6, 32, 32) and torch.allclose(views[:, 0], stack.detach(), atol=1e-4)
