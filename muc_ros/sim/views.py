"""One camera's simulated single-view estimate (what a SMPLer-X-like encoder would publish).

Parameters are the true ones in that camera's frame, corrupted by the noise model (noise.py) and
the bias all views share (shared.py); the camera estimate is the body's estimated translation in
the encoder's virtual crop camera around the detected box (geometry.cameras.virtual_camera).

Each view draws from three random streams of its own, keyed by (seed, stamp, camera id): its
conditions (blur, hidden difficulty), its cues (tokens.py: what the encoder sees) and its errors.
The cues never read an error draw or a noise level, and every stream makes a fixed number of draws,
so changing any noise level or failure rate changes the estimates and no token, confidence or
camera estimate.

The estimate of a view's pose, per fused joint (rotation matrices; the truth R(theta)):
    R_shared = R(s theta) R(b)           the shared estimate: shrink s and bias b (shared.py)
    R_view   = R(shrink s theta) R(b)    occlusion pulls toward the rest pose
             -> limbs flipped in depth (the bone reflected through the plane at its joint's depth)
             -> mirrored (the body read facing the other way) or left/right limbs swapped
             -> the rest pose where the joint's children are all outside the image
    R_est    = R_view R(G^T e)           e ~ N(0, diag(sigma^2 axis_scales^2)) in the camera frame,
                                         G the joint's true orientation in it (depth-ambiguous)
ViewNoise.pose_sigma is set to sqrt(sigma^2 + angle(R_view, R_shared)^2 / 3): the rms per-axis
error of the view's joint relative to what all views share (the oracle's inverse-variance weights).
"""

from __future__ import annotations

import dataclasses
import zlib
from functools import lru_cache
from typing import List, Sequence, Tuple

import numpy as np
import torch

from muc_ros import __version__
from muc_ros.body.skeleton import JOINT_NAMES, PARENTS, kinematic_levels
from muc_ros.fusion.data import FUSED_JOINTS, fused_pose_of
from muc_ros.fusion.symmetry import mirror_pose
from muc_ros.geometry.cameras import Camera, virtual_camera
from muc_ros.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, rotation_angle, swing
from muc_ros.geometry.types import SmplxParams, ViewEstimate
from muc_ros.sim.noise import LIMBS, NoiseModel, ViewNoise, draw_conditions, draw_view_noise
from muc_ros.sim.observation import ViewGeometry, observe
from muc_ros.sim.scene import params_in_cameras
from muc_ros.sim.shared import SharedBias, SharedPrior
from muc_ros.sim.tokens import TokenCode, joint_confidence, observe_cues

ENCODER_NAME = "simulated"
ENCODER_VERSION = f"sim-noise-2/{__version__}"
_J = {name: i for i, name in enumerate(JOINT_NAMES)}
_LEVELS = kinematic_levels(PARENTS)
_CAMERA_MIRROR = torch.diag(torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64))  # reflect depth
_BODY_MIRROR = torch.diag(torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64))  # the body's left <-> right


def view_rng(seed: int, stamp_ns: int, camera_id: str, stream: int = 0) -> np.random.Generator:
    """A random stream of one (seed, stamp, camera) view: 0 for other view models, 1 conditions,
    2 cues, 3 errors."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(stamp_ns) & 0xFFFFFFFFFFFF,
                                  zlib.crc32(camera_id.encode()), int(stream)])


@lru_cache(maxsize=4)
def _shared_prior(num_betas: int, num_expression: int) -> SharedPrior:
    return SharedPrior(num_betas, num_expression)


def _t(a) -> torch.Tensor:
    return torch.as_tensor(np.asarray(a, np.float64))


def _global_rotations(truths: List[SmplxParams]) -> torch.Tensor:
    """(C, 55, 3, 3) every joint's true orientation in each camera's frame (forward kinematics)."""
    local = np.stack([np.concatenate([t.global_orient, t.body_pose, t.jaw_pose, t.leye_pose, t.reye_pose,
                                      t.left_hand_pose, t.right_hand_pose]).reshape(55, 3) for t in truths])
    rot = axis_angle_to_matrix(_t(local))
    out = rot.clone()
    parents = torch.tensor(PARENTS)
    for level in _LEVELS[1:]:
        idx = torch.tensor(level)
        out[:, idx] = out[:, parents[idx]] @ rot[:, idx]
    return out


def _depth_flip(geom: ViewGeometry, joint: int, child: int) -> torch.Tensor:
    """(3, 3) camera-frame rotation about `joint` taking its bone to `child` to the bone's reflection in depth."""
    bone = _t(geom.joints_camera[child] - geom.joints_camera[joint])
    return swing(bone, bone * _t([1.0, 1.0, -1.0]))


def _draw_errors(noise: ViewNoise, model: NoiseModel, rng: np.random.Generator, num_betas: int,
                 num_expression: int) -> dict:
    """One view's random draws (fixed count and order): pose e in the camera frame (52, 3), root,
    relative depth, lateral offset (m), betas, expression."""
    scales = np.where(noise.fallback[:, None], 1.0, model.axis_scales()[None])
    return {
        "pose": rng.normal(0.0, 1.0, (52, 3)) * noise.random_sigma[:, None] * scales,
        "root": rng.normal(0.0, 1.0, 3) * noise.global_orient_sigma,
        "depth": rng.normal(0.0, 1.0) * noise.depth_rel_sigma,
        "lateral": rng.normal(0.0, 1.0, 3) * model.lateral_sigma_m,
        "betas": rng.normal(0.0, 1.0, num_betas) * noise.betas_sigma,
        "expression": rng.normal(0.0, 1.0, num_expression) * noise.expression_sigma,
    }


def _pose_estimates(theta: np.ndarray, shared: SharedBias, geoms: List[ViewGeometry], noises: List[ViewNoise],
                    errors: List[dict], rotations: torch.Tensor) -> Tuple[np.ndarray, np.ndarray]:
    """(C, 52, 3) estimated fused poses (axis-angle, float32) and (C, 52) the views' rms error levels
    (module docstring); rotations (C, 55, 3, 3) the true joint orientations in each camera."""
    theta_t, bias = _t(theta), axis_angle_to_matrix(_t(shared.pose))
    shrink = _t(np.stack([n.shrink for n in noises]))  # (C, 52)
    common = axis_angle_to_matrix(shared.pose_scale * theta_t) @ bias  # (52, 3, 3)
    view = axis_angle_to_matrix(shared.pose_scale * shrink[..., None] * theta_t) @ bias  # (C, 52, 3, 3)
    fused_rot = rotations[:, FUSED_JOINTS]  # (C, 52, 3, 3)
    for c, (geom, noise) in enumerate(zip(geoms, noises)):
        for (name, child), flipped in zip(LIMBS, noise.limb_flips):
            if flipped:
                j = _J[name]
                k = FUSED_JOINTS.index(j)
                g = rotations[c, j]
                view[c, k] = view[c, k] @ (g.T @ _depth_flip(geom, j, _J[child]) @ g)
        if noise.turned or noise.swapped:
            view[c] = axis_angle_to_matrix(mirror_pose(matrix_to_axis_angle(view[c]), limbs_only=not noise.turned))
        view[c, torch.as_tensor(noise.fallback)] = torch.eye(3, dtype=torch.float64)
    structured = rotation_angle(view, common[None].expand_as(view)).numpy()  # (C, 52) rad
    e_cam = _t(np.stack([e["pose"] for e in errors]))  # (C, 52, 3) camera frame
    e_local = (fused_rot.transpose(-1, -2) @ e_cam[..., None])[..., 0]
    estimate = matrix_to_axis_angle(view @ axis_angle_to_matrix(e_local)).numpy().astype(np.float32)
    sigma = np.stack([n.random_sigma for n in noises])
    return estimate, np.sqrt(sigma ** 2 + structured ** 2 / 3.0)


def _root_estimates(truths: List[SmplxParams], noises: List[ViewNoise], errors: List[dict]) -> np.ndarray:
    """(C, 3) estimated root orientations: turned views reflected in depth, then R(root) R(e)."""
    root = axis_angle_to_matrix(_t(np.stack([t.global_orient for t in truths])))
    turned = torch.tensor([n.turned for n in noises])
    root = torch.where(turned[:, None, None], _CAMERA_MIRROR @ root @ _BODY_MIRROR, root)
    noisy = root @ axis_angle_to_matrix(_t(np.stack([e["root"] for e in errors])))
    return matrix_to_axis_angle(noisy).numpy().astype(np.float32)


def simulate_views(world: SmplxParams, joints_world: np.ndarray, pelvis_rest: np.ndarray, cameras: Sequence[Camera],
                   stamp_ns: int, seed: int, noise_model: NoiseModel, token_code: TokenCode
                   ) -> List[Tuple[ViewEstimate, ViewNoise]]:
    """Every camera's estimate of the body `world` (skinned joints `joints_world` (55, 3) in the world).

    Returns one (ViewEstimate, ViewNoise) per camera, in camera order.
    """
    nb, ne = len(world.betas), len(world.expression)
    theta = fused_pose_of(world).astype(np.float64)
    shared = _shared_prior(nb, ne).bias(theta, world.betas, world.expression, noise_model)
    geoms = observe(np.asarray(joints_world, np.float64), list(cameras))
    truths = params_in_cameras(world, pelvis_rest, [g.camera for g in geoms])
    noises, errors, cues = [], [], []
    for geom in geoms:
        cid = geom.camera.camera_id
        conditions = draw_conditions(noise_model, view_rng(seed, stamp_ns, cid, 1))
        cue_rng = view_rng(seed, stamp_ns, cid, 2)
        seen = observe_cues(geom, conditions.blur, cue_rng)
        cues.append((seen, token_code.encode(seen, cue_rng)))
        error_rng = view_rng(seed, stamp_ns, cid, 3)
        noises.append(draw_view_noise(geom, conditions, noise_model, error_rng, nb, ne))
        errors.append(_draw_errors(noises[-1], noise_model, error_rng, nb, ne))
    poses, levels = _pose_estimates(theta, shared, geoms, noises, errors, _global_rotations(truths))
    roots = _root_estimates(truths, noises, errors)
    out = []
    for c, (geom, truth, noise, err, (seen, (task, hand))) in enumerate(zip(geoms, truths, noises, errors, cues)):
        cam = geom.camera
        pelvis = (pelvis_rest + truth.transl.astype(np.float64)) * (1.0 + err["depth"]) + err["lateral"]
        p = poses[c]
        params = SmplxParams(
            global_orient=roots[c], body_pose=p[:21].reshape(63), left_hand_pose=p[21:36].reshape(45),
            right_hand_pose=p[36:51].reshape(45), jaw_pose=p[51], leye_pose=truth.leye_pose.copy(),
            reye_pose=truth.reye_pose.copy(),
            betas=(truth.betas + shared.betas + err["betas"]).astype(np.float32),
            expression=(truth.expression + shared.expression + err["expression"]).astype(np.float32),
            transl=(pelvis - pelvis_rest).astype(np.float32),
        )
        view = ViewEstimate(
            stamp_ns=int(stamp_ns),
            camera_id=cam.camera_id,
            frame_id=f"{cam.camera_id}_optical_frame",
            params=params,
            camera_estimate=virtual_camera(pelvis, geom.body_box, cam),
            task_tokens=task,
            hand_tokens=hand,
            body_box=geom.body_box,
            left_hand_box=geom.hand_boxes[0],
            right_hand_box=geom.hand_boxes[1],
            face_box=geom.face_box,
            image_width=cam.width,
            image_height=cam.height,
            encoder_name=ENCODER_NAME,
            encoder_version=ENCODER_VERSION,
            joint_confidence=joint_confidence(seen),
        )
        out.append((view, dataclasses.replace(noise, pose_sigma=levels[c])))
    return out
