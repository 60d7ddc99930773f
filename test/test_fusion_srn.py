"""SRN: a real convex combination of the views' betas / expression, sized for real time."""

import torch

from muc_ros.fusion.srn import SurfaceReweighting

TASK = (31, 32)


def _inputs(b=2, v=4, s=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, v, 6, s, s, generator=g), torch.randn(b, v, *TASK, generator=g),
            torch.rand(b, v, 3, generator=g) * torch.tensor([0.2, 0.2, 40.0]) + torch.tensor([0.0, 0.0, 5.0]),
            torch.randn(b, v, 10, generator=g), torch.randn(b, v, 10, generator=g))


def test_parameter_count_is_real_time_sized():
    n = sum(p.numel() for p in SurfaceReweighting(TASK).parameters())
    assert 0.5e6 < n < 5e6


def test_fused_values_are_convex_combinations_that_follow_the_inputs():
    torch.manual_seed(0)
    srn = SurfaceReweighting(TASK).eval()
    maps, task, cam, betas, expr = _inputs()
    mask = torch.ones(2, 4, dtype=torch.bool)
    with torch.no_grad():
        out = srn(maps, task, cam, betas, expr, mask)
        for fused, views, w in ((out.betas, betas, out.betas_weights), (out.expression, expr, out.expression_weights)):
            assert torch.all(fused <= views.max(1).values + 1e-6) and torch.all(fused >= views.min(1).values - 1e-6)
            assert torch.allclose(w.sum(1), torch.ones(2, 10), atol=1e-6)
            assert float((w - 0.25).abs().max()) > 1e-3  # never the constant 1/V of the reference code
        # the weights follow the maps and the camera, so the fused value does too
        cam2 = cam.clone()
        cam2[:, 0, 2] *= 3.0
        maps2 = maps.clone()
        maps2[:, 1] = -maps2[:, 1]
        assert not torch.allclose(srn(maps, task, cam2, betas, expr, mask).betas, out.betas)
        assert not torch.allclose(srn(maps2, task, cam, betas, expr, mask).betas, out.betas)


def test_masked_views_get_no_weight_and_one_view_is_exact():
    torch.manual_seed(1)
    srn = SurfaceReweighting(TASK).eval()
    maps, task, cam, betas, expr = _inputs()
    mask = torch.tensor([[True, False, True, True], [False, False, True, False]])
    with torch.no_grad():
        out = srn(maps, task, cam, betas, expr, mask)
        assert torch.all(out.betas_weights[~mask] == 0) and torch.all(out.expression_weights[~mask] == 0)
        assert torch.equal(out.betas[1], betas[1, 2]) and torch.equal(out.expression[1], expr[1, 2])
        betas2 = betas.clone()
        betas2[0, 1] += 100.0
        assert torch.allclose(srn(maps, task, cam, betas2, expr, mask).betas, out.betas)


def test_gradients_reach_the_weights():
    torch.manual_seed(2)
    srn = SurfaceReweighting(TASK)
    maps, task, cam, betas, expr = _inputs()
    out = srn(maps, task, cam, betas, expr, torch.ones(2, 4, dtype=torch.bool))
    (out.betas.sum() + out.expression.sum()).backward()
    assert srn.mlp_betas[0].weight.grad.abs().sum() > 0
    assert srn.unet.enc1[0].weight.grad.abs().sum() > 0
    assert srn.cond_camera.weight.grad.abs().sum() > 0
