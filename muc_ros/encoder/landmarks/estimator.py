"""Everything after the detector: landmarks -> fitted SMPL-X body, hands and face -> ViewEstimate,
batched over views. An estimated face also sets the head joint's rotation (head_from_face).

Shared by the image backend (LandmarkEncoder) and the simulator's landmark view model, so the
fusion checkpoint for this backend is trained on exactly the estimates the backend publishes.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import torch

from muc_ros import __version__
from muc_ros.encoder.landmarks.boxes import box_of
from muc_ros.encoder.landmarks.detector import PoseLandmarks
from muc_ros.encoder.landmarks.fitting import FitResult, FitState, FitTarget, PoseFitter
from muc_ros.encoder.landmarks.parts import PartEstimate, PartFitter, ViewParts
from muc_ros.encoder.landmarks.skeleton import LandmarkSkeleton
from muc_ros.encoder.landmarks.tokens import HAND_LANDMARKS, TokenPacker, ViewFit
from muc_ros.encoder.landmarks.topology import (
    FACE_LANDMARKS,
    LANDMARK_FIT_WEIGHT,
    LANDMARK_NAMES,
    body_pose_limits,
    joint_evidence_matrix,
)
from muc_ros.geometry.calibration import CameraCalibration, undistort_points
from muc_ros.geometry.cameras import Camera, assumed_camera, virtual_camera
from muc_ros.geometry.rotations import matrix_to_axis_angle
from muc_ros.geometry.types import SmplxParams, ViewEstimate

ENCODER_NAME = "landmarks"
ENCODER_VERSION = f"holistic+lm-fit-3/{__version__}"  # 3: video-mode cadence, 2 warm iterations
BODY_BOX_MARGIN = 1.2
FACE_BOX_MARGIN = 1.5  # around the pose's face landmarks
HAND_BOX_MARGIN = 2.0  # around the pose's wrist and knuckles
PART_BOX_MARGIN = 1.3  # around a found hand's 21 landmarks / the face mesh's 51 SMPL-X points
JAW_JOINT, FIRST_LEFT_FINGER, FIRST_RIGHT_FINGER = 22, 25, 40
NECK, HEAD = 12, 15
MIN_PLACEMENT_WEIGHT = 0.05  # a landmark counts towards placing the body from this fit weight x visibility
#: the pose landmark each part moves with while it is carried: left hand, right hand, face
PART_ANCHORS = tuple(LANDMARK_NAMES.index(name) for name in ("left_wrist", "right_wrist", "nose"))


@dataclass
class ViewInput:
    """One view to estimate: its stamp, camera id, optical frame, landmarks and, where known, the
    image's calibration (K for its pixels and the lens distortion, from its CameraInfo)."""

    stamp_ns: int
    camera_id: str
    frame_id: str
    landmarks: PoseLandmarks
    camera: Optional[CameraCalibration] = None


class LandmarkEstimator:
    """Fits the body, hands and face to each view's landmarks and builds its ViewEstimate.

    body_model: a muc_ros.body BodyModel (the fits use its rest pose, betas 0).
    intrinsics: {camera_id: (fx, fy, cx, cy)} pixels for cameras whose intrinsics are known; any
    other camera gets square pixels, the principal point at the centre and `hfov_deg` across the width.
    warm_start: start each camera's body and face fits from their previous solutions when those
    are at most max_warm_gap_ns older and fitted well (body: RMS residual below
    max_warm_residual_m; face: accepted, see parts.py); hands start from their own landmarks
    every frame (hands.py). Landmarks carried by optical flow (`tracked`: the world landmarks
    unchanged, the pixels moved a frame's worth) start warm with tracked_iterations (on the real
    footage, cam02, 1 iteration left the same reprojection error as 2: 6.41 against 6.42 px median).
    Views whose landmarks say parts_fresh=False (the hand and face models did not look at that
    image) carry the camera's last fitted hands and face, at most max_warm_gap_ns old, their boxes
    moved with the wrists and nose; older or none: fitted from what the landmarks hold.
    """

    def __init__(self, body_model, intrinsics: Optional[Mapping[str, Tuple[float, float, float, float]]] = None,
                 hfov_deg: float = 60.0, warm_start: bool = True, max_warm_gap_ns: int = 500_000_000,
                 max_warm_residual_m: float = 0.25, iterations: int = 6, warm_iterations: int = 2,
                 tracked_iterations: int = 1):
        self.skeleton = LandmarkSkeleton.from_body_model(body_model)
        self.fitter = PoseFitter(self.skeleton, iterations=iterations, warm_iterations=warm_iterations)
        self.tracked_iterations = tracked_iterations
        self.num_betas = int(body_model.num_betas)
        self.num_expression = int(body_model.num_expression)
        self.intrinsics: Dict[str, Tuple[float, float, float, float]] = dict(intrinsics or {})
        self.hfov_deg = hfov_deg
        self.warm_start = warm_start
        self.max_warm_gap_ns = max_warm_gap_ns
        self.max_warm_residual_m = max_warm_residual_m
        self._previous: Dict[str, Tuple[int, FitState]] = {}
        self._last_parts: Dict[str, Tuple[int, ViewParts, np.ndarray]] = {}  # stamp, parts, anchors (3, 2) px
        self.parts = PartFitter(body_model, warm_start=warm_start, max_warm_gap_ns=max_warm_gap_ns)
        self._evidence = joint_evidence_matrix()
        self._tokens = TokenPacker()
        self._root_rest = self.skeleton.rest_joints[0].numpy().astype(np.float64)
        lo, hi = body_pose_limits()
        self._head_limits = (lo[3 * (HEAD - 1):3 * HEAD], hi[3 * (HEAD - 1):3 * HEAD])

    def camera_for(self, camera_id: str, width: int, height: int,
                   calibration: Optional[CameraCalibration] = None) -> Camera:
        """The pinhole camera of an image of this size: its own calibration, else the intrinsics given
        for the camera, else the assumed field of view."""
        if calibration is not None:
            return calibration.camera(camera_id)
        if camera_id not in self.intrinsics:
            return assumed_camera(camera_id, width, height, self.hfov_deg)
        fx, fy, cx, cy = (float(v) for v in self.intrinsics[camera_id])
        return Camera(camera_id, int(width), int(height), fx, fy, cx, cy, np.eye(4))

    def reset(self) -> None:
        """Forget every camera's previous solutions."""
        self._previous.clear()
        self._last_parts.clear()
        self.parts.reset()

    # ------------------------------------------------------------------ fit
    def _warm_state(self, view: ViewInput) -> Optional[FitState]:
        if not self.warm_start or view.camera_id not in self._previous:
            return None
        stamp, state = self._previous[view.camera_id]
        return state if 0 < view.stamp_ns - stamp <= self.max_warm_gap_ns else None

    def target(self, views: Sequence[ViewInput]) -> FitTarget:
        """The fit's inputs for these views (rays through each view's assumed or given camera)."""
        rays = []
        for v in views:
            if v.camera is not None:  # lens distortion removed from the detected points
                rays.append(undistort_points(v.camera, v.landmarks.image_xy))
                continue
            cam = self.camera_for(v.camera_id, v.landmarks.width, v.landmarks.height)
            rays.append((v.landmarks.image_xy - np.array([cam.cx, cam.cy])) / np.array([cam.fx, cam.fy]))

        def stack(name: str) -> torch.Tensor:
            return torch.as_tensor(np.stack([getattr(v.landmarks, name) for v in views]))

        return self.fitter.target(stack("world"), torch.as_tensor(np.stack(rays), dtype=torch.float32),
                                  stack("visibility"), stack("presence"))

    def fit(self, views: Sequence[ViewInput]) -> List[Tuple[FitResult, int, bool]]:
        """Fit all views (cold starts, warm starts, and warm starts on landmarks carried by optical
        flow, as three batches). Per view: (batch result, row in it, warm-started?)."""
        target = self.target(views)
        warm_states = [self._warm_state(v) for v in views]
        kinds = ["cold" if s is None else "tracked" if v.landmarks.tracked else "warm"
                 for v, s in zip(views, warm_states)]
        out: List[Optional[Tuple[FitResult, int, bool]]] = [None] * len(views)
        for kind in ("cold", "warm", "tracked"):
            ids = [i for i, k in enumerate(kinds) if k == kind]
            if not ids:
                continue
            warm = kind != "cold"
            init = FitState.cat([warm_states[i] for i in ids]) if warm else None
            part = FitTarget(*(getattr(target, f.name)[ids] for f in fields(FitTarget)))
            result = self.fitter.fit(part, init=init,
                                     iterations=self.tracked_iterations if kind == "tracked" else None)
            rms = result.residual_m.pow(2).mean(1).sqrt()
            for row, i in enumerate(ids):
                out[i] = (result, row, warm)
                if self.warm_start and float(rms[row]) < self.max_warm_residual_m:
                    self._previous[views[i].camera_id] = (views[i].stamp_ns, result.state.select(row))
                else:
                    self._previous.pop(views[i].camera_id, None)
        return out

    def head_from_face(self, result: FitResult, index: int, face_rotation: np.ndarray) -> np.ndarray:
        """(3,) head joint axis-angle (radians, local, clipped to its limits) that turns the fitted
        body's head like the face mesh: the face's rotation (3, 3) from the body model frame to the
        camera axes, relative to the fitted neck. The pose landmarks' 11 face points pin the head
        down far less well (simulated views: 15 degrees mean error vs 3 from the face mesh)."""
        _, _, rotations = self.skeleton.forward_kinematics(result.state.local_rotations[index:index + 1])
        local = rotations[0, NECK].T @ torch.as_tensor(face_rotation, dtype=torch.float32)
        return np.clip(matrix_to_axis_angle(local[None])[0].numpy(), *self._head_limits).astype(np.float32)

    # ------------------------------------------------------------------ message
    def build(self, view: ViewInput, result: FitResult, index: int, warm: bool, parts: ViewParts
              ) -> Optional[ViewEstimate]:
        """The ViewEstimate of fitted view `index` with its hands and face, or None when too few
        landmarks lie in the image to place the body."""
        lm = view.landmarks
        if int((LANDMARK_FIT_WEIGHT * lm.visibility * lm.presence >= MIN_PLACEMENT_WEIGHT).sum()) < 3:
            return None
        cam = self.camera_for(view.camera_id, lm.width, lm.height, view.camera)
        transl = result.transl[index].numpy()
        root_camera = self._root_rest + transl
        seen = lm.presence * (lm.visibility > 0.3)
        body_box = box_of(lm.image_xy, lm.presence, lm.width, lm.height, BODY_BOX_MARGIN)
        face_box = self._part_box(parts.face, lm) if parts.face.found else box_of(
            lm.image_xy[FACE_LANDMARKS], seen[FACE_LANDMARKS], lm.width, lm.height, FACE_BOX_MARGIN, square=True)
        hand_boxes = np.stack([self._part_box(parts.hand(side), lm) if parts.hand(side).found else box_of(
            lm.image_xy[ids], seen[ids], lm.width, lm.height, HAND_BOX_MARGIN, square=True)
            for side, ids in HAND_LANDMARKS.items()])
        fit = ViewFit(joints=result.joints[index].numpy(), model_landmarks=result.model_landmarks[index].numpy(),
                      residual_m=result.residual_m[index].numpy(),
                      scale=float(result.scale[index]), root_camera=root_camera, focal_px=cam.fx,
                      body_box=body_box, hand_boxes=hand_boxes, warm=warm, parts=parts)
        task, hand = self._tokens.pack(lm, fit)
        body_pose = result.body_pose[index].numpy().copy()
        if parts.face.estimated:
            body_pose[3 * (HEAD - 1):3 * HEAD] = self.head_from_face(result, index, parts.face.rotation)
        params = SmplxParams(
            global_orient=result.global_orient[index].numpy(),
            body_pose=body_pose,
            left_hand_pose=parts.left_hand.pose,
            right_hand_pose=parts.right_hand.pose,
            jaw_pose=parts.face.pose,
            betas=np.zeros(self.num_betas, np.float32),
            expression=parts.face.expression,
            transl=transl,
        )
        confidence = (self._evidence @ (lm.visibility * lm.presence)).astype(np.float32)
        confidence[JAW_JOINT] = parts.face.confidence
        confidence[HEAD] = max(float(confidence[HEAD]), parts.face.confidence)
        confidence[FIRST_LEFT_FINGER:FIRST_LEFT_FINGER + 15] = parts.left_hand.confidence
        confidence[FIRST_RIGHT_FINGER:FIRST_RIGHT_FINGER + 15] = parts.right_hand.confidence
        return ViewEstimate(
            stamp_ns=int(view.stamp_ns),
            camera_id=view.camera_id,
            frame_id=view.frame_id,
            params=params,
            camera_estimate=virtual_camera(root_camera, body_box, cam),
            task_tokens=task,
            hand_tokens=hand,
            body_box=body_box,
            left_hand_box=hand_boxes[0],
            right_hand_box=hand_boxes[1],
            face_box=face_box,
            image_width=lm.width,
            image_height=lm.height,
            joint_confidence=confidence,
            encoder_name=ENCODER_NAME,
            encoder_version=ENCODER_VERSION,
        )

    @staticmethod
    def _part_box(part, lm: PoseLandmarks) -> np.ndarray:
        return box_of(part.points, np.ones(len(part.points)), lm.width, lm.height, PART_BOX_MARGIN, square=True)

    def view_parts(self, views: Sequence[ViewInput]) -> List[ViewParts]:
        """Each view's hands and face: fitted (one batch), or carried (see the class docstring)."""
        out: List[Optional[ViewParts]] = [None] * len(views)
        fresh = []
        for i, v in enumerate(views):
            last = self._last_parts.get(v.camera_id)
            if v.landmarks.parts_fresh or last is None or not 0 < v.stamp_ns - last[0] <= self.max_warm_gap_ns:
                fresh.append(i)
                continue
            shift = v.landmarks.image_xy[list(PART_ANCHORS)] - last[2]
            out[i] = ViewParts(*(_moved(part, d) for part, d in zip((last[1].left_hand, last[1].right_hand,
                                                                     last[1].face), shift)))
        for i, parts in zip(fresh, self.parts.fit([(views[i].camera_id, views[i].stamp_ns, views[i].landmarks)
                                                   for i in fresh])):
            out[i] = parts
            if views[i].landmarks.parts_fresh:
                self._last_parts[views[i].camera_id] = (views[i].stamp_ns, parts,
                                                        views[i].landmarks.image_xy[list(PART_ANCHORS)].copy())
        return out

    def estimate(self, views: Sequence[ViewInput]) -> List[Optional[ViewEstimate]]:
        """One ViewEstimate (or None, see build) per view, same order."""
        if not views:
            return []
        views = [ViewInput(v.stamp_ns, v.camera_id, v.frame_id, v.landmarks.validated(), v.camera) for v in views]
        parts = self.view_parts(views)
        return [self.build(v, *fitted, p) for v, fitted, p in zip(views, self.fit(views), parts)]



def _moved(part: PartEstimate, shift: np.ndarray) -> PartEstimate:
    """The part with its points moved by `shift` (2,) pixels."""
    return replace(part, points=(part.points + shift.astype(np.float32)) if len(part.points) else part.points)
