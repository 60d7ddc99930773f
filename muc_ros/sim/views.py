"""One camera's simulated single-view estimate (what a SMPLer-X-like encoder would publish).

Parameters are the true ones in that camera's frame, corrupted by the noise model (noise.py); the
camera estimate is the body's translation in the encoder's virtual crop camera
(geometry.cameras.virtual_camera). Draws are deterministic for a
(seed, stamp, camera id) triple.
"""

from __future__ import annotations

import zlib
from typing import List, Sequence, Tuple

import numpy as np
import torch

from muc_ros import __version__
from muc_ros.fusion.data import fused_pose_of
from muc_ros.geometry.cameras import Camera, virtual_camera
from muc_ros.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from muc_ros.geometry.types import SmplxParams, ViewEstimate
from muc_ros.sim.noise import NoiseModel, ViewNoise, draw_view_noise
from muc_ros.sim.observation import observe
from muc_ros.sim.scene import params_in_cameras
from muc_ros.sim.tokens import TokenCode

ENCODER_NAME = "simulated"
ENCODER_VERSION = f"sim-noise-1/{__version__}"


def view_rng(seed: int, stamp_ns: int, camera_id: str) -> np.random.Generator:
    """The random stream of one (seed, stamp, camera) view."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(stamp_ns) & 0xFFFFFFFFFFFF, zlib.crc32(camera_id.encode())])


def shared_rng(seed: int, stamp_ns: int) -> np.random.Generator:
    """The random stream shared by all views of one (seed, stamp) moment."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(stamp_ns) & 0xFFFFFFFFFFFF, 0x5EED])


def _perturb(aa: np.ndarray, shrink: np.ndarray, bias: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """(..., K, 3) rotations -> R(shrink * aa) R(bias) R(eps), batched; float32 axis-angle."""
    m = (axis_angle_to_matrix(torch.as_tensor(aa * shrink[..., None])) @ axis_angle_to_matrix(torch.as_tensor(bias))
         @ axis_angle_to_matrix(torch.as_tensor(eps)))
    return matrix_to_axis_angle(m).numpy().astype(np.float32)


def _draw_errors(noise: ViewNoise, rng: np.random.Generator, num_betas: int, num_expression: int) -> dict:
    """One view's error draws (in a fixed order, so a view depends only on its own stream)."""
    return {
        "pose": rng.normal(0.0, 1.0, (52, 3)) * noise.pose_sigma[:, None],
        "root": rng.normal(0.0, 1.0, (1, 3)) * noise.global_orient_sigma,
        "depth": rng.normal(0.0, noise.depth_rel_sigma),
        "lateral": rng.normal(0.0, 0.02, 3),
        "betas": rng.normal(0.0, 1.0, num_betas) * noise.betas_sigma,
        "expression": rng.normal(0.0, 1.0, num_expression) * noise.expression_sigma,
    }


def _estimates(truths: List[SmplxParams], pelvis_rest: np.ndarray, noises: List[ViewNoise], errors: List[dict],
               shared: dict) -> List[SmplxParams]:
    """Apply the drawn errors to every view's true parameters (rotations batched over views)."""
    pose = np.stack([fused_pose_of(t) for t in truths]).astype(np.float64)  # (C, 52, 3)
    shrink = np.stack([n.shrink for n in noises])
    noisy = _perturb(pose, shrink, np.repeat(shared["pose"][None], len(pose), 0), np.stack([e["pose"] for e in errors]))
    roots = np.stack([t.global_orient for t in truths]).astype(np.float64)[:, None]
    roots = _perturb(roots, np.ones(roots.shape[:2]), np.zeros_like(roots), np.stack([e["root"] for e in errors]))[:, 0]
    out = []
    for truth, err, p, root in zip(truths, errors, noisy, roots):
        pelvis = (pelvis_rest + truth.transl.astype(np.float64)) * (1.0 + err["depth"]) + err["lateral"]
        out.append(SmplxParams(
            global_orient=root, body_pose=p[:21].reshape(63), left_hand_pose=p[21:36].reshape(45),
            right_hand_pose=p[36:51].reshape(45), jaw_pose=p[51], leye_pose=truth.leye_pose.copy(),
            reye_pose=truth.reye_pose.copy(),
            betas=(truth.betas + shared["betas"] + err["betas"]).astype(np.float32),
            expression=(truth.expression + shared["expression"] + err["expression"]).astype(np.float32),
            transl=(pelvis - pelvis_rest).astype(np.float32),
        ))
    return out


def simulate_views(world: SmplxParams, joints_world: np.ndarray, pelvis_rest: np.ndarray, cameras: Sequence[Camera],
                   stamp_ns: int, seed: int, noise_model: NoiseModel, token_code: TokenCode
                   ) -> List[Tuple[ViewEstimate, ViewNoise]]:
    """Every camera's estimate of the body `world` (skinned joints `joints_world` (55, 3) in the world).

    Returns one (ViewEstimate, ViewNoise) per camera, in camera order.
    """
    srng = shared_rng(seed, stamp_ns)
    shared = {"pose": srng.normal(0.0, 1.0, (52, 3)) * noise_model.shared_pose_sigma()[:, None],
              "betas": srng.normal(0.0, noise_model.shared_shape_sigma, len(world.betas)),
              "expression": srng.normal(0.0, noise_model.shared_expression_sigma, len(world.expression))}
    geoms = observe(np.asarray(joints_world, np.float64), list(cameras))
    noises, errors, tokens = [], [], []
    for geom in geoms:
        rng = view_rng(seed, stamp_ns, geom.camera.camera_id)
        noises.append(draw_view_noise(geom, noise_model, rng, len(world.betas), len(world.expression)))
        errors.append(_draw_errors(noises[-1], rng, len(world.betas), len(world.expression)))
        tokens.append(token_code.encode(geom, noises[-1], rng))
    truths = params_in_cameras(world, pelvis_rest, [g.camera for g in geoms])
    out = []
    for geom, noise, params, (task, hand) in zip(geoms, noises, _estimates(truths, pelvis_rest, noises, errors, shared),
                                                 tokens):
        cam = geom.camera
        view = ViewEstimate(
            stamp_ns=int(stamp_ns),
            camera_id=cam.camera_id,
            frame_id=f"{cam.camera_id}_optical_frame",
            params=params,
            camera_estimate=virtual_camera(pelvis_rest + params.transl, geom.body_box, cam),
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
        )
        out.append((view, noise))
    return out
