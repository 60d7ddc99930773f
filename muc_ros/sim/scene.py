"""Synthetic scenes: a body in the world (z up), its parameters in every camera's frame, sequences.

SMPL-X rotates the body about its rest pelvis J0 (which depends on betas), so moving parameters
from the world into a camera's optical frame (R_cw, t_cw) gives
    global_orient_c = R_cw R_w,   transl_c = R_cw (J0 + transl_w) + t_cw - J0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Sequence

import numpy as np

from muc_ros.body.body_io import run_body
from muc_ros.geometry.cameras import Camera
from muc_ros.geometry.rotations import axis_angle_to_matrix_np, matrix_to_axis_angle_np
from muc_ros.geometry.types import BodyGroundTruth, SmplxParams
from muc_ros.sim.poses import MotionSequence
from muc_ros.sim.rig import sample_rig

PELVIS_HEIGHT_M = 0.95
WORLD_FRAME = "world"
# SMPL-X's model frame is y up, z forward: a +90 degree turn about x stands it up in a z-up world.
_STAND_UP = np.array([np.pi / 2.0, 0.0, 0.0])


def rest_pelvis(body_model, betas: np.ndarray) -> np.ndarray:
    """(3,) rest-pose pelvis J0 of a body with these betas (model frame, metres)."""
    out = run_body(body_model, [SmplxParams(betas=np.asarray(betas, np.float32))])
    return out.skinned_joints[0, 0].double().numpy()


def params_in_cameras(world: SmplxParams, pelvis_rest: np.ndarray, cameras: Sequence[Camera]) -> List[SmplxParams]:
    """The same body expressed in each camera's optical frame (one batched rotation conversion)."""
    cws = np.stack([c.camera_T_world for c in cameras])  # (C, 4, 4)
    orients = matrix_to_axis_angle_np(cws[:, :3, :3] @ axis_angle_to_matrix_np(world.global_orient)).astype(np.float32)
    out = []
    for cw, orient in zip(cws, orients):
        p = world.copy()
        p.global_orient = orient
        p.transl = (cw[:3, :3] @ (pelvis_rest + world.transl) + cw[:3, 3] - pelvis_rest).astype(np.float32)
        out.append(p)
    return out


def world_params(pose: Dict[str, np.ndarray], pelvis_rest: np.ndarray) -> SmplxParams:
    """World-frame parameters from a MotionSequence.at() / PoseSample-like dict (yaw, xy on the floor)."""
    yaw = float(pose.get("yaw", 0.0))
    root = axis_angle_to_matrix_np(np.array([0.0, 0.0, yaw])) @ axis_angle_to_matrix_np(_STAND_UP)
    xy = np.asarray(pose.get("xy", np.zeros(2)), np.float64)
    pelvis = np.array([xy[0], xy[1], PELVIS_HEIGHT_M])
    return SmplxParams(
        global_orient=matrix_to_axis_angle_np(root).astype(np.float32),
        body_pose=pose["body_pose"], left_hand_pose=pose["left_hand_pose"], right_hand_pose=pose["right_hand_pose"],
        jaw_pose=pose["jaw_pose"], betas=pose["betas"], expression=pose["expression"],
        transl=(pelvis - pelvis_rest).astype(np.float32),
    )


def ground_truth(stamp_ns: int, world: SmplxParams, pelvis_rest: np.ndarray, cameras: Sequence[Camera]) -> BodyGroundTruth:
    """BodyGroundTruth of one frame: world params, params in every camera, camera poses."""
    return BodyGroundTruth(
        stamp_ns=int(stamp_ns),
        frame_id=WORLD_FRAME,
        world_params=world,
        camera_ids=[c.camera_id for c in cameras],
        camera_params=params_in_cameras(world, pelvis_rest, cameras),
        camera_poses=np.stack([c.world_T_camera for c in cameras]),
    )


@dataclass
class SimSequence:
    """A person moving in front of a fixed rig: `cameras` and one BodyGroundTruth per frame."""

    cameras: List[Camera]
    frames: List[BodyGroundTruth]
    fps: float
    seed: int


def make_sequence(body_model, num_cameras: int, seconds: float, fps: float, seed: int,
                  start_ns: int = 0) -> SimSequence:
    """A deterministic motion sequence seen by `num_cameras` random cameras.

    Frame k has stamp start_ns + round(k * 1e9 / fps). Same arguments -> same sequence.
    """
    if fps <= 0 or seconds <= 0:
        raise ValueError(f"make_sequence: fps and seconds must be > 0, got fps={fps}, seconds={seconds}")
    rng = np.random.default_rng([seed, 1])
    motion = MotionSequence(rng, seconds)
    pelvis_rest = rest_pelvis(body_model, motion.betas)
    num_frames = max(1, int(round(seconds * fps)))
    start = np.array([motion.start_xy[0], motion.start_xy[1], PELVIS_HEIGHT_M])
    cameras = sample_rig(rng, num_cameras, start)
    frames = [
        ground_truth(start_ns + int(round(k * 1e9 / fps)), world_params(motion.at(k / fps), pelvis_rest), pelvis_rest, cameras)
        for k in range(num_frames)
    ]
    return SimSequence(cameras=cameras, frames=frames, fps=float(fps), seed=int(seed))
