"""What each camera sees of the body: projections, occlusion, apparent sizes, facing directions.

This is the image-level truth the simulated encoder's noise model and tokens are computed from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List

import numpy as np

from muc_ros.body.skeleton import JOINT_NAMES, LEFT_HAND_JOINTS, RIGHT_HAND_JOINTS
from muc_ros.geometry.cameras import Camera
from muc_ros.sim.occlusion import joint_occlusion

_J = {name: i for i, name in enumerate(JOINT_NAMES)}
BODY_JOINTS = list(range(22))  # pelvis + 21 body joints
HAND_LENGTH_M = 0.18
FACE_SIZE_M = 0.22
BODY_BOX_MARGIN = 1.2


@dataclass
class ViewGeometry:
    """One camera's view of one body (all from the true pose).

    joints_camera (55, 3) metres in the optical frame; uv (55, 2) pixels; in_image (55,) bool;
    occlusion (55,) in [0, 1]; body_size_px: larger side of the whole projected skeleton's box
    (inside the image or not: how large the person is, a cause of errors); visible_size_px: the same
    for the body joints inside the image (what a detector's box shows); hand_size_px (2,) left, right;
    face_size_px; face_facing: cosine between the face's forward direction and the direction to
    the camera (1 = frontal, -1 = seen from behind); palm_facing (2,): same for the palms;
    body_box: the box of the body joints inside the image (a detector's person box; the clipped
    whole-skeleton box when none is inside); face_box, hand_boxes (2, 4): [x_min, y_min, x_max, y_max]
    pixels, clipped to the image.
    """

    camera: Camera
    joints_camera: np.ndarray
    uv: np.ndarray
    in_image: np.ndarray
    occlusion: np.ndarray
    body_size_px: float
    visible_size_px: float
    hand_size_px: np.ndarray
    face_size_px: float
    face_facing: float
    palm_facing: np.ndarray
    body_box: np.ndarray
    face_box: np.ndarray
    hand_boxes: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-9)


def face_forward(joints_world: np.ndarray) -> np.ndarray:
    """(3,) unit forward direction of the face: (left eye - right eye) x (head - neck)."""
    j = joints_world
    return _unit(np.cross(j[_J["left_eye_smplhf"]] - j[_J["right_eye_smplhf"]], j[_J["head"]] - j[_J["neck"]]))


def palm_normals(joints_world: np.ndarray) -> np.ndarray:
    """(2, 3) unit palm normals (left, right), pointing out of the palm."""
    j = joints_world
    normals = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        along = j[_J[f"{side}_middle1"]] - j[_J[f"{side}_wrist"]]
        across = j[_J[f"{side}_index1"]] - j[_J[f"{side}_pinky1"]]
        normals.append(_unit(sign * np.cross(along, across)))
    return np.stack(normals)


def _box(uv: np.ndarray, scale: float, camera: Camera, square: bool = False) -> np.ndarray:
    lo, hi = uv.min(0), uv.max(0)
    center, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * scale
    if square:
        half = np.full(2, half.max())
    box = np.concatenate([center - half, center + half])
    return np.clip(box, 0.0, [camera.width, camera.height, camera.width, camera.height]).astype(np.float32)


def observe(joints_world: np.ndarray, cameras: List[Camera]) -> List[ViewGeometry]:
    """The geometry of the body with skinned joints `joints_world` (55, 3) seen by each camera."""
    occlusion = joint_occlusion(joints_world, np.stack([c.center for c in cameras]))
    forward = face_forward(joints_world)
    palms = palm_normals(joints_world)
    out = []
    for cam, occ in zip(cameras, occlusion):
        jc = cam.to_camera(joints_world)
        uv = cam.project(jc)
        in_image = (jc[:, 2] > 0.1) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
        body_uv = uv[BODY_JOINTS]
        extent = body_uv.max(0) - body_uv.min(0)
        inside = in_image[BODY_JOINTS]
        visible_uv = body_uv[inside] if inside.any() else body_uv
        visible = visible_uv.max(0) - visible_uv.min(0) if inside.any() else np.zeros(2)
        to_cam_head = _unit(cam.center - joints_world[_J["head"]])
        hand_depths = np.maximum(jc[[_J["left_wrist"], _J["right_wrist"]], 2], 0.1)
        hand_boxes = np.stack([_box(uv[[_J[f"{s}_wrist"]] + ids], 2.0, cam, square=True)
                               for s, ids in (("left", LEFT_HAND_JOINTS), ("right", RIGHT_HAND_JOINTS))])
        to_cam_hands = np.stack([_unit(cam.center - joints_world[_J[f"{s}_wrist"]]) for s in ("left", "right")])
        face_size_px = float(cam.fx * FACE_SIZE_M / max(jc[_J["head"], 2], 0.1))
        face_center = uv[_J["head"]]
        out.append(
            ViewGeometry(
                camera=cam,
                joints_camera=jc,
                uv=uv,
                in_image=in_image,
                occlusion=occ,
                body_size_px=float(extent.max()) * BODY_BOX_MARGIN,
                visible_size_px=float(visible.max()) * BODY_BOX_MARGIN,
                hand_size_px=cam.fx * HAND_LENGTH_M / hand_depths,
                face_size_px=face_size_px,
                face_facing=float(forward @ to_cam_head),
                palm_facing=(palms * to_cam_hands).sum(-1),
                body_box=_box(visible_uv, BODY_BOX_MARGIN, cam),
                face_box=_box(np.stack([face_center - 0.5 * face_size_px, face_center + 0.5 * face_size_px]), 1.5, cam),
                hand_boxes=hand_boxes,
            )
        )
    return out
