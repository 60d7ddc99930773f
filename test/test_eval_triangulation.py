"""Triangulated reference: exact without noise, robust to a camera with left and right swapped and to
a camera that followed someone else."""

import numpy as np

from muc_ros.eval.triangulation import reprojection_px, triangulate, triangulate_frame
from muc_ros.geometry.cameras import look_at

# 6 points: 3 "left" / "right" pairs (index k <-> k + 3)
MIRROR = np.array([3, 4, 5, 0, 1, 2])


def _rig(num=4, seed=0):
    rng = np.random.default_rng(seed)
    poses = []
    for i in range(num):
        a = 2 * np.pi * i / num + rng.uniform(-0.3, 0.3)
        poses.append(look_at(np.array([4 * np.cos(a), 4 * np.sin(a), 1.5]), np.array([0.0, 0.0, 1.0])))
    return np.stack([np.linalg.inv(p) for p in poses])  # camera_T_world


def _points(seed=1):
    rng = np.random.default_rng(seed)
    left = rng.normal([0.2, 0.0, 1.0], 0.15, (3, 3))
    right = left * np.array([-1.0, 1.0, 1.0])
    return np.concatenate([left, right])


def _rays(cam_T_world, points):
    cam = points @ cam_T_world[:3, :3].T + cam_T_world[:3, 3]
    return cam[:, :2] / cam[:, 2:3]


def test_dlt_recovers_points_exactly_and_reprojects_to_zero():
    cams, pts = _rig(), _points()
    rays = np.stack([_rays(c, pts) for c in cams])
    out = triangulate(rays, cams, np.ones((4, 6)))
    assert np.abs(out - pts).max() < 1e-9
    assert reprojection_px(out, rays, cams, np.full(4, 1000.0)).max() < 1e-6
    one = triangulate(rays, cams, np.array([[1.0] * 6] + [[0.0] * 6] * 3))
    assert np.isnan(one).all()  # a point needs two cameras


def test_swapped_camera_is_found_and_a_wrong_person_left_out():
    cams, pts = _rig(5), _points()
    rng = np.random.default_rng(2)
    rays = [_rays(c, pts) + rng.normal(0, 0.002, (6, 2)) for c in cams]
    rays[1] = rays[1][MIRROR]  # camera 1 swapped the person's left and right
    rays[3] = _rays(cams[3], pts + np.array([0.9, -0.7, 0.0]))  # camera 3 followed another person
    weights = [np.ones(6)] * 5
    ids = [f"cam{i}" for i in range(5)]
    ref = triangulate_frame(rays, weights, cams, np.full(5, 1000.0), ids, MIRROR, np.arange(6))
    assert ref.swapped == ["cam1"] and ref.left_out == ["cam3"]
    assert ref.valid.all() and np.abs(ref.points - pts).max() < 0.02


def test_no_detection_in_most_cameras_gives_no_reference():
    cams, pts = _rig(), _points()
    rays = [_rays(cams[0], pts), None, None, None]
    ref = triangulate_frame(rays, [np.ones(6), None, None, None], cams, np.full(4, 1000.0),
                            ["a", "b", "c", "d"], MIRROR, np.arange(6))
    assert not ref.valid.any() and ref.left_out == ["a", "b", "c", "d"]
