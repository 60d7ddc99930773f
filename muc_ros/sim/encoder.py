"""The simulated encoder: a frame's ground truth in, that camera's noisy ViewEstimate out.

It stands in for a real single-view encoder in tests, benchmarks and synthetic bags. It reads
ImageFrame.ground_truth (the world body and the camera poses) and ignores the pixels except for
their size. Errors follow muc_ros.sim.noise (occlusion, distance, size, facing, blur, hidden
difficulty, depth ambiguity, structured failures, a shared bias); tokens and the published
joint_confidence follow muc_ros.sim.tokens. Output is deterministic for a (seed, stamp, camera id)
triple.

Intrinsics: the frame's own calibration (ImageFrame.camera, from its CameraInfo) when it has one,
else `intrinsics={camera_id: (fx, fy, cx, cy)}` (pixels) given for the rig's cameras; a camera
without either gets fx = fy = width / (2 tan(30 deg)) (60 degree horizontal field of view)
and the principal point at the image centre.
"""

from __future__ import annotations

import dataclasses
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from muc_ros.body.body_io import run_body
from muc_ros.encoder.base import EncoderBackend
from muc_ros.geometry.cameras import Camera
from muc_ros.geometry.types import ImageFrame, InvalidInput, ViewEstimate
from muc_ros.sim.noise import NoiseModel
from muc_ros.sim.scene import rest_pelvis
from muc_ros.sim.tokens import TokenCode, token_shapes
from muc_ros.sim.views import ENCODER_NAME, ENCODER_VERSION, simulate_views

DEFAULT_HFOV_DEG = 60.0


class SimulatedEncoder(EncoderBackend):
    """EncoderBackend "simulated": see the module docstring."""

    name = ENCODER_NAME
    version = ENCODER_VERSION

    def __init__(self, seed: int = 0, intrinsics: Optional[Mapping[str, Tuple[float, float, float, float]]] = None,
                 noise: Optional[NoiseModel] = None, body_model=None, body_model_path: Optional[str] = None):
        if body_model is None:
            from muc_ros.body import load_body_model

            body_model = load_body_model(path=body_model_path)
        self.seed = int(seed)
        self.intrinsics: Dict[str, Tuple[float, float, float, float]] = dict(intrinsics or {})
        self.noise = noise or NoiseModel()
        self.body_model = body_model
        self._code = TokenCode()
        self._pelvis_cache: Dict[bytes, np.ndarray] = {}

    @property
    def token_shapes(self) -> Dict[str, tuple]:
        return token_shapes()

    def _camera(self, frame: ImageFrame) -> Camera:
        gt = frame.ground_truth
        if frame.camera_id not in gt.camera_ids:
            raise InvalidInput(f"simulated encoder: ground truth at stamp {frame.stamp_ns} has no camera "
                               f"'{frame.camera_id}' (has {', '.join(gt.camera_ids)})", "unknown_camera")
        height, width = frame.pixels.shape[:2]
        if frame.camera is not None:  # the image's own CameraInfo
            fx, fy, cx, cy = (float(frame.camera.K[i, j]) for i, j in ((0, 0), (1, 1), (0, 2), (1, 2)))
        elif frame.camera_id in self.intrinsics:
            fx, fy, cx, cy = self.intrinsics[frame.camera_id]
        else:
            fx = fy = 0.5 * width / np.tan(np.deg2rad(0.5 * DEFAULT_HFOV_DEG))
            cx, cy = 0.5 * width, 0.5 * height
        pose = np.asarray(gt.camera_poses[gt.camera_ids.index(frame.camera_id)], np.float64)
        return Camera(frame.camera_id, int(width), int(height), float(fx), float(fy), float(cx), float(cy), pose)

    def _rest_pelvis(self, betas: np.ndarray) -> np.ndarray:
        key = np.asarray(betas, np.float32).tobytes()
        if key not in self._pelvis_cache:
            self._pelvis_cache[key] = rest_pelvis(self.body_model, betas)
        return self._pelvis_cache[key]

    def estimate(self, frames: Sequence[ImageFrame]) -> List[Optional[ViewEstimate]]:
        """One ViewEstimate per frame; frames without ground_truth raise InvalidInput."""
        for frame in frames:
            if frame.ground_truth is None:
                raise InvalidInput(f"simulated encoder: frame from camera '{frame.camera_id}' at stamp "
                                   f"{frame.stamp_ns} has no ground_truth (the simulated backend needs it)", "no_ground_truth")
        if not frames:
            return []
        joints = run_body(self.body_model, [f.ground_truth.world_params for f in frames]).skinned_joints.double().numpy()
        out: List[Optional[ViewEstimate]] = []
        for frame, joints_world in zip(frames, joints):
            world = frame.ground_truth.world_params
            (view, _), = simulate_views(world, joints_world, self._rest_pelvis(world.betas), [self._camera(frame)],
                                        frame.stamp_ns, self.seed, self.noise, self._code)
            out.append(dataclasses.replace(view, frame_id=frame.frame_id or view.frame_id))
        return out
