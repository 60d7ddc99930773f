"""The small shaded-mesh rasteriser."""

from __future__ import annotations

import numpy as np

from muc_ros.body.render import project, render_mesh
from muc_ros.geometry.cameras import MODEL_UP, fov_intrinsics, inverse_pose, look_at


def _quad(z: float, half: float):
    """A square facing the camera (counter-clockwise seen from the origin)."""
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return v, np.array([[0, 2, 1], [0, 3, 2]])


def test_projection_and_fill():
    K = fov_intrinsics(64, 48, 60)
    assert np.allclose(project(np.array([[0.0, 0.0, 2.0]]), K), [[32, 24]])
    v, f = _quad(2.0, 0.2)
    img = render_mesh(v, f, K, (48, 64), color=(0, 0, 200))
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    assert img[24, 32, 2] > 150 and img[0, 0].sum() == 0  # facing the camera: fully lit


def test_nearer_surface_wins():
    K = fov_intrinsics(64, 48, 60)
    far_v, far_f = _quad(3.0, 0.6)
    near_v, near_f = _quad(1.5, 0.1)
    v = np.concatenate([near_v, far_v])
    f = np.concatenate([near_f, far_f + 4])
    colors = np.array([[0, 255, 0]] * 2 + [[255, 0, 0]] * 2)
    img = render_mesh(v, f, K, (48, 64), face_colors=colors, ambient=1.0)
    assert tuple(img[24, 32]) == (0, 255, 0) and tuple(img[24, 40]) == (255, 0, 0)


def test_back_faces_are_culled_unless_asked():
    K = fov_intrinsics(64, 48, 60)
    v, f = _quad(2.0, 0.2)
    back = f[:, ::-1]
    assert render_mesh(v, back, K, (48, 64)).sum() == 0
    assert render_mesh(v, back, K, (48, 64), cull_back_faces=False)[24, 32].sum() > 0


def test_behind_camera_is_skipped_and_alpha_blends():
    K = fov_intrinsics(64, 48, 60)
    v, f = _quad(-1.0, 0.2)
    assert render_mesh(v, f, K, (48, 64)).sum() == 0
    v, f = _quad(2.0, 0.2)
    bg = np.full((48, 64, 3), 100, np.uint8)
    img = render_mesh(v, f, K, (48, 64), image=bg, color=(200, 200, 200), alpha=0.5, ambient=1.0)
    assert abs(int(img[24, 32, 0]) - 150) <= 1 and img[0, 0, 0] == 100 and bg[24, 32, 0] == 100


def test_look_at_puts_target_in_front():
    camera_T_model = inverse_pose(look_at((0, 0, 3), (0, 0, 0), up=MODEL_UP))
    R, t = camera_T_model[:3, :3], camera_T_model[:3, 3]
    p = R @ np.zeros(3) + t
    assert np.allclose(p, [0, 0, 3]) and np.allclose(R @ R.T, np.eye(3))
    up = R @ np.array([0.0, 1.0, 0.0]) + t
    assert up[1] < 0  # model +y (up) is image up: optical y points down
