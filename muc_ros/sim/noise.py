"""The simulated encoder's noise model: how wrong one camera's estimate is, joint by joint.

The rule it keeps: no cue the fusion may see (tokens, camera estimate, confidence; tokens.py) is
computed from a quantity an error is drawn from (the noise levels, the failure draws, the sampled
noise). Causes come first and are drawn on their own: the view's geometry (observation.py), its
motion blur and its hidden difficulty (`draw_conditions`, a random stream of their own). The
cues observe the geometry and the blur, each with observation noise; the errors are drawn from the
causes on a third stream. So changing the failure rates or noise levels changes no cue.

Per view and fused joint (FUSED_JOINTS order) the error is built up as single-view estimators fail:

- precision: a per-axis std sigma that grows with self-occlusion o in [0, 1] (x (1 + occlusion_gain
  o)), small apparent size s (x (1 + size_gain max(0, ln(s_ref / s)))), hands seen from the back or
  hidden, a face seen from behind, motion blur (x (1 + blur_sigma_gain blur)) and a hidden difficulty
  no cue sees: log-normal per view (view_difficulty_sigma: clothing, light, an unusual pose for the
  encoder) and per joint (joint_difficulty_sigma), each with mean 1;
- depth ambiguity: the error rotation is drawn in the camera frame, depth_ambiguity times larger
  about the image axes (which move a joint along the camera ray) than about the optical axis (which
  moves it in the image); rms over the axes stays sigma;
- regression to the rest pose: occluded joints shrink toward it (shrink = 1 - occlusion_shrink o);
- truncation: a joint whose children are all outside the image (a leaf: itself) is not estimated
  but falls back to the prior, the rest pose, plus N(0, prior_sigma^2);
- gross failures, with probability (gross_prob + gross_blur_gain blur + gross_truncation_prob x
  truncated fraction) x view difficulty: blur raises the failure rate, never the reverse. A gross
  view has every sigma x gross_scale and, as such views do, a structured blunder: the body read as
  facing the other way (reflected in depth: root turned, all joints mirrored; turn_prob), or its
  left and right limbs swapped (swap_prob), and each limb flipped in depth with gross_limb_flip_prob;
- structured errors of ordinary views: each limb flipped in depth with limb_flip_rate, left/right
  swapped with swap_back_rate x max(0, -cos(face, camera)) (seen from behind);
- a shared part: all views of a moment carry the same pose-dependent bias (shared.py): single-view
  encoders share their priors and ambiguities, so no weighting across views removes it.

`ViewNoise` keeps the truth of the draws for the oracle baseline (pose_sigma: the rms error level
of each joint including its structured part, filled in by views.py) and for analysis (failure bits).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from muc_ros.body.skeleton import JOINT_NAMES, LEFT_HAND_JOINTS, PARENTS, RIGHT_HAND_JOINTS
from muc_ros.fusion.data import FUSED_JOINTS, NUM_FUSED_JOINTS
from muc_ros.sim.observation import BODY_JOINTS, ViewGeometry

_J = {name: i for i, name in enumerate(JOINT_NAMES)}
_EXTREMITIES = {"left_wrist", "right_wrist", "left_ankle", "right_ankle", "left_foot", "right_foot"}
_SPINE = {"spine1", "spine2", "spine3"}
MAX_SIGMA = 1.2
# Limbs that can be flipped in depth: (joint whose rotation moves the bone, the bone's far end).
LIMBS = (("left_hip", "left_knee"), ("right_hip", "right_knee"),
         ("left_shoulder", "left_elbow"), ("right_shoulder", "right_elbow"))

FAILURE_GROSS = 1
FAILURE_SWAP = 2       # left/right limbs swapped
FAILURE_TURNED = 4     # body read as facing the other way (reflected in depth)
FAILURE_LIMB_FLIP = 8  # at least one limb flipped in depth
FAILURE_TRUNCATED = 16  # at least one joint fell back to the prior

_BODY = np.array(FUSED_JOINTS[:21])
_BODY_SCALE = np.array([1.3 if JOINT_NAMES[j] in _EXTREMITIES else 0.8 if JOINT_NAMES[j] in _SPINE else 1.0
                        for j in _BODY])
# (52, 55): fused joint k -> its children; leaves (no child among the 55) stand for themselves
_OBSERVED_BY = np.zeros((NUM_FUSED_JOINTS, len(JOINT_NAMES)), bool)
for _k, _j in enumerate(FUSED_JOINTS):
    _children = [c for c, p in enumerate(PARENTS) if p == _j]
    _OBSERVED_BY[_k, _children or [_j]] = True


@dataclass
class NoiseModel:
    """Parameters of the noise model (radians for rotations, pixels for sizes); see module docstring."""

    body_sigma: float = 0.045
    occlusion_gain: float = 3.5
    occlusion_shrink: float = 0.35
    body_size_ref_px: float = 450.0
    size_gain: float = 0.6
    hand_sigma: float = 0.10
    hand_size_ref_px: float = 70.0
    hand_size_gain: float = 0.8
    hand_occlusion_gain: float = 3.0
    back_of_hand_gain: float = 1.0
    jaw_sigma: float = 0.06
    expression_sigma: float = 0.25
    face_size_ref_px: float = 90.0
    face_size_gain: float = 0.8
    face_away_gain: float = 4.0
    betas_sigma: float = 0.2
    betas_order_gain: float = 0.08
    global_orient_sigma: float = 0.04
    depth_rel_sigma: float = 0.04
    lateral_sigma_m: float = 0.02
    depth_ambiguity: float = 2.0
    view_difficulty_sigma: float = 0.4
    joint_difficulty_sigma: float = 0.35
    blur_prob: float = 0.15
    blur_sigma_gain: float = 0.5
    prior_sigma: float = 0.05
    gross_prob: float = 0.02
    gross_blur_gain: float = 0.2
    gross_truncation_prob: float = 0.3
    gross_scale: float = 3.0
    gross_shape_scale: float = 3.0
    turn_prob: float = 0.25
    swap_prob: float = 0.35
    gross_limb_flip_prob: float = 0.3
    limb_flip_rate: float = 0.01
    swap_back_rate: float = 0.05
    shared_shrink: float = 0.1
    shared_body_sigma: float = 0.035
    shared_hand_sigma: float = 0.06
    shared_face_sigma: float = 0.04
    shared_shape_sigma: float = 0.1
    shared_expression_sigma: float = 0.1

    def shared_pose_sigma(self) -> np.ndarray:
        """(52,) per-axis scale of the bias shared by all views (FUSED_JOINTS order), radians."""
        return np.concatenate([np.full(21, self.shared_body_sigma), np.full(30, self.shared_hand_sigma),
                               [self.shared_face_sigma]])

    def axis_scales(self) -> np.ndarray:
        """(3,) std multipliers about the camera's x, y (in-image axes) and z (optical axis); rms 1."""
        a = self.depth_ambiguity
        z = np.sqrt(3.0 / (2.0 * a * a + 1.0))
        return np.array([a * z, a * z, z])

    @classmethod
    def exact(cls, **failures) -> "NoiseModel":
        """No random error, no bias, no hidden difficulty, no failure: an encoder that reads the truth
        (apart from truncated joints, which still fall back to the prior). Keyword arguments set
        failure rates on top (for tests of one failure at a time)."""
        zero = {f.name: 0.0 for f in fields(cls)
                if f.name.endswith(("_sigma", "_sigma_m", "_prob", "_rate", "_shrink")) or f.name == "gross_blur_gain"}
        return cls(**{**zero, **failures})

    @classmethod
    def from_dict(cls, values: dict) -> "NoiseModel":
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"noise model: unknown keys {sorted(unknown)} (allowed: {sorted(known)})")
        return cls(**values)


@dataclass
class ViewConditions:
    """Causes of one view's errors that are not its geometry: blur in [0, 1] (visible in the image,
    the cues observe it), difficulty (hidden, mean 1) of the view and of each of its 52 joints."""

    blur: float
    difficulty: float
    joint_difficulty: np.ndarray


def log_normal(rng: np.random.Generator, sigma: float, size=None):
    """Log-normal factors with mean 1 and log-std sigma (a float, or an array of `size`)."""
    return np.exp(rng.normal(0.0, 1.0, size) * sigma - 0.5 * sigma * sigma)


def draw_conditions(model: NoiseModel, rng: np.random.Generator) -> ViewConditions:
    """Blur and hidden difficulty of one view (a fixed number of draws from `rng`)."""
    blurred, strong, light = rng.random(3)
    blur = 0.4 + 0.6 * strong if blurred < model.blur_prob else 0.25 * light
    return ViewConditions(blur=float(blur), difficulty=float(log_normal(rng, model.view_difficulty_sigma)),
                          joint_difficulty=log_normal(rng, model.joint_difficulty_sigma, NUM_FUSED_JOINTS))


@dataclass
class ViewNoise:
    """The error draws of one view (truth known only to the simulator).

    random_sigma (52,) per-axis std of the random rotation error, radians (FUSED_JOINTS order; the
    prior's for fallback joints); pose_sigma (52,) rms per-axis error level including the view's
    structured errors (set by views.py; the oracle's weights); shrink (52,) in (0, 1]; fallback
    (52,) bool: joints replaced by the prior; limb_flips (4,) bool, LIMBS order; swapped, turned;
    global_orient_sigma (rad); depth_rel_sigma; betas_sigma (NB,); expression_sigma (NE,); gross;
    blur; difficulty; failure: FAILURE_* bits.
    """

    random_sigma: np.ndarray
    pose_sigma: np.ndarray
    shrink: np.ndarray
    fallback: np.ndarray
    limb_flips: np.ndarray
    swapped: bool
    turned: bool
    global_orient_sigma: float
    depth_rel_sigma: float
    betas_sigma: np.ndarray
    expression_sigma: np.ndarray
    gross: bool
    blur: float
    difficulty: float

    @property
    def failure(self) -> int:
        return (FAILURE_GROSS * self.gross | FAILURE_SWAP * self.swapped | FAILURE_TURNED * self.turned
                | FAILURE_LIMB_FLIP * bool(self.limb_flips.any()) | FAILURE_TRUNCATED * bool(self.fallback.any()))


def _size_factor(size_px, ref_px: float, gain: float):
    return 1.0 + gain * np.maximum(0.0, np.log(ref_px / np.maximum(size_px, 1.0)))


def fallback_joints(in_image: np.ndarray) -> np.ndarray:
    """(52,) bool: fused joints whose children are all outside the image (leaves: the joint itself)."""
    return ~(_OBSERVED_BY & in_image[None]).any(1)


def _precision(geom: ViewGeometry, model: NoiseModel) -> tuple:
    """(sigma (52,), shrink (52,), body size factor) of a clean view from its geometry alone."""
    occ = geom.occlusion
    body_size = _size_factor(geom.body_size_px, model.body_size_ref_px, model.size_gain)
    sigma = np.empty(NUM_FUSED_JOINTS)
    shrink = np.ones(NUM_FUSED_JOINTS)
    sigma[:21] = model.body_sigma * _BODY_SCALE * body_size * (1.0 + model.occlusion_gain * occ[_BODY])
    shrink[:21] = 1.0 - model.occlusion_shrink * occ[_BODY]
    for side, ids in ((0, LEFT_HAND_JOINTS), (1, RIGHT_HAND_JOINTS)):
        wrist = _J["left_wrist"] if side == 0 else _J["right_wrist"]
        hand_occ = 0.5 * occ[ids] + 0.5 * occ[[wrist] + ids].mean()
        start = 21 + 15 * side
        sigma[start:start + 15] = model.hand_sigma * (
            _size_factor(geom.hand_size_px[side], model.hand_size_ref_px, model.hand_size_gain)
            * (1.0 + model.back_of_hand_gain * max(0.0, -geom.palm_facing[side]))
            * (1.0 + model.hand_occlusion_gain * hand_occ))
        shrink[start:start + 15] = 1.0 - model.occlusion_shrink * hand_occ
    face = (_size_factor(geom.face_size_px, model.face_size_ref_px, model.face_size_gain)
            * (1.0 + model.face_away_gain * 0.5 * (1.0 - geom.face_facing))
            * (1.0 + model.occlusion_gain * occ[_J["head"]]))
    sigma[-1] = model.jaw_sigma * face
    return sigma, shrink, body_size, face


def draw_view_noise(geom: ViewGeometry, conditions: ViewConditions, model: NoiseModel, rng: np.random.Generator,
                    num_betas: int = 10, num_expression: int = 10) -> ViewNoise:
    """The error levels and failure draws of one view from its causes (a fixed number of draws
    from `rng`, whatever the outcome, so the rates change no later draw)."""
    u_gross, u_kind, u_back = rng.random(3)
    u_limb_gross, u_limb = rng.random(len(LIMBS)), rng.random(len(LIMBS))
    difficulty = conditions.difficulty
    truncated = 1.0 - float(geom.in_image[BODY_JOINTS].mean())
    p_gross = (model.gross_prob + model.gross_blur_gain * conditions.blur + model.gross_truncation_prob * truncated)
    gross = bool(u_gross < p_gross * difficulty)
    turned = gross and u_kind < model.turn_prob
    swapped = (gross and model.turn_prob <= u_kind < model.turn_prob + model.swap_prob) or (
        not turned and u_back < model.swap_back_rate * max(0.0, -geom.face_facing))
    limb_flips = (u_limb < model.limb_flip_rate) | (gross & (u_limb_gross < model.gross_limb_flip_prob))

    sigma, shrink, body_size, face = _precision(geom, model)
    blur_factor = 1.0 + model.blur_sigma_gain * conditions.blur
    gross_scale = model.gross_scale if gross else 1.0
    sigma = np.minimum(sigma * difficulty * conditions.joint_difficulty * blur_factor * gross_scale, MAX_SIGMA)
    fallback = fallback_joints(geom.in_image)
    sigma = np.where(fallback, model.prior_sigma, sigma)
    shrink = np.where(fallback, 1.0, shrink)

    mean_occ = float(geom.occlusion[:22].mean())
    shape_scale = (model.gross_shape_scale if gross else 1.0) * difficulty * blur_factor
    betas_sigma = (model.betas_sigma * (1.0 + model.betas_order_gain * np.arange(num_betas)) * body_size
                   * (1.0 + mean_occ) * (1.0 + 2.0 * truncated) * shape_scale)
    expression_sigma = np.full(num_expression, model.expression_sigma * face * shape_scale)
    return ViewNoise(
        random_sigma=sigma,
        pose_sigma=sigma.copy(),
        shrink=shrink,
        fallback=fallback,
        limb_flips=np.asarray(limb_flips, bool),
        swapped=bool(swapped),
        turned=bool(turned),
        global_orient_sigma=float(min(model.global_orient_sigma * body_size * difficulty * gross_scale, MAX_SIGMA)),
        depth_rel_sigma=float(model.depth_rel_sigma * body_size),  # the camera estimate: no hidden cause in it
        betas_sigma=betas_sigma,
        expression_sigma=expression_sigma,
        gross=gross,
        blur=conditions.blur,
        difficulty=difficulty,
    )
