"""A small shaded-mesh rasteriser (numpy + cv2) for overlays, demos and docs.

Camera frame: REP 103 optical (x right, y down, z forward), metres; K (3, 3) pinhole intrinsics.
Front-facing triangles are drawn far to near (painter's algorithm, one cv2.fillConvexPoly each)
with Lambert shading (normals smoothed over the vertices) from a light at the camera. About 15 ms
for the 20k-face body at 640x480 (bench: `muc-ros bench --only body`).

    from muc_ros.body.render import render_mesh
    img = render_mesh(vertices_cam, faces, K, (480, 640), image=None, color=(200, 170, 150))

Camera poses and K: muc_ros.geometry.cameras (look_at, fov_intrinsics).
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import cv2
import numpy as np


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) unit face normals of vertices (V, 3) and faces (F, 3)."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def smooth_face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) per-face normals averaged from area-weighted vertex normals: flat-filled triangles
    shaded with these look smooth."""
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = np.stack([np.bincount(faces.reshape(-1), np.repeat(fn[:, k], 3), minlength=len(vertices))
                   for k in range(3)], 1)
    n = vn[faces].sum(1)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points -> (N, 2) pixel coordinates."""
    z = np.maximum(points[:, 2:3], 1e-6)
    return (points[:, :2] / z) @ np.asarray(K)[:2, :2].T + np.asarray(K)[:2, 2]


def render_mesh(vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, size: Tuple[int, int],
                image: Optional[np.ndarray] = None, color: Sequence[float] = (200, 170, 150),
                face_colors: Optional[np.ndarray] = None, ambient: float = 0.25,
                alpha: float = 1.0, near: float = 0.05, cull_back_faces: bool = True) -> np.ndarray:
    """Draw a shaded mesh.

    vertices (V, 3) in the camera frame, metres; faces (F, 3) int, counter-clockwise seen from
    outside (SMPL-X and the embedded model are); K (3, 3); size (height, width).
    image: (H, W, 3) uint8 to draw on (not modified), else a black one. color: of the whole mesh,
    or face_colors (F, 3) per face, in the image's channel order (BGR for cv2.imwrite). alpha < 1
    blends the mesh over the image. Faces with a vertex closer than `near` metres, and
    (cull_back_faces) faces turned away from the camera, are skipped; set cull_back_faces=False
    for open or inconsistently wound meshes.
    Returns (H, W, 3) uint8.
    """
    h, w = size
    canvas = np.zeros((h, w, 3), np.uint8) if image is None else image.copy()
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    normals = smooth_face_normals(vertices, faces)
    tri3 = vertices[faces]
    centre = tri3.mean(1)
    keep = (tri3[:, :, 2] > near).all(1)
    if cull_back_faces:
        keep &= (np.cross(tri3[:, 1] - tri3[:, 0], tri3[:, 2] - tri3[:, 0]) * centre).sum(1) < 0
    px = project(vertices, K)
    tri = px[faces]
    lo, hi = tri.min(1), tri.max(1)
    keep &= (hi[:, 0] >= 0) & (lo[:, 0] < w) & (hi[:, 1] >= 0) & (lo[:, 1] < h)
    idx = np.nonzero(keep)[0]
    if len(idx) == 0:
        return canvas
    idx = idx[np.argsort(-centre[idx, 2], kind="stable")]  # far to near
    view = centre[idx] / np.linalg.norm(centre[idx], axis=1, keepdims=True)
    shade = ambient + (1.0 - ambient) * np.abs((normals[idx] * view).sum(1))
    base = np.asarray(color, np.float64)[None] if face_colors is None else np.asarray(face_colors, np.float64)[idx]
    cols = np.clip(base * shade[:, None], 0, 255).astype(np.uint8)
    shift = 4
    pts = np.round(tri[idx] * (1 << shift)).astype(np.int32)
    if alpha >= 1.0:
        for p, c in zip(pts, cols.tolist()):
            cv2.fillConvexPoly(canvas, p, c, cv2.LINE_8, shift)
        return canvas
    layer = np.zeros((h, w, 4), np.uint8)  # 4th channel: where the mesh was drawn
    for p, c in zip(pts, cols.tolist()):
        cv2.fillConvexPoly(layer, p, c + [255], cv2.LINE_8, shift)
    m = layer[:, :, 3] > 0
    canvas[m] = (alpha * layer[m, :3] + (1 - alpha) * canvas[m]).astype(np.uint8)
    return canvas
