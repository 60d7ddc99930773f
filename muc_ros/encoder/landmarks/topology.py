"""MediaPipe BlazePose's 33 landmarks and where they sit on the SMPL-X body.

Each landmark is matched to one point of the SMPL-X joint set (smplx-library order, 127 joints:
55 skinned joints, then vertex-picked points and the 51 face landmarks) and, for the fit, to the
skinned joint it moves with (its *anchor*): skinned joints anchor to themselves; finger knuckles
with the wrist (the body fit keeps the hands flat; hands.py fits the fingers); face points with
the head; heel with the ankle; big toe with the foot. "left"/"right" are the person's own sides
in both topologies.
"""

from __future__ import annotations

from typing import Dict, Tuple

import numpy as np

NUM_LANDMARKS = 33

# name -> (SMPL-X joint index in the 127-joint set, anchor skinned joint, fit weight)
_TABLE: Tuple[Tuple[str, int, int, float], ...] = (
    ("nose", 55, 15, 0.3),
    ("left_eye_inner", 101, 15, 0.2),
    ("left_eye", 57, 15, 0.2),
    ("left_eye_outer", 104, 15, 0.2),
    ("right_eye_inner", 98, 15, 0.2),
    ("right_eye", 56, 15, 0.2),
    ("right_eye_outer", 95, 15, 0.2),
    ("left_ear", 59, 15, 0.3),
    ("right_ear", 58, 15, 0.3),
    ("mouth_left", 113, 15, 0.2),
    ("mouth_right", 107, 15, 0.2),
    ("left_shoulder", 16, 16, 1.0),
    ("right_shoulder", 17, 17, 1.0),
    ("left_elbow", 18, 18, 1.0),
    ("right_elbow", 19, 19, 1.0),
    ("left_wrist", 20, 20, 1.0),
    ("right_wrist", 21, 21, 1.0),
    ("left_pinky", 31, 20, 0.3),
    ("right_pinky", 46, 21, 0.3),
    ("left_index", 25, 20, 0.3),
    ("right_index", 40, 21, 0.3),
    ("left_thumb", 38, 20, 0.2),
    ("right_thumb", 53, 21, 0.2),
    ("left_hip", 1, 1, 1.0),
    ("right_hip", 2, 2, 1.0),
    ("left_knee", 4, 4, 1.0),
    ("right_knee", 5, 5, 1.0),
    ("left_ankle", 7, 7, 1.0),
    ("right_ankle", 8, 8, 1.0),
    ("left_heel", 62, 7, 0.5),
    ("right_heel", 65, 8, 0.5),
    ("left_foot_index", 60, 10, 0.5),
    ("right_foot_index", 63, 11, 0.5),
)

LANDMARK_NAMES: Tuple[str, ...] = tuple(row[0] for row in _TABLE)
#: (33,) index of each landmark's point in the smplx 127-joint set
SMPLX_JOINT_OF_LANDMARK = np.array([row[1] for row in _TABLE], dtype=np.int64)
#: (33,) skinned joint (0..54) each landmark moves with during the fit
ANCHOR_JOINT_OF_LANDMARK = np.array([row[2] for row in _TABLE], dtype=np.int64)
#: (33,) relative weight of each landmark in the fit (torso and limbs 1, face and knuckles less)
LANDMARK_FIT_WEIGHT = np.array([row[3] for row in _TABLE], dtype=np.float32)

LEFT_HIP, RIGHT_HIP = LANDMARK_NAMES.index("left_hip"), LANDMARK_NAMES.index("right_hip")
LEFT_SHOULDER, RIGHT_SHOULDER = LANDMARK_NAMES.index("left_shoulder"), LANDMARK_NAMES.index("right_shoulder")
#: nose, eyes, ears and mouth corners: the landmarks on the face
FACE_LANDMARKS = np.arange(LANDMARK_NAMES.index("mouth_right") + 1)
TORSO_LANDMARKS = np.array([LEFT_SHOULDER, RIGHT_SHOULDER, LEFT_HIP, RIGHT_HIP], dtype=np.int64)

NUM_FIT_JOINTS = 22  # root + 21 body joints: what the body fit moves (hands.py and face.py fit fingers and jaw)

# Soft limits (radians) on the axis-angle components of the 21 body joints, SMPL-X rest frame
# (x: person's left, y: up, z: forward). Knees flex about +x, elbows about -y (left) / +y (right);
# everything else gets a generous symmetric box that only stops the fit from folding limbs.
_DEFAULT_LIMIT = (-1.2, 1.2)
_LIMITS: Dict[int, Tuple[Tuple[float, float], Tuple[float, float], Tuple[float, float]]] = {
    # body joint number (1..21) -> ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi))
    1: ((-2.3, 0.8), (-1.0, 1.0), (-0.6, 1.2)),   # left hip: flexion is -x
    2: ((-2.3, 0.8), (-1.0, 1.0), (-1.2, 0.6)),   # right hip
    3: ((-0.6, 0.8), (-0.6, 0.6), (-0.5, 0.5)),   # spine1
    6: ((-0.4, 0.5), (-0.4, 0.4), (-0.4, 0.4)),   # spine2
    9: ((-0.4, 0.5), (-0.4, 0.4), (-0.4, 0.4)),   # spine3
    4: ((-0.1, 2.6), (-0.3, 0.3), (-0.3, 0.3)),   # left knee
    5: ((-0.1, 2.6), (-0.3, 0.3), (-0.3, 0.3)),   # right knee
    7: ((-0.8, 0.8), (-0.5, 0.5), (-0.5, 0.5)),   # left ankle
    8: ((-0.8, 0.8), (-0.5, 0.5), (-0.5, 0.5)),   # right ankle
    10: ((-0.5, 0.5), (-0.2, 0.2), (-0.2, 0.2)),  # left foot (toes)
    11: ((-0.5, 0.5), (-0.2, 0.2), (-0.2, 0.2)),  # right foot
    12: ((-0.6, 0.8), (-0.8, 0.8), (-0.5, 0.5)),  # neck
    13: ((-0.4, 0.4), (-0.4, 0.4), (-0.5, 0.5)),  # left collar
    14: ((-0.4, 0.4), (-0.4, 0.4), (-0.5, 0.5)),  # right collar
    15: ((-0.6, 0.8), (-0.8, 0.8), (-0.5, 0.5)),  # head
    16: ((-1.8, 1.8), (-1.8, 1.8), (-1.8, 1.8)),  # left shoulder
    17: ((-1.8, 1.8), (-1.8, 1.8), (-1.8, 1.8)),  # right shoulder
    18: ((-1.5, 1.5), (-2.7, 0.1), (-0.4, 0.4)),  # left elbow
    19: ((-1.5, 1.5), (-0.1, 2.7), (-0.4, 0.4)),  # right elbow
    20: ((-1.0, 1.0), (-0.6, 0.6), (-1.2, 1.2)),  # left wrist
    21: ((-1.0, 1.0), (-0.6, 0.6), (-1.2, 1.2)),  # right wrist
}


def body_pose_limits() -> Tuple[np.ndarray, np.ndarray]:
    """(lo, hi), each (63,) radians: soft box limits on body_pose's axis-angle components."""
    lo = np.full((21, 3), _DEFAULT_LIMIT[0], dtype=np.float32)
    hi = np.full((21, 3), _DEFAULT_LIMIT[1], dtype=np.float32)
    for joint, axes in _LIMITS.items():
        for axis, (a, b) in enumerate(axes):
            lo[joint - 1, axis], hi[joint - 1, axis] = a, b
    return lo.reshape(-1), hi.reshape(-1)

# For each of the 22 fitted joints: the landmarks whose positions pin down its rotation (its
# children's landmarks), so a joint's confidence is how well those were seen.
_JOINT_EVIDENCE: Dict[int, Tuple[str, ...]] = {
    0: ("left_hip", "right_hip", "left_shoulder", "right_shoulder"),
    1: ("left_knee",), 2: ("right_knee",),
    3: ("left_shoulder", "right_shoulder"), 6: ("left_shoulder", "right_shoulder"),
    9: ("left_shoulder", "right_shoulder"),
    4: ("left_ankle",), 5: ("right_ankle",),
    7: ("left_heel", "left_foot_index"), 8: ("right_heel", "right_foot_index"),
    10: ("left_foot_index",), 11: ("right_foot_index",),
    12: ("nose", "left_ear", "right_ear"), 15: ("nose", "left_eye", "right_eye", "left_ear", "right_ear"),
    13: ("left_shoulder",), 14: ("right_shoulder",),
    16: ("left_elbow",), 17: ("right_elbow",),
    18: ("left_wrist",), 19: ("right_wrist",),
    20: ("left_index", "left_pinky"), 21: ("right_index", "right_pinky"),
}


def joint_evidence_matrix() -> np.ndarray:
    """(55, 33) float32: row j averages the landmarks that pin down SMPL-X joint j's rotation.

    Rows of joints the pose landmarks do not pin down (jaw, eyes, fingers) are zero: the estimator
    gives the jaw and fingers the confidence of their face and hand fits (parts.py).
    """
    out = np.zeros((55, NUM_LANDMARKS), dtype=np.float32)
    for joint, names in _JOINT_EVIDENCE.items():
        for name in names:
            out[joint, LANDMARK_NAMES.index(name)] = 1.0 / len(names)
    return out
