"""RViz marker geometry of a body, in numpy (no rclpy): mesh, joints, skeleton.

A MarkerSpec holds exactly the visualization_msgs/Marker fields a body needs; muc_ros.viz.cdr
serialises a list of them as a MarkerArray without building one Python object per point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np

# visualization_msgs/Marker constants
LINE_LIST = 5
SPHERE_LIST = 7
TRIANGLE_LIST = 11
ADD = 0

# RGBA per body region (muc_ros.body REGION_*: 0 body, 1 left hand, 2 right hand, 3 face)
REGION_COLORS = np.array([
    [0.55, 0.68, 0.85, 1.0],
    [0.40, 0.80, 0.45, 1.0],
    [0.95, 0.60, 0.25, 1.0],
    [0.95, 0.80, 0.70, 1.0],
], np.float32)
JOINT_COLOR = (0.9, 0.2, 0.2, 1.0)
BONE_COLOR = (1.0, 1.0, 1.0, 1.0)


@dataclass
class MarkerSpec:
    """One visualization_msgs/Marker (identity pose, no texture, no text, no mesh resource).

    points (N, 3) float64 metres in frame_id; colors (N, 4) float32 RGBA in [0, 1] or (0, 4);
    scale (3,) metres (1, 1, 1 for TRIANGLE_LIST; line width in x for LINE_LIST; diameter for spheres).
    """

    ns: str
    id: int
    type: int
    frame_id: str
    stamp_ns: int
    scale: tuple
    color: tuple
    points: np.ndarray
    colors: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), np.float32))
    action: int = ADD
    lifetime_ns: int = 0
    frame_locked: bool = False


#: marker ids: the mesh of region r is MESH_ID + r (body 0, hands 3 and 4, face 5); joints 1, bones 2
MESH_ID, JOINTS_ID, BONES_ID = 0, 1, 2
_REGION_IDS = (MESH_ID, 3, 4, 5)


@dataclass(frozen=True)
class MeshLayout:
    """The constant part of a body's mesh markers: per region present, its marker id, colour and the
    corner vertex ids of its faces (3 per face). Build it once per mesh (`of`), reuse it every frame."""

    num_vertices: int
    ids: Tuple[int, ...]
    colors: Tuple[Tuple[float, float, float, float], ...]
    corners: Tuple[np.ndarray, ...]

    @classmethod
    def of(cls, faces: np.ndarray, num_vertices: int, vertex_region: Optional[np.ndarray] = None,
           face_stride: int = 1) -> "MeshLayout":
        """faces (F, 3) vertex ids, every face_stride-th drawn. vertex_region (V,) ints (REGION_COLORS
        rows) puts each face in the region of its first corner; None: one marker, all body colour."""
        if face_stride < 1:
            raise ValueError(f"face_stride: got {face_stride}, expected >= 1")
        faces = np.asarray(faces, np.int64).reshape(-1, 3)[::face_stride]
        if faces.size and (faces.min() < 0 or faces.max() >= num_vertices):
            raise ValueError(f"faces index vertices 0..{faces.max()}, but there are {num_vertices} vertices")
        if vertex_region is None:
            face_region = np.zeros(len(faces), np.int64)
        else:
            region = np.clip(np.asarray(vertex_region, np.int64).reshape(-1), 0, len(REGION_COLORS) - 1)
            face_region = region[faces[:, 0]]
        present = np.unique(face_region).tolist() if len(faces) else [0]
        return cls(num_vertices=int(num_vertices), ids=tuple(_REGION_IDS[r] for r in present),
                   colors=tuple(tuple(REGION_COLORS[r].tolist()) for r in present),
                   corners=tuple(np.ascontiguousarray(faces[face_region == r].reshape(-1)) for r in present))


def mesh_markers(vertices: np.ndarray, layout: MeshLayout, frame_id: str, stamp_ns: int,
                 ns: str = "body") -> List[MarkerSpec]:
    """One single-coloured TRIANGLE_LIST per region of `layout`: vertices (V, 3) metres.

    Per-marker colours instead of per-corner ones keep the message at 24 bytes a corner instead of 40
    (1.5 MB for the full mesh)."""
    vertices = np.asarray(vertices, np.float64).reshape(-1, 3)
    if len(vertices) != layout.num_vertices:
        raise ValueError(f"vertices: got {len(vertices)}, the mesh layout has {layout.num_vertices}")
    return [MarkerSpec(ns=ns, id=marker_id, type=TRIANGLE_LIST, frame_id=frame_id, stamp_ns=stamp_ns,
                       scale=(1.0, 1.0, 1.0), color=color, points=np.take(vertices, corners, axis=0))
            for marker_id, color, corners in zip(layout.ids, layout.colors, layout.corners)]


def joints_marker(joints: np.ndarray, frame_id: str, stamp_ns: int, diameter: float = 0.03,
                  ns: str = "body") -> MarkerSpec:
    """SPHERE_LIST with one sphere per joint: joints (J, 3) metres."""
    return MarkerSpec(ns=ns, id=JOINTS_ID, type=SPHERE_LIST, frame_id=frame_id, stamp_ns=stamp_ns,
                      scale=(diameter, diameter, diameter), color=JOINT_COLOR,
                      points=np.asarray(joints, np.float64).reshape(-1, 3))


def skeleton_marker(joints: np.ndarray, parents: np.ndarray, frame_id: str, stamp_ns: int, width: float = 0.01,
                    ns: str = "body") -> MarkerSpec:
    """LINE_LIST of the bones: joints (J, 3) metres, parents (J,) parent index, -1 for the root."""
    joints = np.asarray(joints, np.float64).reshape(-1, 3)
    parents = np.asarray(parents, np.int64).reshape(-1)
    if len(parents) > len(joints):
        raise ValueError(f"{len(parents)} parents for {len(joints)} joints")
    child = np.nonzero(parents >= 0)[0]
    pairs = np.stack([parents[child], child], 1).reshape(-1)
    return MarkerSpec(ns=ns, id=BONES_ID, type=LINE_LIST, frame_id=frame_id, stamp_ns=stamp_ns, scale=(width, 0.0, 0.0),
                      color=BONE_COLOR, points=joints[pairs])


def body_markers(vertices: np.ndarray, layout: MeshLayout, joints: np.ndarray, frame_id: str, stamp_ns: int,
                 parents: Optional[np.ndarray] = None) -> List[MarkerSpec]:
    """Mesh (one marker per region of `layout`), joint spheres and (when parents are known) skeleton.

    vertices (V, 3) metres; joints (J, 3): the first len(parents) rows are the kinematic-tree joints;
    spheres are drawn for those (all J when parents is None).
    """
    joints = np.asarray(joints, np.float64).reshape(-1, 3)
    tree = joints if parents is None else joints[: len(parents)]
    markers = [*mesh_markers(vertices, layout, frame_id, stamp_ns), joints_marker(tree, frame_id, stamp_ns)]
    if parents is not None:
        markers.append(skeleton_marker(tree, parents, frame_id, stamp_ns))
    return markers
