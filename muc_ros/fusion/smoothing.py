"""Temporal smoothing of fused SMPL-X parameters with the One-Euro filter (Casiez et al., CHI 2012).

The One-Euro filter is a first-order low-pass whose cut-off rises with the signal's speed: still
poses are smoothed hard (little jitter), fast motion passes with little lag. Per step with time
step dt (s):  alpha(fc) = 1 / (1 + 1 / (2 pi fc dt));  speed = lowpass(dx/dt, alpha(d_cutoff));
fc = min_cutoff + beta * |speed|;  x = lowpass(x, alpha(fc)).

Rotations are filtered as unit quaternions (kept in the previous one's hemisphere, renormalised),
so there is no wrap-around at pi; translation, betas and expression as plain vectors. Each joint
(and each of transl, betas, expression) is one signal whose speed is the norm over its components.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np
import torch

from muc_ros.geometry.rotations import axis_angle_to_quaternion, quaternion_to_axis_angle
from muc_ros.geometry.types import POSE_FIELD_SIZES, SmplxParams

ROTATION_FIELDS = tuple(name for name in POSE_FIELD_SIZES if name != "transl")
VECTOR_FIELDS = ("transl", "betas", "expression")


@dataclass
class OneEuroConfig:
    """min_cutoff (Hz, > 0): cut-off at rest; beta (s/unit, >= 0): how fast the cut-off rises with speed;
    d_cutoff (Hz, > 0): cut-off of the speed estimate; reset_after_s (> 0): a gap longer than this
    restarts the filter (the camera set went silent, a bag jumped)."""

    min_cutoff: float = 1.0
    beta: float = 0.5
    d_cutoff: float = 1.0
    reset_after_s: float = 0.5

    def validated(self) -> "OneEuroConfig":
        for name in ("min_cutoff", "d_cutoff", "reset_after_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"One-Euro {name}: got {value}, expected a finite number > 0")
        if not (math.isfinite(self.beta) and self.beta >= 0):
            raise ValueError(f"One-Euro beta: got {self.beta}, expected a finite number >= 0")
        return self


def _alpha(cutoff_hz: np.ndarray, dt_s: float) -> np.ndarray:
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * cutoff_hz * dt_s))


class OneEuroFilter:
    """One-Euro filter over an (S, D) array: S signals of D components, each signal its own cut-off."""

    def __init__(self, config: OneEuroConfig):
        self.config = config.validated()
        self._x: Optional[np.ndarray] = None
        self._dx: Optional[np.ndarray] = None

    def reset(self) -> None:
        self._x = None
        self._dx = None

    def __call__(self, x: np.ndarray, dt_s: Optional[float]) -> np.ndarray:
        """Filter one sample x (S, D); dt_s is the time since the previous one (None: first sample)."""
        x = np.asarray(x, np.float64)
        if self._x is None or dt_s is None or self._x.shape != x.shape:
            self._x, self._dx = x.copy(), np.zeros_like(x)
            return x.copy()
        c = self.config
        dx = (x - self._x) / dt_s
        self._dx = self._dx + _alpha(np.asarray(c.d_cutoff), dt_s) * (dx - self._dx)
        speed = np.linalg.norm(self._dx, axis=-1, keepdims=True)
        self._x = self._x + _alpha(c.min_cutoff + c.beta * speed, dt_s) * (x - self._x)
        return self._x.copy()


class SmplxSmoother:
    """One-Euro smoothing of a stream of SmplxParams (one body, stamps in ns).

    Call with each fused result in stamp order; returns the smoothed parameters. A stamp that does
    not move forward, or a gap over reset_after_s, restarts the filter at that sample.
    """

    def __init__(self, config: OneEuroConfig):
        self.config = config.validated()
        self._filters: Dict[str, OneEuroFilter] = {
            name: OneEuroFilter(self.config) for name in ROTATION_FIELDS + VECTOR_FIELDS
        }
        self._last_stamp_ns: Optional[int] = None
        self._last_quat: Dict[str, np.ndarray] = {}

    def reset(self) -> None:
        for f in self._filters.values():
            f.reset()
        self._last_stamp_ns = None
        self._last_quat.clear()

    def __call__(self, params: SmplxParams, stamp_ns: int) -> SmplxParams:
        dt_s = None if self._last_stamp_ns is None else (stamp_ns - self._last_stamp_ns) * 1e-9
        if dt_s is not None and not 0 < dt_s <= self.config.reset_after_s:
            self.reset()
            dt_s = None
        self._last_stamp_ns = stamp_ns
        out = {}
        for name in ROTATION_FIELDS:
            aa = torch.from_numpy(np.asarray(getattr(params, name), np.float64).reshape(-1, 3))
            quat = axis_angle_to_quaternion(aa).numpy()
            previous = self._last_quat.get(name)
            if previous is not None and previous.shape == quat.shape:
                quat = np.where(np.sum(quat * previous, -1, keepdims=True) < 0, -quat, quat)
            smoothed = self._filters[name](quat, dt_s)
            smoothed /= np.linalg.norm(smoothed, axis=-1, keepdims=True)
            self._last_quat[name] = smoothed
            out[name] = quaternion_to_axis_angle(torch.from_numpy(smoothed)).numpy().reshape(-1).astype(np.float32)
        for name in VECTOR_FIELDS:
            value = np.asarray(getattr(params, name), np.float64).reshape(1, -1)
            out[name] = self._filters[name](value, dt_s).reshape(-1).astype(np.float32)
        return SmplxParams(**out)
