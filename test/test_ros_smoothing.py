"""One-Euro smoothing of fused parameters (muc_ros.fusion.smoothing)."""

from __future__ import annotations

import numpy as np
import pytest

from muc_ros.fusion.smoothing import OneEuroConfig, OneEuroFilter, SmplxSmoother
from muc_ros.geometry.types import SmplxParams

DT_NS = 33_333_333


def run(signal, config, dt_s=DT_NS * 1e-9):
    f = OneEuroFilter(config)
    return np.array([f(np.array([[x]]), None if k == 0 else dt_s)[0, 0] for k, x in enumerate(signal)])


def test_constant_signal_passes_unchanged():
    out = run(np.full(30, 2.5), OneEuroConfig())
    np.testing.assert_allclose(out, 2.5)


def test_static_jitter_is_cut_and_fast_motion_lags_less_with_beta():
    rng = np.random.default_rng(0)
    noisy = rng.normal(0, 0.01, 300)
    out = run(noisy, OneEuroConfig(min_cutoff=1.0, beta=0.0))
    assert np.std(np.diff(out)) < 0.25 * np.std(np.diff(noisy))
    ramp = np.linspace(0, 10, 60)  # 5 m/s
    lag_no_beta = ramp[-1] - run(ramp, OneEuroConfig(beta=0.0))[-1]
    lag_beta = ramp[-1] - run(ramp, OneEuroConfig(beta=1.0))[-1]
    assert 0 <= lag_beta < 0.2 * lag_no_beta


def test_rotation_near_pi_does_not_flip():
    smoother = SmplxSmoother(OneEuroConfig(beta=0.0))
    rng = np.random.default_rng(1)
    axis = np.array([0.0, 0.0, 1.0])
    errors = []
    for k in range(60):
        angle = np.pi + rng.normal(0, 0.02)           # wraps: the axis-angle flips sign around pi
        aa = axis * angle if angle <= np.pi else -axis * (2 * np.pi - angle)
        out = smoother(SmplxParams(global_orient=aa.astype(np.float32)), k * DT_NS)
        q = out.global_orient
        errors.append(min(abs(np.linalg.norm(q) - np.pi), abs(np.linalg.norm(q) + np.pi - 2 * np.pi)))
        assert abs(abs(q[2]) - np.linalg.norm(q)) < 1e-4  # stays about the z axis
    assert max(errors) < 0.1


def test_gap_or_backwards_stamp_restarts_at_the_sample():
    smoother = SmplxSmoother(OneEuroConfig(beta=0.0))
    smoother(SmplxParams(transl=np.zeros(3, np.float32)), 0)
    moved = SmplxParams(transl=np.ones(3, np.float32))
    assert smoother(moved, DT_NS).transl[0] < 0.5
    np.testing.assert_allclose(smoother(moved, DT_NS + 2_000_000_000).transl, 1.0)
    far = SmplxParams(transl=np.full(3, 5.0, np.float32))
    np.testing.assert_allclose(smoother(far, 0).transl, 5.0)


def test_betas_length_change_restarts_that_field():
    smoother = SmplxSmoother(OneEuroConfig())
    smoother(SmplxParams(betas=np.zeros(10, np.float32)), 0)
    out = smoother(SmplxParams(betas=np.ones(16, np.float32)), DT_NS)
    np.testing.assert_allclose(out.betas, 1.0)


@pytest.mark.parametrize("field, value", [("min_cutoff", 0.0), ("beta", -1.0), ("d_cutoff", float("nan")),
                                          ("reset_after_s", 0.0)])
def test_invalid_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        OneEuroConfig(**{field: value}).validated()
