"""The simulated encoder's noise model: how wrong one camera's estimate is, joint by joint.

Every rotation error is drawn per view and per joint as R_est = R(shrink * theta_true) R(eps),
eps ~ N(0, sigma^2 I_3) (sigma = per-axis standard deviation, radians). The sigmas grow with what
makes a real single-view encoder fail:

- self-occlusion o in [0, 1] (the ray from the camera to the joint passes through another body
  part, see occlusion.py): sigma x (1 + occlusion_gain * o); occluded joints also regress toward
  the rest pose (shrink = 1 - occlusion_shrink * o), a bias that averaging cannot remove;
- joints outside the image: sigma x out_of_view_gain;
- small apparent size s (pixels of the body box, hand box, face): sigma x (1 + size_gain *
  max(0, ln(s_ref / s))), so distance and short focal lengths both hurt;
- hands: the back of the hand toward the camera (palm facing < 0) x (1 + back_of_hand_gain * |cos|),
  the hand hidden behind the body x (1 + hand_occlusion_gain * o_hand);
- face (jaw, expression): seen from behind x (1 + face_away_gain * (1 - cos) / 2);
- shape (betas): grows with small size, mean body occlusion and truncation, more for higher
  components;
- a shared part: every view of one moment also carries the same pose-dependent bias
  R(b), b ~ N(0, shared_sigma^2 I) drawn from (seed, stamp) alone -- single-view encoders share
  their priors and their ambiguities, so no weighting across views can remove it (this keeps the
  gain of fusion realistic);
- gross failures: with probability gross_prob + gross_truncation_prob * truncation a view is
  grossly wrong (every sigma x gross_scale). Most such views (gross_visible_prob) come with
  visible evidence (motion blur) in the tokens; the rest are silent.

The tokens (tokens.py) see only noisy versions of the causes (occlusion cues, sizes, facing,
blur), never the sigmas. `ViewNoise` keeps the sigmas for the oracle baseline of the evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from muc_ros.body.skeleton import JOINT_NAMES, LEFT_HAND_JOINTS, RIGHT_HAND_JOINTS
from muc_ros.sim.observation import ViewGeometry

_J = {name: i for i, name in enumerate(JOINT_NAMES)}
# Fused joints in FusedBody.joint_weights order: 21 body, 15 left hand, 15 right hand, jaw.
FUSED_JOINTS = list(range(1, 22)) + LEFT_HAND_JOINTS + RIGHT_HAND_JOINTS + [_J["jaw"]]
NUM_FUSED_JOINTS = len(FUSED_JOINTS)  # 52
_EXTREMITIES = {"left_wrist", "right_wrist", "left_ankle", "right_ankle", "left_foot", "right_foot"}
_SPINE = {"spine1", "spine2", "spine3"}
MAX_SIGMA = 1.2


@dataclass
class NoiseModel:
    """Parameters of the noise model (radians for rotations, pixels for sizes); see module docstring."""

    body_sigma: float = 0.045
    occlusion_gain: float = 3.5
    occlusion_shrink: float = 0.35
    out_of_view_gain: float = 3.0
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
    gross_prob: float = 0.04
    gross_truncation_prob: float = 0.3
    gross_visible_prob: float = 0.75
    gross_scale: float = 5.0
    gross_shape_scale: float = 3.0
    shared_body_sigma: float = 0.035
    shared_hand_sigma: float = 0.06
    shared_face_sigma: float = 0.04
    shared_shape_sigma: float = 0.1
    shared_expression_sigma: float = 0.1

    def shared_pose_sigma(self) -> np.ndarray:
        """(52,) per-axis std of the bias shared by all views (FUSED_JOINTS order), radians."""
        return np.concatenate([np.full(21, self.shared_body_sigma), np.full(30, self.shared_hand_sigma),
                               [self.shared_face_sigma]])

    @classmethod
    def from_dict(cls, values: dict) -> "NoiseModel":
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"noise model: unknown keys {sorted(unknown)} (allowed: {sorted(known)})")
        return cls(**values)


@dataclass
class ViewNoise:
    """The noise levels drawn for one view (truth known only to the simulator).

    pose_sigma (52,) per-axis std, radians, in FUSED_JOINTS order; shrink (52,) in (0, 1];
    global_orient_sigma (rad); betas_sigma (NB,); expression_sigma (NE,); gross; blur (visible
    evidence of a gross failure, in [0, 1]).
    """

    pose_sigma: np.ndarray
    shrink: np.ndarray
    global_orient_sigma: float
    depth_rel_sigma: float
    betas_sigma: np.ndarray
    expression_sigma: np.ndarray
    gross: bool
    blur: float


def _size_factor(size_px, ref_px: float, gain: float):
    return 1.0 + gain * np.maximum(0.0, np.log(ref_px / np.maximum(size_px, 1.0)))


def draw_view_noise(geom: ViewGeometry, model: NoiseModel, rng: np.random.Generator,
                    num_betas: int = 10, num_expression: int = 10) -> ViewNoise:
    """Noise levels of one view from its geometry, plus the view's gross-failure draw."""
    occ = geom.occlusion
    out = ~geom.in_image
    gross = rng.random() < model.gross_prob + model.gross_truncation_prob * geom.truncation
    blur = float(rng.uniform(0.5, 1.0)) if gross and rng.random() < model.gross_visible_prob else float(rng.uniform(0.0, 0.3))
    gross_scale = model.gross_scale if gross else 1.0

    body_size = _size_factor(geom.body_size_px, model.body_size_ref_px, model.size_gain)
    sigma = np.empty(NUM_FUSED_JOINTS)
    shrink = np.ones(NUM_FUSED_JOINTS)
    for k, j in enumerate(FUSED_JOINTS[:21]):
        name = JOINT_NAMES[j]
        scale = 1.3 if name in _EXTREMITIES else 0.8 if name in _SPINE else 1.0
        sigma[k] = model.body_sigma * scale * body_size * (1.0 + model.occlusion_gain * occ[j])
        shrink[k] = 1.0 - model.occlusion_shrink * occ[j]
        if out[j]:
            sigma[k] *= model.out_of_view_gain
    for side, ids in ((0, LEFT_HAND_JOINTS), (1, RIGHT_HAND_JOINTS)):
        wrist = _J["left_wrist"] if side == 0 else _J["right_wrist"]
        hand_occ = 0.5 * occ[ids] + 0.5 * occ[[wrist] + ids].mean()
        factor = (_size_factor(geom.hand_size_px[side], model.hand_size_ref_px, model.hand_size_gain)
                  * (1.0 + model.back_of_hand_gain * max(0.0, -geom.palm_facing[side]))
                  * (1.0 + model.hand_occlusion_gain * hand_occ))
        factor = np.where(out[ids], factor * model.out_of_view_gain, factor)
        start = 21 + 15 * side
        sigma[start:start + 15] = model.hand_sigma * factor
        shrink[start:start + 15] = 1.0 - model.occlusion_shrink * hand_occ
    face = (_size_factor(geom.face_size_px, model.face_size_ref_px, model.face_size_gain)
            * (1.0 + model.face_away_gain * 0.5 * (1.0 - geom.face_facing))
            * (1.0 + model.occlusion_gain * occ[_J["head"]]))
    if out[_J["head"]]:
        face *= model.out_of_view_gain
    sigma[-1] = model.jaw_sigma * face
    sigma = np.minimum(sigma * gross_scale, MAX_SIGMA)

    mean_occ = float(occ[:22].mean())
    shape_scale = model.gross_shape_scale if gross else 1.0
    betas_sigma = (model.betas_sigma * (1.0 + model.betas_order_gain * np.arange(num_betas)) * body_size
                   * (1.0 + mean_occ) * (1.0 + 2.0 * geom.truncation) * shape_scale)
    expression_sigma = np.full(num_expression, model.expression_sigma * face * shape_scale)
    return ViewNoise(
        pose_sigma=sigma,
        shrink=shrink,
        global_orient_sigma=float(min(model.global_orient_sigma * body_size * gross_scale, MAX_SIGMA)),
        depth_rel_sigma=float(model.depth_rel_sigma * body_size * gross_scale),
        betas_sigma=betas_sigma,
        expression_sigma=expression_sigma,
        gross=bool(gross),
        blur=blur,
    )
