"""Pictures of a body model: rest pose and a random pose, front and side, and its UV normal maps
(whole body and face crop, drawn at 256 x 256 so the layout is visible). Behind `muc-ros body figure`.
"""

from __future__ import annotations

import os
from typing import Optional

import cv2
import numpy as np
import torch

from muc_ros.body import load_body_model
from muc_ros.body.render import render_mesh
from muc_ros.body.uv import UVNormalMapper
from muc_ros.geometry.cameras import MODEL_UP, fov_intrinsics, inverse_pose, look_at

SKIN = (150, 175, 215)  # BGR


def random_pose(seed: int) -> dict:
    """A natural-looking random pose: arms lowered, knees and elbows bent the right way."""
    g = torch.Generator().manual_seed(seed)
    body = (torch.rand(1, 21, 3, generator=g) - 0.5) * 0.35
    body[0, 15, 2] += -1.1  # left shoulder down
    body[0, 16, 2] += 0.9   # right shoulder down, less
    body[0, 17, 1] += -1.0  # left elbow bent
    body[0, 18, 1] += 0.4
    body[0, 3, 0] += 0.6    # left knee bent (index = joint - 1)
    body[0, 0, 0] += -0.5   # left hip forward
    body[0, 1, 0] += 0.15
    hands = torch.rand(1, 45, generator=g) * 0.4
    return dict(body_pose=body.reshape(1, 63), left_hand_pose=hands, right_hand_pose=hands.flip(1) * 0.8,
                jaw_pose=torch.tensor([[0.15, 0.0, 0.0]]),
                expression=torch.tensor([[0.0, 2.0, 1.0, 0, 0, 0, 0, 0, 0, 0]]))


def draw(vertices: np.ndarray, faces: np.ndarray, direction, size=(720, 540), label="", fov=30.0) -> np.ndarray:
    """The mesh seen from `direction` (model frame), framed to fill about 90% of the panel."""
    h, w = size
    lo, hi = vertices.min(0), vertices.max(0)
    centre = (lo + hi) / 2
    d = np.asarray(direction, np.float64) / np.linalg.norm(direction)
    R = look_at(centre + d, centre, up=MODEL_UP)[:3, :3].T
    ext = np.abs(R) @ (hi - lo)  # bounding-box extent along the camera's x, y, z
    K = fov_intrinsics(w, h, fov)
    dist = max(ext[0] * K[0, 0] / (0.9 * w), ext[1] * K[1, 1] / (0.9 * h)) + ext[2] / 2
    camera_T_model = inverse_pose(look_at(centre + d * dist, centre, up=MODEL_UP))
    R, t = camera_T_model[:3, :3], camera_T_model[:3, 3]
    bg = np.full((h, w, 3), 245, np.uint8)
    img = render_mesh(vertices @ R.T + t, faces, K, (h, w), image=bg, color=SKIN, ambient=0.3)
    cv2.putText(img, label, (14, 32), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (60, 60, 60), 2, cv2.LINE_AA)
    return img


def write_figures(out: str, uv_out: str, model_path: Optional[str] = None, uv_obj: Optional[str] = None,
                  seed: int = 3) -> None:
    """Write the pose panels to `out` and the UV maps to `uv_out` (PNG)."""
    model = load_body_model(model_path)
    faces = model.faces.numpy()
    with torch.no_grad():
        rest = model().vertices[0].numpy()
        posed = model(**random_pose(seed)).vertices[0].numpy()
    front, side = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)
    row = [draw(rest, faces, front, label="rest, front"), draw(rest, faces, side, label="rest, side"),
           draw(posed, faces, front, label="random pose, front"), draw(posed, faces, side, label="random pose, side")]
    for path in (out, uv_out):
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    cv2.imwrite(out, np.concatenate(row, 1))
    mapper = UVNormalMapper.from_model(model, uv_obj=uv_obj, size=256, face_size=256)
    with torch.no_grad():
        maps = mapper(torch.as_tensor(posed)[None])
    tiles = [((m[0].permute(1, 2, 0).numpy() * 0.5 + 0.5) * 255 * mask.numpy()[..., None]).astype(np.uint8)
             for m, mask in ((maps.body, maps.body_mask), (maps.face, maps.face_mask))]
    cv2.imwrite(uv_out, np.concatenate(tiles, 1)[:, :, ::-1])  # normal xyz as RGB
