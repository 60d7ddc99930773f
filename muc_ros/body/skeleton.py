"""The SMPL-X kinematic tree, joint names, output joint sets and vertex regions (facts, no geometry).

Joint order is the SMPL-X one: root, 21 body joints, jaw, left eye, right eye, 15 left-hand joints,
15 right-hand joints (55 in all). "Left" is the subject's left, which is +x in the model frame
(y up, z forward).
"""

from __future__ import annotations

from typing import Dict, List, Tuple

NUM_JOINTS = 55
NUM_BODY_JOINTS = 21
NUM_HAND_JOINTS = 15
NUM_POSE_FEATURES = (NUM_JOINTS - 1) * 9  # pose-corrective inputs: (R - I) of every non-root joint

_FINGERS = ("index", "middle", "pinky", "ring", "thumb")

JOINT_NAMES: List[str] = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "jaw", "left_eye_smplhf", "right_eye_smplhf",
] + [f"{side}_{finger}{k}" for side in ("left", "right") for finger in _FINGERS for k in (1, 2, 3)]

PARENTS: List[int] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15,
] + [wrist if k == 0 else base + k - 1
     for wrist, first in ((20, 25), (21, 40))
     for f in range(5)
     for base in (first + 3 * f,)
     for k in range(3)]

# The 21 joints the smplx library reads off single vertices, in its output order, with the vertex
# index it uses on the official topology. The embedded model puts a vertex at the same index on the
# same anatomical spot, so code that indexes SMPL-X vertices keeps working on it.
VERTEX_JOINTS: List[Tuple[str, int]] = [
    ("nose", 9120), ("right_eye", 9929), ("left_eye", 9448), ("right_ear", 616), ("left_ear", 6),
    ("left_big_toe", 5770), ("left_small_toe", 5780), ("left_heel", 8846),
    ("right_big_toe", 8463), ("right_small_toe", 8474), ("right_heel", 8635),
    ("left_thumb", 5361), ("left_index", 4933), ("left_middle", 5058), ("left_ring", 5169),
    ("left_pinky", 5286),
    ("right_thumb", 8079), ("right_index", 7669), ("right_middle", 7794), ("right_ring", 7905),
    ("right_pinky", 8022),
]
VERTEX_JOINT_IDS: Dict[str, int] = dict(VERTEX_JOINTS)
MIN_VERTICES = max(VERTEX_JOINT_IDS.values()) + 1  # 9,930

NUM_STATIC_LANDMARKS = 51
NUM_CONTOUR_LANDMARKS = 17
NECK_JOINT = JOINT_NAMES.index("neck")

# Vertex regions used by the metrics (model.vertex_region).
REGION_BODY = 0
REGION_LEFT_HAND = 1
REGION_RIGHT_HAND = 2
REGION_FACE = 3
REGION_NAMES = {REGION_BODY: "body", REGION_LEFT_HAND: "left_hand", REGION_RIGHT_HAND: "right_hand",
                REGION_FACE: "face"}

LEFT_HAND_JOINTS = list(range(25, 40))
RIGHT_HAND_JOINTS = list(range(40, 55))
HEAD_JOINTS = [JOINT_NAMES.index(n) for n in ("head", "jaw", "left_eye_smplhf", "right_eye_smplhf")]


def kinematic_levels(parents: List[int]) -> List[List[int]]:
    """Joints grouped by depth in the tree (level 0 = roots); every parent sits in an earlier level."""
    depth = [0] * len(parents)
    for j, p in enumerate(parents):
        if p >= j and p != -1:
            raise ValueError(f"parents: joint {j} has parent {p}; expected parents listed before children")
        depth[j] = 0 if p < 0 else depth[p] + 1
    levels: List[List[int]] = [[] for _ in range(max(depth) + 1)]
    for j, d in enumerate(depth):
        levels[d].append(j)
    return levels
