"""Landmark-style view model: what the "landmarks" encoder would publish for a simulated view.

Instead of corrupting parameters (views.py), this corrupts what MediaPipe's pose landmarker outputs
and then runs the backend's own estimator (fit, tokens, message) on it, so a fusion network
trained on these views sees exactly the token space and the error structure of the real backend.

Per camera, from the true body (its 127 smplx joints, topology.SMPLX_JOINT_OF_LANDMARK):
- world landmarks: the true points in the camera axes, hip-centred, plus N(0, s^2) with
  s = world_sigma_m (1 + occlusion_gain o) and depth_gain x that along the optical axis
  (single-view depth is the weakest direction), o = the anchor joint's self-occlusion;
- image landmarks: the projection plus N(0, (image_sigma x body box size (1 + occlusion_gain o))^2);
- visibility: (1 - o) x (face landmarks) how frontal the face is, plus N(0, 0.1^2), clipped;
  presence: inside the image;
- gross failures (probability gross_prob per view): left and right limbs swapped, MediaPipe's most
  common blunder, which no visibility flags.
LandmarkNoise.clean() turns all of it off (a perfect detector), for tests of the fit itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

from muc_ros.encoder.landmarks.detector import PoseLandmarks, in_image
from muc_ros.encoder.landmarks.estimator import LandmarkEstimator, ViewInput
from muc_ros.encoder.landmarks.topology import (
    ANCHOR_JOINT_OF_LANDMARK, FACE_LANDMARKS, LANDMARK_NAMES, LEFT_HIP, RIGHT_HIP, SMPLX_JOINT_OF_LANDMARK,
)
from muc_ros.sim.cameras import Camera
from muc_ros.sim.observation import face_forward
from muc_ros.sim.occlusion import joint_occlusion
from muc_ros.types import ViewEstimate

_FACE = np.isin(np.arange(len(LANDMARK_NAMES)), FACE_LANDMARKS)
_MIRROR = np.array([LANDMARK_NAMES.index(n.replace("left", "#").replace("right", "left").replace("#", "right"))
                    for n in LANDMARK_NAMES])
_HEAD = 15


@dataclass
class LandmarkNoise:
    """Noise levels of the landmark view model (see module docstring)."""

    world_sigma_m: float = 0.03
    depth_gain: float = 2.0
    image_sigma: float = 0.012
    occlusion_gain: float = 2.0
    visibility_sigma: float = 0.1
    gross_prob: float = 0.04

    @classmethod
    def from_dict(cls, values: dict) -> "LandmarkNoise":
        """Overrides by field name; unknown names are an error naming the allowed ones."""
        known = set(cls.__dataclass_fields__)
        unknown = set(values or {}) - known
        if unknown:
            raise ValueError(f"landmark noise: unknown keys {sorted(unknown)} (allowed: {sorted(known)})")
        return cls(**{k: float(v) for k, v in (values or {}).items()})

    @classmethod
    def clean(cls) -> "LandmarkNoise":
        return cls(world_sigma_m=0.0, image_sigma=0.0, visibility_sigma=0.0, gross_prob=0.0)


def synthetic_landmarks(joints_world: np.ndarray, skinned_world: np.ndarray, cameras: Sequence[Camera],
                        noise: LandmarkNoise, rng: np.random.Generator) -> List[PoseLandmarks]:
    """One PoseLandmarks per camera for the body with smplx joints `joints_world` (127, 3) and
    skinned joints `skinned_world` (55, 3), world frame, metres."""
    occlusion = joint_occlusion(skinned_world, np.stack([c.center for c in cameras]))[:, ANCHOR_JOINT_OF_LANDMARK]
    forward = face_forward(skinned_world)
    points_world = joints_world[SMPLX_JOINT_OF_LANDMARK]
    out = []
    for cam, occ in zip(cameras, occlusion):
        pc = cam.to_camera(points_world)
        if rng.random() < noise.gross_prob:
            pc = pc[_MIRROR]
        hips = pc[[LEFT_HIP, RIGHT_HIP]].mean(0)
        grow = (1.0 + noise.occlusion_gain * occ)[:, None]
        spread = noise.world_sigma_m * grow * np.array([1.0, 1.0, noise.depth_gain])
        world = pc - hips + rng.normal(0.0, 1.0, pc.shape) * spread
        uv = cam.project(pc)
        size = float(np.max(uv.max(0) - uv.min(0)))
        uv = uv + rng.normal(0.0, 1.0, uv.shape) * noise.image_sigma * size * grow
        toward = cam.center - skinned_world[_HEAD]
        frontal = float(np.clip(forward @ toward / max(np.linalg.norm(toward), 1e-9) + 0.3, 0.0, 1.0))
        visibility = (1.0 - occ) * np.where(_FACE, frontal, 1.0) + rng.normal(0.0, noise.visibility_sigma, occ.shape)
        depth = max(float(hips[2]), 0.1)
        out.append(PoseLandmarks(
            image_xy=uv.astype(np.float32),
            image_z=((pc[:, 2] - hips[2]) * cam.fx / depth).astype(np.float32),
            world=world.astype(np.float32),
            visibility=np.clip(visibility, 0.0, 1.0).astype(np.float32),
            presence=in_image(uv, cam.width, cam.height),
            width=cam.width,
            height=cam.height,
        ))
    return out


class LandmarkViewModel:
    """Simulated views of the "landmarks" backend: synthetic landmarks -> the backend's estimator.

    body_model: the muc_ros.body model the estimator fits. The estimator runs without warm starts
    (samples are independent) and with each camera's true intrinsics (as a calibrated user would
    give); pass assume_intrinsics=True to let it assume a 60 degree field of view as for an
    uncalibrated camera.
    """

    def __init__(self, body_model, noise: Optional[LandmarkNoise] = None, assume_intrinsics: bool = False):
        self.noise = noise or LandmarkNoise()
        self.assume_intrinsics = assume_intrinsics
        self.estimator = LandmarkEstimator(body_model, warm_start=False)

    def simulate(self, joints_world: np.ndarray, skinned_world: np.ndarray, cameras: Sequence[Camera], stamp_ns: int,
                 rng: np.random.Generator) -> List[Optional[ViewEstimate]]:
        """One estimate per camera (None where too few landmarks fall in the image), camera order."""
        landmarks = synthetic_landmarks(joints_world, skinned_world, cameras, self.noise, rng)
        if not self.assume_intrinsics:
            self.estimator.intrinsics = {c.camera_id: c.intrinsics for c in cameras}
        views = [ViewInput(stamp_ns, c.camera_id, f"{c.camera_id}_optical_frame", lm)
                 for c, lm in zip(cameras, landmarks)]
        return self.estimator.estimate(views)
