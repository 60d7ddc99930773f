"""Images of `muc-ros sim`: the body rasteriser over the sim background: coverage, depth order, determinism."""

from __future__ import annotations

import numpy as np

from muc_ros.sim.render import REGION_COLOURS, background, render_view

K = np.array([[200.0, 0.0, 80.0], [0.0, 200.0, 60.0], [0.0, 0.0, 1.0]])
SIZE = (160, 120)


def _sphere(centre, radius, n=24):
    """UV sphere, faces counter-clockwise seen from outside."""
    lat = np.linspace(0, np.pi, n + 1)
    lon = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    lat_g, lon_g = np.meshgrid(lat, lon, indexing="ij")
    pts = np.stack([np.sin(lat_g) * np.cos(lon_g), np.sin(lat_g) * np.sin(lon_g), np.cos(lat_g)], -1).reshape(-1, 3)
    faces = []
    m = 2 * n
    for i in range(n):
        for j in range(m):
            a, b = i * m + j, i * m + (j + 1) % m
            c, d = (i + 1) * m + j, (i + 1) * m + (j + 1) % m
            faces += [[a, c, b], [b, c, d]]
    faces = np.array(faces)
    v = pts * radius + np.asarray(centre)
    normals = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    outward = np.einsum("fi,fi->f", normals, v[faces[:, 0]] - centre) > 0
    faces[~outward] = faces[~outward][:, ::-1]
    return v, faces


def _covered(img):
    return np.any(img != background(*SIZE), axis=2)


def test_sphere_covers_its_projected_disc():
    v, f = _sphere([0, 0, 4.0], 0.5)
    img = render_view(v, f, K, SIZE)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    yy, xx = np.mgrid[0:120, 0:160] + 0.5
    r_px = 200 * 0.5 / np.sqrt(4.0 ** 2 - 0.5 ** 2)  # tangent-cone radius on the image
    dist = np.hypot(xx - 80, yy - 60)
    covered = _covered(img)
    assert covered[dist < r_px - 1.5].all()
    assert not covered[dist > r_px + 1.5].any()


def test_shading_darkens_towards_the_silhouette():
    v, f = _sphere([0, 0, 4.0], 1.0, n=32)
    img = render_view(v, f, K, SIZE).astype(int).sum(2)
    assert img[60, 80] > img[60, 80 + 44] + 60  # centre faces the camera, the rim is seen edge-on


def test_nearer_surface_hides_farther_one():
    far_v, far_f = _sphere([0, 0, 6.0], 1.5)
    near_v, near_f = _sphere([0, 0, 3.0], 0.3)
    v = np.concatenate([far_v, near_v])
    f = np.concatenate([far_f, near_f + len(far_v)])
    colours = np.concatenate([np.tile(REGION_COLOURS[0], (len(far_f), 1)), np.tile([[255.0, 0.0, 0.0]], (len(near_f), 1))])
    for order in (slice(None), slice(None, None, -1)):  # independent of the face order
        img = render_view(v, f[order], K, SIZE, colours=colours[order])
        r, g, b = (int(c) for c in img[60, 80])
        assert r > 150 and g < 30 and b < 30, (r, g, b)


def test_behind_the_camera_renders_nothing_and_is_deterministic():
    v, f = _sphere([0, 0, -3.0], 0.5)
    assert not _covered(render_view(v, f, K, SIZE)).any()
    v, f = _sphere([0.2, -0.1, 3.0], 0.7)
    assert np.array_equal(render_view(v, f, K, SIZE), render_view(v.copy(), f.copy(), K, SIZE))
