"""Landmark-style view model: what the "landmarks" encoder would publish for a simulated view.

Instead of corrupting parameters (views.py), this corrupts what MediaPipe Holistic outputs (pose,
hands, face mesh) and then runs the backend's own estimator (fits, tokens, message) on it, so a
fusion network trained on these views sees exactly the token space and the error structure of the
real backend.

Per camera, from the true body (its 127 smplx joints, topology.SMPLX_JOINT_OF_LANDMARK):
- world landmarks: the true points in the camera axes, hip-centred, plus N(0, s^2) with
  s = world_sigma_m (1 + occlusion_gain o) d and depth_gain x that along the optical axis
  (single-view depth is the weakest direction), o = the anchor joint's self-occlusion, d a hidden
  difficulty (log-normal, mean 1, per view x per landmark: view_difficulty_sigma,
  landmark_difficulty_sigma) that no visibility or other cue sees;
- image landmarks: the projection plus N(0, (image_sigma x body box size (1 + occlusion_gain o) d)^2);
- visibility: (1 - o) x (face landmarks) how frontal the face is, plus N(0, 0.1^2), clipped;
  presence: inside the image;
- gross failures (probability gross_prob per view): left and right limbs swapped, MediaPipe's most
  common blunder, which no visibility flags; Holistic then crops each hand around the wrong wrist,
  so the two hands' landmarks swap sides too;
- hands (21 landmarks from the true wrist, finger joints and fingertips, hands.py) and the face
  mesh (the 51 points at MEDIAPIPE_OF_SMPLX_FACE from the true SMPL-X face landmarks; the mesh's
  other 417 points stay zero, nothing reads them): x, y the projection, z the depth relative to
  the wrist / face centre in pixels on the scale of x, plus N(0, (sigma x part size)^2) with twice
  that in depth; before that, each true point moves by N(0, part_shape_sigma_m^2) per axis, once per
  call (so the same in every camera), since a person's hand and face proportions differ from the
  neutral body's (on a real portrait the face fit keeps ~5 mm RMS residual). A part is found with
  probability
      1 - part_miss x (1 - ramp(size in pixels) x (1 - wrist occlusion))      (hands)
      1 - part_miss x (1 - ramp(size in pixels) x frontal)                   (face)
  ramp rising from 0 at *_min_px to 1 at *_full_px, and never when its root (wrist, nose tip)
  projects outside the image or, for the face, when it looks away from the camera.
LandmarkNoise.clean() turns all of it off (a perfect detector that finds every hand and face in
view), for tests of the fits themselves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

from muc_ros.encoder.landmarks.detector import PoseLandmarks, in_image
from muc_ros.encoder.landmarks.estimator import LandmarkEstimator, ViewInput
from muc_ros.encoder.landmarks.face import (
    FIRST_SMPLX_FACE_JOINT,
    MEDIAPIPE_OF_SMPLX_FACE,
    NUM_FACE_MESH,
    NUM_SMPLX_FACE,
)
from muc_ros.encoder.landmarks.hands import HAND_SIDES, smplx_points_of_hand
from muc_ros.encoder.landmarks.topology import (
    ANCHOR_JOINT_OF_LANDMARK,
    FACE_LANDMARKS,
    LANDMARK_NAMES,
    LEFT_HIP,
    RIGHT_HIP,
    SMPLX_JOINT_OF_LANDMARK,
)
from muc_ros.geometry.cameras import Camera
from muc_ros.geometry.types import ViewEstimate
from muc_ros.sim.noise import log_normal
from muc_ros.sim.observation import face_forward
from muc_ros.sim.occlusion import joint_occlusion

_FACE = np.isin(np.arange(len(LANDMARK_NAMES)), FACE_LANDMARKS)
_MIRROR = np.array([LANDMARK_NAMES.index(n.replace("left", "#").replace("right", "left").replace("#", "right"))
                    for n in LANDMARK_NAMES])
_HEAD = 15
_WRIST = {"left": 20, "right": 21}
_HAND_POINTS = {side: smplx_points_of_hand(side) for side in HAND_SIDES}
_FACE_POINTS = np.arange(FIRST_SMPLX_FACE_JOINT, FIRST_SMPLX_FACE_JOINT + NUM_SMPLX_FACE)
_NOSE_TIP = 13  # of the 51 face points (iBUG 30)


@dataclass
class LandmarkNoise:
    """Noise levels of the landmark view model (see module docstring)."""

    world_sigma_m: float = 0.03
    depth_gain: float = 2.0
    image_sigma: float = 0.012
    occlusion_gain: float = 2.0
    view_difficulty_sigma: float = 0.3
    landmark_difficulty_sigma: float = 0.3
    visibility_sigma: float = 0.1
    gross_prob: float = 0.04
    hand_sigma: float = 0.03
    face_sigma: float = 0.01
    part_shape_sigma_m: float = 0.002
    part_miss: float = 1.0
    hand_min_px: float = 15.0
    hand_full_px: float = 45.0
    face_min_px: float = 5.0
    face_full_px: float = 25.0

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
        return cls(world_sigma_m=0.0, image_sigma=0.0, visibility_sigma=0.0, gross_prob=0.0, hand_sigma=0.0,
                   face_sigma=0.0, part_shape_sigma_m=0.0, part_miss=0.0, view_difficulty_sigma=0.0,
                   landmark_difficulty_sigma=0.0)


def _ramp(x: float, lo: float, hi: float) -> float:
    return float(np.clip((x - lo) / max(hi - lo, 1e-9), 0.0, 1.0))


def _part_points(points_camera: np.ndarray, root: int, cam: Camera, sigma: float, rng: np.random.Generator
                 ) -> np.ndarray:
    """(N, 3) camera-frame points -> MediaPipe-style (N, 3): x, y pixels, z pixels relative to point
    `root` on the scale of x, with noise sigma x the part's size in pixels (twice that in z)."""
    uv = cam.project(points_camera)
    z = (points_camera[:, 2] - points_camera[root, 2]) * cam.fx / max(float(points_camera[root, 2]), 0.1)
    out = np.concatenate([uv, z[:, None]], 1)
    size = float(np.max(uv.max(0) - uv.min(0)))
    return out + rng.normal(0.0, 1.0, out.shape) * sigma * size * np.array([1.0, 1.0, 2.0])


def _found(size_px: float, lo: float, hi: float, quality: float, miss: float, rng: np.random.Generator) -> bool:
    return bool(rng.random() >= miss * (1.0 - _ramp(size_px, lo, hi) * quality))


def _hands_and_face(joints_world: np.ndarray, forward: np.ndarray, head: np.ndarray, cam: Camera,
                    occlusion: np.ndarray, mirrored: bool, shape: dict, noise: LandmarkNoise,
                    rng: np.random.Generator) -> dict:
    """One camera's left_hand, right_hand (21, 3) and face (468, 3) (module docstring), or None each.
    occlusion: (55,) of this camera; shape: per-point offsets (metres) of the hands and face."""
    out = {}
    for side in HAND_SIDES:
        hand = cam.to_camera(joints_world[_HAND_POINTS[side]] + shape[side])
        uv = cam.project(hand)
        size = float(np.max(uv.max(0) - uv.min(0)))
        visible = hand[0, 2] > 0.1 and in_image(uv[:1], cam.width, cam.height)[0] > 0
        seen = visible and _found(size, noise.hand_min_px, noise.hand_full_px, 1.0 - occlusion[_WRIST[side]],
                                  noise.part_miss, rng)
        out[f"{side}_hand"] = _part_points(hand, 0, cam, noise.hand_sigma, rng).astype(np.float32) if seen else None
    if mirrored:  # Holistic crops each hand around the pose's (swapped) wrist
        out["left_hand"], out["right_hand"] = out["right_hand"], out["left_hand"]
    face_pc = cam.to_camera(joints_world[_FACE_POINTS] + shape["face"])
    uv = cam.project(face_pc)
    size = float(np.max(uv.max(0) - uv.min(0)))
    toward = cam.center - head
    facing = float(forward @ toward) / max(float(np.linalg.norm(toward)), 1e-9)
    visible = facing > 0.0 and face_pc[_NOSE_TIP, 2] > 0.1 and in_image(
        uv[_NOSE_TIP:_NOSE_TIP + 1], cam.width, cam.height)[0] > 0
    out["face"] = None
    if visible and _found(size, noise.face_min_px, noise.face_full_px, float(np.clip(facing + 0.3, 0.0, 1.0)),
                          noise.part_miss, rng):
        face = np.zeros((NUM_FACE_MESH, 3), np.float32)
        centre = face_pc.mean(0, keepdims=True)
        face[MEDIAPIPE_OF_SMPLX_FACE] = _part_points(np.concatenate([face_pc, centre]), -1, cam,
                                                     noise.face_sigma, rng)[:-1]
        out["face"] = face
    return out


def synthetic_landmarks(joints_world: np.ndarray, skinned_world: np.ndarray, cameras: Sequence[Camera],
                        noise: LandmarkNoise, rng: np.random.Generator) -> List[PoseLandmarks]:
    """One PoseLandmarks per camera for the body with smplx joints `joints_world` (127, 3) and
    skinned joints `skinned_world` (55, 3), world frame, metres. The pose landmarks draw from `rng`
    first, every camera, then the hands and face: their noise does not change the body's."""
    occlusion_all = joint_occlusion(skinned_world, np.stack([c.center for c in cameras]))
    occlusion = occlusion_all[:, ANCHOR_JOINT_OF_LANDMARK]
    forward = face_forward(skinned_world)
    points_world = joints_world[SMPLX_JOINT_OF_LANDMARK]
    bodies, mirrored = [], []
    for cam, occ in zip(cameras, occlusion):
        pc = cam.to_camera(points_world)
        mirrored.append(bool(rng.random() < noise.gross_prob))
        if mirrored[-1]:
            pc = pc[_MIRROR]
        hips = pc[[LEFT_HIP, RIGHT_HIP]].mean(0)
        hidden = log_normal(rng, noise.view_difficulty_sigma) * log_normal(rng, noise.landmark_difficulty_sigma,
                                                                            len(occ))
        grow = ((1.0 + noise.occlusion_gain * occ) * hidden)[:, None]
        spread = noise.world_sigma_m * grow * np.array([1.0, 1.0, noise.depth_gain])
        world = pc - hips + rng.normal(0.0, 1.0, pc.shape) * spread
        uv = cam.project(pc)
        size = float(np.max(uv.max(0) - uv.min(0)))
        uv = uv + rng.normal(0.0, 1.0, uv.shape) * noise.image_sigma * size * grow
        toward = cam.center - skinned_world[_HEAD]
        frontal = float(np.clip(forward @ toward / max(np.linalg.norm(toward), 1e-9) + 0.3, 0.0, 1.0))
        visibility = (1.0 - occ) * np.where(_FACE, frontal, 1.0) + rng.normal(0.0, noise.visibility_sigma, occ.shape)
        depth = max(float(hips[2]), 0.1)
        bodies.append(dict(
            image_xy=uv.astype(np.float32),
            image_z=((pc[:, 2] - hips[2]) * cam.fx / depth).astype(np.float32),
            world=world.astype(np.float32),
            visibility=np.clip(visibility, 0.0, 1.0).astype(np.float32),
            presence=in_image(uv, cam.width, cam.height),
            width=cam.width,
            height=cam.height,
        ))
    shape = {name: rng.normal(0.0, noise.part_shape_sigma_m, (n, 3))
             for name, n in (("left", 21), ("right", 21), ("face", len(_FACE_POINTS)))}
    return [PoseLandmarks(**body, **_hands_and_face(joints_world, forward, skinned_world[_HEAD], cam, occ, mirror,
                                                    shape, noise, rng))
            for body, cam, occ, mirror in zip(bodies, cameras, occlusion_all, mirrored)]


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
