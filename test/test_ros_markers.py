"""The MarkerArray fast path: numpy-built CDR bytes equal the plain rclpy message, field by field."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from muc_ros.ros.markers import plain_marker_array
from muc_ros.viz.cdr import marker_array_cdr
from muc_ros.viz.markers import (REGION_COLORS, TRIANGLE_LIST, MarkerSpec, MeshLayout, body_markers, mesh_markers,
                                 skeleton_marker)

FULL_FACES = 20_908
FULL_VERTICES = 10_475


def random_body(num_vertices: int, num_faces: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    vertices = rng.normal(size=(num_vertices, 3)).astype(np.float32)
    faces = rng.integers(0, num_vertices, (num_faces, 3))
    joints = rng.normal(size=(127, 3)).astype(np.float32)
    parents = np.concatenate([[-1], rng.integers(0, np.arange(1, 55))])
    region = rng.integers(0, 4, num_vertices)
    return vertices, faces, joints, parents, region


def received(msg: MarkerArray) -> MarkerArray:
    """What a subscriber gets from the plain message (float32 fields rounded on the wire)."""
    return deserialize_message(serialize_message(msg), MarkerArray)


def assert_same_marker(a: Marker, b: Marker) -> None:
    for name in ("ns", "id", "type", "action", "frame_locked", "text", "mesh_resource", "texture_resource",
                 "mesh_use_embedded_materials"):
        assert getattr(a, name) == getattr(b, name), name
    assert a.header == b.header and a.pose == b.pose and a.scale == b.scale and a.color == b.color
    assert a.lifetime == b.lifetime and a.texture == b.texture and a.mesh_file == b.mesh_file
    assert list(a.uv_coordinates) == list(b.uv_coordinates)
    pa = np.array([[p.x, p.y, p.z] for p in a.points])
    pb = np.array([[p.x, p.y, p.z] for p in b.points])
    ca = np.array([[c.r, c.g, c.b, c.a] for c in a.colors])
    cb = np.array([[c.r, c.g, c.b, c.a] for c in b.colors])
    assert pa.shape == pb.shape and np.array_equal(pa, pb)
    assert ca.shape == cb.shape and np.array_equal(ca, cb)


@pytest.mark.parametrize("num_faces, stride", [(40, 1), (41, 3), (0, 1)])
def test_fast_path_deserialises_to_the_plain_message(num_faces, stride):
    vertices, faces, joints, parents, region = random_body(30, num_faces)
    specs = body_markers(vertices, MeshLayout.of(faces, len(vertices), region, stride), joints, "cam2_optical",
                         1_700_000_123_456_789, parents=parents)
    rng = np.random.default_rng(num_faces)  # and a marker with a colour per point, which Marker allows
    points = rng.normal(size=(6, 3))
    specs.append(MarkerSpec(ns="extra", id=9, type=TRIANGLE_LIST, frame_id="f", stamp_ns=3, scale=(1.0, 1.0, 1.0),
                            color=(1.0, 0.0, 0.0, 1.0), points=points, colors=rng.random((6, 4)).astype(np.float32)))
    fast = deserialize_message(marker_array_cdr(specs), MarkerArray)
    plain = received(plain_marker_array(specs))
    assert len(fast.markers) == len(plain.markers) == len(specs)
    for a, b in zip(fast.markers, plain.markers):
        assert_same_marker(a, b)


def test_full_mesh_fast_path_matches_rclpy_s_message():
    """Same content as the plain rclpy message; its speed is `muc-ros bench --only markers` (a ratio
    against the plain path in the same run), not a wall-clock budget here."""
    vertices, faces, joints, parents, region = random_body(FULL_VERTICES, FULL_FACES, seed=1)
    layout = MeshLayout.of(faces, len(vertices), region)
    cdr = marker_array_cdr(body_markers(vertices, layout, joints, "cam0", 5, parents=parents))
    plain = plain_marker_array(body_markers(vertices, layout, joints, "cam0", 5, parents=parents))
    # same payload as rclpy's own serialisation (padding bytes aside, which rclpy leaves unset)
    assert len(cdr) == len(serialize_message(plain))
    plain = received(plain)
    fast = deserialize_message(cdr, MarkerArray)
    assert sum(len(m.points) for m in fast.markers if m.type == Marker.TRIANGLE_LIST) == 3 * FULL_FACES
    assert len(cdr) < 1.6e6  # 24 bytes a corner (float64 points) and one colour a region
    for a, b in zip(fast.markers, plain.markers):
        assert_same_marker(a, b)


def test_triangle_lists_one_per_region_in_its_colour():
    vertices = np.arange(15, dtype=np.float32).reshape(5, 3)
    faces = np.array([[0, 1, 2], [2, 3, 0], [3, 4, 0], [0, 4, 1]])
    markers = mesh_markers(vertices, MeshLayout.of(faces, 5, np.array([0, 1, 2, 3, 0])), "f", 0)
    assert [m.id for m in markers] == [0, 4, 5]  # body, right hand, face: the regions of the first corners
    assert all(m.type == Marker.TRIANGLE_LIST and m.scale == (1.0, 1.0, 1.0) and len(m.colors) == 0 for m in markers)
    np.testing.assert_array_equal(markers[0].points, vertices[[0, 1, 2, 0, 4, 1]])
    np.testing.assert_array_equal(markers[1].points, vertices[[2, 3, 0]])
    np.testing.assert_array_equal(markers[2].points, vertices[[3, 4, 0]])
    assert [m.color for m in markers] == [tuple(REGION_COLORS[r].tolist()) for r in (0, 2, 3)]
    (whole,) = mesh_markers(vertices, MeshLayout.of(faces, 5, face_stride=2), "f", 0)
    np.testing.assert_array_equal(whole.points, vertices[[0, 1, 2, 3, 4, 0]])
    with pytest.raises(ValueError, match="faces index"):
        MeshLayout.of(np.array([[0, 1, 9]]), 5)
    with pytest.raises(ValueError, match="face_stride"):
        MeshLayout.of(faces, 5, face_stride=0)
    with pytest.raises(ValueError, match="vertices: got 4, the mesh layout has 5"):
        mesh_markers(vertices[:4], MeshLayout.of(faces, 5), "f", 0)


def test_skeleton_is_one_line_per_bone():
    joints = np.arange(15, dtype=np.float64).reshape(5, 3)
    m = skeleton_marker(joints, np.array([-1, 0, 0, 1, 2]), "f", 0)
    assert m.type == Marker.LINE_LIST
    np.testing.assert_array_equal(m.points, joints[[0, 1, 0, 2, 1, 3, 2, 4]])
