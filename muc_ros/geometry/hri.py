"""An SMPL-X body in ROS4HRI terms (REP-155): the body_<id> frame and the human_description joint states.

Axes. SMPL-X's canonical body looks along +z with +y up and +x to its left; REP-155's body frame has
x forward, y left, z up (REP-103). M below maps REP body coordinates to SMPL-X ones, so a rotation R
of SMPL-X expressed in REP axes is M^T R M, and the body frame's axes in the camera frame are the
columns of R_global M.

Frame. body_<id> sits at the mid point of the hips (REP-155) with that orientation; its parent is
the frame the body is expressed in (the reference camera's optical frame).

Joints. /humans/bodies/<id>/joint_states follows ros4hri/human_description's URDF (human-tpl.xacro):
1-DoF waist (pitch), head roll / yaw / pitch, per arm shoulder yaw / pitch / roll and elbow, per leg
hip yaw / pitch / roll and knee, all named `<joint>_<id>`, radians. Its rest pose stands with the
arms down, SMPL-X's with the arms out (T-pose), hence the arm offset C below. Rotations SMPL-X has
and the URDF has not (spine twist beyond the waist pitch, collar and wrist) cannot be shown and
are left out: joint states are an approximation for robot_state_publisher, the SMPL-X parameters on
fused_body stay the exact output.
"""

from __future__ import annotations

import math
from typing import List, Sequence, Tuple

import numpy as np

from muc_ros.geometry.rotations import axis_angle_to_matrix_np, matrix_to_quaternion_np

#: REP body coordinates -> SMPL-X canonical coordinates (x forward = SMPL z, y left = SMPL x, z up = SMPL y)
M = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])

# SMPL-X joint indices (muc_ros.body.skeleton.JOINT_NAMES); body_pose[k - 1] is joint k
PELVIS, L_HIP, R_HIP, SPINE1, L_KNEE, R_KNEE, SPINE2, SPINE3 = 0, 1, 2, 3, 4, 5, 6, 9
NECK, L_COLLAR, R_COLLAR, HEAD, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW = 12, 13, 14, 15, 16, 17, 18, 19
_X, _Y, _Z = 0, 1, 2


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def body_frame(root: np.ndarray, hips_mid: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """(rotation (3, 3), origin (3,)) of body_<id> in the body's frame: REP axes at the hips' mid point.

    root (3, 3): the global orientation as a matrix; hips_mid (3,) metres, the posed mid point of the hips."""
    return np.asarray(root, np.float64) @ M, np.asarray(hips_mid, np.float64)


def hips_mid_point(root: np.ndarray, transl: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """The posed mid point of the hips (3,), metres, from the global orientation matrix `root` (3, 3) and the
    rest joints `rest` (3, 3): pelvis, left and right hip for the body's betas. The hips are children of
    the root: posed = R (J - J_pelvis) + J_pelvis + t."""
    rest = np.asarray(rest, np.float64)
    mid = 0.5 * (rest[1] + rest[2])
    return np.asarray(root, np.float64) @ (mid - rest[0]) + rest[0] + np.asarray(transl, np.float64)


def quaternion_wxyz(rotation: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z) of a rotation matrix (the project's order)."""
    return matrix_to_quaternion_np(rotation)


def euler_intrinsic(rotation: np.ndarray, axes: Tuple[int, int, int]) -> Tuple[float, float, float]:
    """(a1, a2, a3), radians, with rotation = R_axes[0](a1) R_axes[1](a2) R_axes[2](a3) (rotating axes).

    Tait-Bryan (three different axes) or proper Euler (first = last). At the gimbal lock the last
    angle is 0 and the first takes the whole rotation about the common axis."""
    r = np.asarray(rotation, np.float64)
    i, j, last = axes
    s = 1.0 if (j - i) % 3 == 1 else -1.0  # parity of the axis order
    if i == last:  # proper Euler i-j-i; k is the remaining axis
        k = 3 - i - j
        a2 = math.acos(max(-1.0, min(1.0, r[i, i])))
        if abs(math.sin(a2)) > 1e-9:
            return math.atan2(r[j, i], -s * r[k, i]), a2, math.atan2(r[i, j], s * r[i, k])
    else:
        a2 = math.asin(max(-1.0, min(1.0, s * r[i, last])))
        if abs(math.cos(a2)) > 1e-9:
            return math.atan2(-s * r[j, last], r[last, last]), a2, math.atan2(-s * r[i, j], r[i, i])
    first = r @ _rot(j, -a2)  # gimbal lock: a3 = 0, so R_i(a1) = R R_j(a2)^T
    j1, k1 = (i + 1) % 3, (i + 2) % 3
    return math.atan2(first[k1, j1], first[j1, j1]), a2, 0.0


def twist(rotation: np.ndarray, axis: int) -> float:
    """The angle (radians, in (-pi, pi]) of the rotation's twist about a coordinate axis (swing-twist).

    With the quaternion (w, v) taken with w >= 0, the twist is 2 atan2(v_axis, w); as w = sqrt(1 + tr R) / 2
    and v = vee(R - R^T) / (4 w), that is 2 atan2(vee(R - R^T)_axis, 1 + tr R), straight from the matrix."""
    r = np.asarray(rotation, np.float64)
    i, j = [(2, 1), (0, 2), (1, 0)][axis]
    return 2.0 * math.atan2(r[i, j] - r[j, i], 1.0 + np.trace(r))


def _rep(local: np.ndarray, *joints: int) -> np.ndarray:
    """Product of the joints' local rotations (parent to child), in REP axes; local (21, 3, 3) = body_pose's."""
    r = np.eye(3)
    for joint in joints:
        r = r @ local[joint - 1]
    return M.T @ r @ M


#: the left arm's rest offset: human_description's arm hangs along -z, SMPL-X's points to the left (+y)
ARM_REST = _rot(_X, math.pi / 2)
#: left-right mirror (y -> -y): D R D is the mirror image of rotation R; the right arm is decomposed
#: as the mirror of a left one, so that both sides read the same angles for a symmetric pose
MIRROR = np.diag([1.0, -1.0, 1.0])


def human_joint_names(body_id: str) -> List[str]:
    """The joint names of human_description for body `body_id`, in the order human_joint_positions gives."""
    names = ["waist", "r_head", "y_head", "p_head"]
    for side in ("l", "r"):
        names += [f"{side}_y_shoulder", f"{side}_p_shoulder", f"{side}_r_shoulder", f"{side}_elbow"]
    for side in ("l", "r"):
        names += [f"{side}_y_hip", f"{side}_p_hip", f"{side}_r_hip", f"{side}_knee"]
    return [f"{name}_{body_id}" for name in names]


def human_joint_positions(body_pose: Sequence[float]) -> np.ndarray:
    """(20,) joint angles, radians, of human_description for an SMPL-X body_pose ((21, 3) or (63,)
    axis-angle, radians), in the order of human_joint_names. Each URDF joint turns about a signed
    coordinate axis of its link (the xacro's <axis>, mirrored for the right side), hence the signs."""
    pose = axis_angle_to_matrix_np(np.asarray(body_pose, np.float64).reshape(21, 3))  # one call for the 21 joints
    out = [twist(_rep(pose, SPINE1, SPINE2, SPINE3), _Y)]             # waist: axis +y
    a_r, a_y, a_p = euler_intrinsic(_rep(pose, NECK, HEAD), (_X, _Z, _Y))
    out += [a_r, a_y, -a_p]                                            # head: +x, +z, -y
    for side, collar, shoulder, elbow in ((1, L_COLLAR, L_SHOULDER, L_ELBOW), (-1, R_COLLAR, R_SHOULDER, R_ELBOW)):
        mirror = np.eye(3) if side == 1 else MIRROR
        upper = mirror @ _rep(pose, collar, shoulder) @ mirror @ ARM_REST  # a left arm, URDF rest
        a1, a2, a3 = euler_intrinsic(upper, (_Z, _X, _Z))                # = Rz(-yaw) Rx(pitch) Rz(roll)
        forearm = ARM_REST.T @ mirror @ _rep(pose, elbow) @ mirror @ ARM_REST  # in the upper arm link's axes
        out += [-a1, a2, a3, -twist(forearm, _Y)]                          # elbow: axis -y
    for reflect, hip, knee in ((1, L_HIP, L_KNEE), (-1, R_HIP, R_KNEE)):
        a1, a2, a3 = euler_intrinsic(_rep(pose, hip), (_Z, _X, _Y))
        out += [-a1, reflect * a2, -a3, -twist(_rep(pose, knee), _Y)]  # hip: -z, r x, -y; knee -y
    return np.array(out)
