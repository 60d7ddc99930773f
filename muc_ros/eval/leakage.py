"""Leakage probe: how much of a view's per-joint error its own fusion inputs predict.

A simulator leaks when the cues it gives the fusion network (tokens, camera estimate, confidence)
are computed from the quantities its errors are drawn from: then any network reads the answer off
its input, and a gain over robust baselines measures the leak, not the method. The probe fits a
small model to exactly what the JRN sees of one view and one joint,

    x = [the joint's own token (body token, jaw token, or its hand's token), the camera token,
         camera_features(camera estimate), the joint's published confidence, one-hot joint id]
    y = log max(geodesic error of the view's joint rotation against the truth, 1 mrad)

on part of the samples and scores it on the others (split by sample, so no view's cues are seen in
both). The model is a random-feature network (256 fixed ReLU features of the standardised inputs
plus the inputs themselves, ridge-regressed with the ridge picked on held-out training samples;
closed form, deterministic, about a second). A trained two-layer MLP (128 units, Adam, best epoch)
scores within 0.04 of it on both simulators below.

R^2 is measured *beyond the joint identity*: against per-joint mean log errors, since which joint
it is (hands err more than the spine) is no leak. oracle_r2 is the same score for the simulator's
own per-joint log sigma as the only input: what knowing the noise level exactly would give.

Ceiling (LEAKAGE_CEILING = 0.30). No input can reach R^2 = 1: the log of the norm of one 3-D
Gaussian draw has variance psi'(3/2)/4 = 0.23 whatever sigma is, so even the true sigma scores only
about 0.5. What cues may legitimately predict is the part of the error that the image causes: size
in pixels, occlusion, blur, truncation, facing. On sim-noise-2 the probe on those causes *exactly*
(noise-free geometry and blur, the best any image reader could do) scores 0.23; the tokens, which
see them through observation noise, score 0.09-0.19 (40 to 400 samples); the true sigma 0.50-0.54.
The rest is the hidden per-view and per-joint difficulty and the structured failures, which no cue
sees. The ceiling sits above the exact causes' 0.23 by a sampling margin for small test sets; the
simulator before sim-noise-2 (blur drawn from the gross flag, true occlusion +-0.15, true
out-of-image flags, full-skeleton size) scores 0.38-0.43 and fails it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

import torch

from muc_ros.fusion.jrn import CAMERA_TOKEN, FIRST_BODY_TOKEN, JAW_TOKEN, NUM_BODY, NUM_HAND, camera_features
from muc_ros.geometry.rotations import geodesic_angle

LEAKAGE_CEILING = 0.30
NUM_FEATURES = 256
RIDGES = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)  # per training row, on standardised features
MAX_SAMPLES = 400  # R^2 to about +-0.02; more only costs time
_MIN_ERROR = 1e-3  # rad: log errors below 1 mrad are not distinguished


@dataclass
class ProbeResult:
    """r2: held-out R^2 of the probe beyond the joint identity; oracle_r2: the same for the true log
    sigma (None without the simulator's noise levels); rows: (view, joint) pairs scored."""

    r2: float
    oracle_r2: float | None
    rows: int


def probe_rows(data: Dict[str, torch.Tensor]) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The probe's table from fusion.data tensors: (x (N, F), y (N,), joint (N,) long, sample (N,) long),
    one row per valid view and fused joint."""
    task, hand, mask = data["task_tokens"].float(), data["hand_tokens"].float(), data["mask"]
    b, v = mask.shape
    width = max(task.shape[-1], hand.shape[-1])

    def pad(t: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.pad(t, (0, width - t.shape[-1]))

    body_index = list(range(FIRST_BODY_TOKEN, FIRST_BODY_TOKEN + NUM_BODY))
    hand_index = [j // NUM_HAND for j in range(2 * NUM_HAND)] if hand.shape[2] == 2 else list(range(2 * NUM_HAND))
    own = torch.cat([pad(task[:, :, body_index]), pad(hand[:, :, hand_index]), pad(task[:, :, [JAW_TOKEN]])], 2)
    k = own.shape[2]  # 52, FusedBody order
    view = torch.cat([task[:, :, CAMERA_TOKEN], camera_features(data["camera"].float())], -1)
    conf = data["confidence"].float()[..., None] if "confidence" in data else torch.ones(b, v, k, 1)
    joint = torch.arange(k).expand(b, v, k)
    x = torch.cat([own, view[:, :, None].expand(-1, -1, k, -1), conf, torch.nn.functional.one_hot(joint, k).float()], -1)
    error = geodesic_angle(data["pose"].double(), data["gt_pose"].double()[:, None].expand_as(data["pose"]))
    y = torch.log(error.clamp_min(_MIN_ERROR)).float()
    sample = torch.arange(b)[:, None, None].expand(b, v, k)
    keep = mask[..., None].expand(b, v, k)
    return x[keep], y[keep], joint[keep], sample[keep]


def _r2_beyond_joint(pred: torch.Tensor, y: torch.Tensor, joint_mean: torch.Tensor) -> float:
    return float(1.0 - ((y - pred) ** 2).sum() / ((y - joint_mean) ** 2).sum().clamp_min(1e-12))


def _features(x: torch.Tensor, mu: torch.Tensor, sd: torch.Tensor, w: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    z = (x - mu) / sd
    return torch.cat([z, torch.relu(z @ w + bias), torch.ones(len(z), 1)], 1)


def _ridge(x_train: torch.Tensor, y_train: torch.Tensor, x_test: torch.Tensor, groups: torch.Tensor,
           seed: int) -> torch.Tensor:
    """Random-feature ridge regression: predictions for x_test. The ridge strength is picked from
    RIDGES on the last third of the training groups (samples), then refitted on all of them."""
    mu, sd = x_train.mean(0), x_train.std(0).clamp_min(1e-6)
    g = torch.Generator().manual_seed(seed)
    w = torch.randn(x_train.shape[1], NUM_FEATURES, generator=g) / x_train.shape[1] ** 0.5
    bias = torch.randn(NUM_FEATURES, generator=g)
    phi = _features(x_train, mu, sd, w, bias)

    def solver(rows: torch.Tensor):
        """coef(ridge) for the training rows `rows`, from one eigendecomposition of the gram matrix."""
        p, t = phi[rows], y_train[rows]
        vals, vecs = torch.linalg.eigh((p.T @ p).double())
        proj = vecs.T @ (p.T @ t).double()
        return lambda ridge: (vecs @ (proj / (vals + ridge * len(t)))).float()

    cut = groups.min() + (2 * (groups.max() - groups.min() + 1)) // 3
    fit, held = groups < cut, groups >= cut
    best = RIDGES[0]
    if fit.any() and held.any():
        coef_of = solver(fit)
        errors = [float(((phi[held] @ coef_of(r) - y_train[held]) ** 2).mean()) for r in RIDGES]
        best = RIDGES[min(range(len(RIDGES)), key=errors.__getitem__)]
    coef = solver(torch.ones(len(phi), dtype=torch.bool))(best)
    return _features(x_test, mu, sd, w, bias) @ coef


def leakage_probe(data: Dict[str, torch.Tensor], train_fraction: float = 0.6, seed: int = 0,
                  max_samples: int = MAX_SAMPLES) -> ProbeResult:
    """Fit the probe on the first `train_fraction` of the (first `max_samples`) samples, score it on
    the rest (module docstring)."""
    data = {k: v[:max_samples] for k, v in data.items()}
    x, y, joint, sample = probe_rows(data)
    n_samples = int(data["mask"].shape[0])
    cut = int(round(train_fraction * n_samples))
    if cut < 1 or cut >= n_samples:
        raise ValueError(f"leakage probe: {n_samples} samples cannot be split {train_fraction:.0%} / rest")
    train, test = sample < cut, sample >= cut
    k = int(joint.max()) + 1
    joint_mean = torch.zeros(k).index_add_(0, joint[train], y[train]) / torch.bincount(joint[train], minlength=k).clamp_min(1)
    base = joint_mean[joint[test]]
    pred = _ridge(x[train], y[train] - joint_mean[joint[train]], x[test], sample[train], seed) + base
    oracle = None
    if "sigma_pose" in data:
        log_sigma = torch.log(data["sigma_pose"].float().clamp_min(_MIN_ERROR))[data["mask"]].reshape(-1)
        fit = _ridge(log_sigma[train, None], y[train] - joint_mean[joint[train]], log_sigma[test, None], sample[train],
                     seed)
        oracle = _r2_beyond_joint(fit + base, y[test], base)
    return ProbeResult(r2=_r2_beyond_joint(pred, y[test], base), oracle_r2=oracle, rows=int(test.sum()))
