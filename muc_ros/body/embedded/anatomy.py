"""The embedded body's anatomy: rest joint positions and the tubes that make torso, head, limbs,
hands, feet, eyes and ears, each with its skinning weights and the rings its joints sit on.

Model frame as SMPL-X: metres, y up, z forward, the subject's left at +x; T-pose, palms down.
Only left-side parts are described; the right side is their mirror image.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Tuple

import numpy as np

from muc_ros.body.embedded.sweep import Tube, chain_weights, ellipse_offsets, polyline_interp, sample_positions, \
    smoothstep, tube
from muc_ros.body.skeleton import JOINT_NAMES, NUM_JOINTS, REGION_BODY, REGION_FACE, REGION_LEFT_HAND

J = {name: i for i, name in enumerate(JOINT_NAMES)}

# Part kinds (used by the shape deformations).
TORSO, HEAD, LEG, FOOT, ARM, PALM, FINGER, EYE, EAR = range(9)

FLOOR_Y = -1.185
HIP = np.array([0.075, -0.314, 0.015])
KNEE = np.array([0.098, -0.676, 0.012])
ANKLE = np.array([0.089, -1.088, -0.028])
BALL_Z = 0.095
SHOULDER = np.array([0.172, 0.232, -0.020])
ELBOW = np.array([0.435, 0.216, -0.038])
WRIST = np.array([0.696, 0.224, -0.037])
PELVIS_Y, SPINE1_Y, SPINE2_Y, SPINE3_Y, NECK_Y = -0.223, -0.109, 0.032, 0.088, 0.288
COLLAR_X, COLLAR_Y = 0.078, 0.193
HEAD_Y, JAW_Y = 0.358, 0.405
EYE_POS = np.array([0.032, 0.456, 0.0])  # z solved against the face surface
EYE_RADIUS = 0.0118

# Fingers of the left hand: (name, knuckle offset from the wrist, direction, segment lengths, radius).
FINGERS = [
    ("index", (0.088, -0.004, 0.026), (1.0, -0.02, 0.04), (0.040, 0.025, 0.022), 0.0088),
    ("middle", (0.092, -0.003, 0.007), (1.0, -0.02, 0.0), (0.045, 0.028, 0.024), 0.0092),
    ("pinky", (0.080, -0.006, -0.029), (1.0, -0.03, -0.07), (0.030, 0.020, 0.019), 0.0075),
    ("ring", (0.087, -0.004, -0.012), (1.0, -0.02, -0.035), (0.042, 0.026, 0.022), 0.0086),
    ("thumb", (0.020, -0.012, 0.030), (0.70, -0.16, 0.70), (0.036, 0.032, 0.027), 0.0105),
]


@dataclass
class Part:
    """One tube of the body plus what the builder needs to know about each of its vertices."""

    name: str
    kind: int
    side: int                      # +1 left, -1 right, 0 centre
    tube: Tube
    weights: np.ndarray            # (N, 55)
    region: np.ndarray             # (N,) REGION_*
    joint_rings: Dict[int, List[Tuple[int, float]]] = field(default_factory=dict)  # joint -> [(ring, weight)]
    atlas: Tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)  # u0, v0, u1, v1


def _axis_tube(knots: np.ndarray, count: int, segments: int, breaks, a_ref, b_ref, power=2.0,
               density=None, cap=0.3) -> Tube:
    """A tube along a polyline. knots (K, 7): arc length, centre xyz, ra_pos, ra_neg, rb."""
    s = sample_positions(knots[-1, 0], count, breaks, density)
    vals = polyline_interp(knots, s)
    off_a, off_b, phi = ellipse_offsets(vals[:, 3], vals[:, 4], vals[:, 5], segments, power)
    return tube(vals[:, :3], s, off_a, off_b, phi, a_ref, b_ref, cap)


def _vertical_knots(prof: np.ndarray) -> tuple:
    """Profile rows (y, rx, rz_front, rz_back, cz) of a tube along +y -> (start y, _axis_tube knots)."""
    y0 = prof[0, 0]
    knots = np.stack([prof[:, 0] - y0, np.zeros(len(prof)), prof[:, 0], prof[:, 4], prof[:, 2], prof[:, 3],
                      prof[:, 1]], 1)
    return y0, knots


def _ring_at(t: Tube, s_value: float) -> int:
    return int(np.argmin(np.abs(t.s - s_value)))


def torso(count: int, segments: int) -> Part:
    """Crotch to the neck, along +y. Knots: y, rx, rz_front, rz_back, cz."""
    prof = np.array([
        [-0.462, 0.050, 0.035, 0.040, 0.000],
        [-0.445, 0.105, 0.070, 0.080, 0.000],
        [-0.405, 0.150, 0.090, 0.110, 0.000],
        [-0.340, 0.172, 0.100, 0.122, -0.002],
        [-0.260, 0.168, 0.100, 0.105, 0.000],
        [-0.150, 0.150, 0.095, 0.085, 0.005],
        [-0.050, 0.142, 0.095, 0.080, 0.005],
        [0.050, 0.150, 0.102, 0.085, 0.002],
        [0.130, 0.165, 0.112, 0.090, 0.000],
        [0.200, 0.176, 0.100, 0.090, -0.008],
        [0.245, 0.168, 0.082, 0.082, -0.014],
        [0.280, 0.110, 0.062, 0.068, -0.016],
        [0.300, 0.062, 0.050, 0.055, -0.016],
        [0.340, 0.052, 0.046, 0.050, -0.012],
        [0.370, 0.030, 0.030, 0.030, -0.012],
    ])
    y0, knots = _vertical_knots(prof)
    collar_ring_y = COLLAR_Y - (COLLAR_X / SHOULDER[0]) * (SHOULDER[1] - COLLAR_Y) / (1 - COLLAR_X / SHOULDER[0])
    joints_y = [PELVIS_Y, SPINE1_Y, SPINE2_Y, SPINE3_Y, NECK_Y]
    t = _axis_tube(knots, count, segments, [y - y0 for y in joints_y + [collar_ring_y]],
                   (0, 0, 1), (1, 0, 0), power=2.3)
    v = t.vertices
    y = v[:, 1]
    w = chain_weights(y, [y0] + joints_y[1:], [J["pelvis"], J["spine1"], J["spine2"], J["spine3"], J["neck"]],
                      [0, 0.04, 0.04, 0.03, 0.03], NUM_JOINTS)
    ax = np.abs(v[:, 0])
    side_l = v[:, 0] >= 0
    # Upper lateral torso follows the collar, the deltoid area the shoulder.
    to_collar = smoothstep(ax, 0.05, 0.12) * smoothstep(y, 0.12, 0.22)
    to_shoulder = smoothstep(ax, 0.13, 0.19) * smoothstep(y, 0.15, 0.22)
    # Lower lateral torso follows the hips.
    to_hip = smoothstep(-y, 0.24, 0.36) * smoothstep(ax, 0.0, 0.06)
    for amount, left, right in ((to_collar, "left_collar", "right_collar"),
                                (to_shoulder, "left_shoulder", "right_shoulder"),
                                (to_hip, "left_hip", "right_hip")):
        w *= (1.0 - amount)[:, None]
        w[side_l, J[left]] += amount[side_l]
        w[~side_l, J[right]] += amount[~side_l]
    rings = {J[n]: [(_ring_at(t, yy - y0), 1.0)] for n, yy in zip(
        ["pelvis", "spine1", "spine2", "spine3", "neck"], joints_y)}
    alpha = COLLAR_X / SHOULDER[0]
    for collar in ("left_collar", "right_collar"):  # + alpha * the arm's shoulder ring (see arm())
        rings[J[collar]] = [(_ring_at(t, collar_ring_y - y0), 1.0 - alpha)]
    return Part("torso", TORSO, 0, t, w, np.full(len(v), REGION_BODY), rings, (0.5, 0.5, 1.0, 1.0))


HEAD_PROFILE = np.array([  # y, rx, rz_front, rz_back, cz
    [0.285, 0.050, 0.050, 0.052, -0.012],
    [0.330, 0.052, 0.052, 0.056, -0.008],
    [0.350, 0.056, 0.062, 0.060, -0.002],
    [0.364, 0.061, 0.088, 0.066, 0.000],
    [0.380, 0.066, 0.100, 0.076, 0.000],
    [0.400, 0.070, 0.104, 0.086, 0.000],
    [0.425, 0.073, 0.106, 0.095, 0.000],
    [0.450, 0.076, 0.106, 0.100, 0.000],
    [0.480, 0.077, 0.103, 0.104, 0.000],
    [0.510, 0.073, 0.094, 0.100, -0.003],
    [0.535, 0.061, 0.075, 0.086, -0.006],
    [0.553, 0.038, 0.046, 0.054, -0.008],
    [0.562, 0.012, 0.015, 0.017, -0.008],
])
HEAD_POWER = 2.25


def head_surface_z(x: float, y: float) -> float:
    """Front surface depth of the undecorated head at (x, y) (for placing the eyes)."""
    rx, rzf, cz = (np.interp(y, HEAD_PROFILE[:, 0], HEAD_PROFILE[:, c]) for c in (1, 2, 4))
    s = np.clip(abs(x) / rx, 0, 1) ** (HEAD_POWER / 2)
    return float(cz + rzf * (1 - s ** 2) ** (1 / HEAD_POWER)) if s < 1 else float(cz)


def head(count: int, segments: int) -> Part:
    y0, knots = _vertical_knots(HEAD_PROFILE)
    density = [(0.0, 0.6), (0.06, 0.8), (0.075, 1.8), (0.20, 1.8), (0.23, 0.9), (0.28, 0.8)]
    t = _axis_tube(knots, count, segments, [HEAD_Y - y0, JAW_Y - y0], (0, 0, 1), (1, 0, 0),
                   power=HEAD_POWER, density=density, cap=0.2)
    v = t.vertices
    w = chain_weights(v[:, 1], [y0, HEAD_Y], [J["neck"], J["head"]], [0, 0.025], NUM_JOINTS)
    front = (v[:, 2] - t.vertex_centre()[:, 2]) / 0.1
    jaw = smoothstep(front, 0.35, 0.75) * (1.0 - smoothstep(v[:, 1], 0.378, 0.392)) * smoothstep(v[:, 1], 0.335, 0.355)
    w *= (1.0 - jaw)[:, None]
    w[:, J["jaw"]] += jaw
    region = np.where(face_mask(v, t.vertex_centre()), REGION_FACE, REGION_BODY)
    rings = {J["head"]: [(_ring_at(t, HEAD_Y - y0), 1.0)], J["jaw"]: [(_ring_at(t, JAW_Y - y0), 1.0)]}
    return Part("head", HEAD, 0, t, w, region, rings, (0.0, 0.5, 0.5, 1.0))


def face_mask(v: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Head vertices that form the face: front of the head between the chin and the brow top."""
    dx, dz = v[:, 0] - centres[:, 0], v[:, 2] - centres[:, 2]
    ang = np.degrees(np.arctan2(np.abs(dx), dz))
    return (ang < 68) & (v[:, 1] > 0.345) & (v[:, 1] < 0.51)


def leg(count: int, segments: int) -> Part:
    pts = np.array([  # y, x, z, rx, rz_front, rz_back
        [-0.220, 0.072, 0.000, 0.060, 0.060, 0.060],
        [HIP[1], HIP[0], HIP[2], 0.082, 0.074, 0.084],
        [-0.400, 0.083, 0.010, 0.087, 0.082, 0.090],
        [-0.440, 0.085, 0.012, 0.084, 0.082, 0.086],
        [-0.560, 0.092, 0.012, 0.068, 0.068, 0.070],
        [KNEE[1], KNEE[0], KNEE[2], 0.052, 0.056, 0.052],
        [-0.760, 0.097, 0.000, 0.050, 0.048, 0.062],
        [-0.820, 0.096, -0.004, 0.050, 0.045, 0.066],
        [-0.960, 0.092, -0.016, 0.037, 0.036, 0.044],
        [ANKLE[1], ANKLE[0], ANKLE[2], 0.030, 0.032, 0.034],
        [-1.125, 0.089, -0.030, 0.022, 0.024, 0.024],
        [-1.140, 0.089, -0.030, 0.006, 0.006, 0.006],
    ])
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[:, [1, 0, 2]], axis=0), axis=1))])
    knots = np.stack([d, pts[:, 1], pts[:, 0], pts[:, 2], pts[:, 4], pts[:, 5], pts[:, 3]], 1)
    br = [d[1], d[5], d[9]]
    t = _axis_tube(knots, count, segments, br, (0, 0, 1), (1, 0, 0), power=2.1)
    w = chain_weights(t.vertex_s(), [0.0] + br, [J["pelvis"], J["left_hip"], J["left_knee"], J["left_ankle"]],
                      [0, 0.05, 0.04, 0.03], NUM_JOINTS)
    rings = {J["left_hip"]: [(_ring_at(t, br[0]), 1.0)], J["left_knee"]: [(_ring_at(t, br[1]), 1.0)],
             J["left_ankle"]: [(_ring_at(t, br[2]), 1.0)]}
    return Part("left_leg", LEG, 1, t, w, np.full(len(t.vertices), REGION_BODY), rings, (0.0, 0.0, 0.14, 0.5))


def foot(count: int, segments: int) -> Part:
    pts = np.array([  # z, x, y_half (up), x_half
        [-0.082, 0.088, 0.004, 0.004],
        [-0.074, 0.088, 0.026, 0.026],
        [-0.050, 0.089, 0.040, 0.034],
        [-0.015, 0.092, 0.050, 0.037],
        [0.040, 0.100, 0.040, 0.044],
        [BALL_Z, 0.108, 0.024, 0.049],
        [0.150, 0.114, 0.017, 0.045],
        [0.178, 0.116, 0.013, 0.036],
        [0.190, 0.116, 0.004, 0.010],
    ])
    y = FLOOR_Y + pts[:, 2]
    y[0] = FLOOR_Y + 0.03
    y[-1] = FLOOR_Y + 0.012
    cz = pts[:, 0]
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(np.stack([pts[:, 1], y, cz], 1), axis=0), axis=1))])
    knots = np.stack([d, pts[:, 1], y, cz, pts[:, 2], pts[:, 2], pts[:, 3]], 1)
    ball = float(np.interp(BALL_Z, cz, d))
    ank = float(np.interp(ANKLE[2], cz, d))
    t = _axis_tube(knots, count, segments, [ball, ank], (0, 1, 0), (1, 0, 0), power=2.6, cap=0.2)
    w = chain_weights(t.vertex_s(), [0.0, ball], [J["left_ankle"], J["left_foot"]], [0, 0.02], NUM_JOINTS)
    rings = {J["left_foot"]: [(_ring_at(t, ball), 1.0)]}
    return Part("left_foot", FOOT, 1, t, w, np.full(len(t.vertices), REGION_BODY), rings, (0.54, 0.0, 0.69, 0.25))


def arm(count: int, segments: int) -> Part:
    pts = np.array([  # x, y, z, ry_up, ry_down, rz
        [0.085, 0.235, -0.020, 0.055, 0.055, 0.058],
        [SHOULDER[0], SHOULDER[1] + 0.004, SHOULDER[2], 0.060, 0.056, 0.056],
        [0.230, 0.226, -0.025, 0.050, 0.048, 0.049],
        [0.330, 0.220, -0.032, 0.043, 0.041, 0.042],
        [ELBOW[0], ELBOW[1], ELBOW[2], 0.035, 0.034, 0.036],
        [0.500, 0.218, -0.038, 0.037, 0.036, 0.039],
        [0.610, 0.221, -0.037, 0.028, 0.027, 0.031],
        [WRIST[0], WRIST[1], WRIST[2], 0.019, 0.019, 0.027],
        [0.715, 0.224, -0.037, 0.014, 0.014, 0.020],
    ])
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[:, :3], axis=0), axis=1))])
    knots = np.stack([d, pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3], pts[:, 4], pts[:, 5]], 1)
    br = [d[1], d[4], d[7]]
    t = _axis_tube(knots, count, segments, br, (0, 1, 0), (0, 0, 1), power=2.1)
    w = chain_weights(t.vertex_s(), [0.0] + br,
                      [J["left_collar"], J["left_shoulder"], J["left_elbow"], J["left_wrist"]],
                      [0, 0.05, 0.035, 0.02], NUM_JOINTS)
    rings = {J["left_shoulder"]: [(_ring_at(t, br[0]), 1.0)],
             J["left_collar"]: [(_ring_at(t, br[0]), COLLAR_X / SHOULDER[0])],
             J["left_elbow"]: [(_ring_at(t, br[1]), 1.0)],
             J["left_wrist"]: [(_ring_at(t, br[2]), 1.0)]}
    return Part("left_arm", ARM, 1, t, w, np.full(len(t.vertices), REGION_BODY), rings, (0.28, 0.0, 0.41, 0.5))


def palm(count: int, segments: int) -> Part:
    x0 = WRIST[0] - 0.012
    pts = np.array([  # x, y, z, ry_up, ry_down, rz
        [x0, WRIST[1], WRIST[2], 0.014, 0.014, 0.018],
        [WRIST[0] + 0.006, WRIST[1], WRIST[2] + 0.001, 0.017, 0.016, 0.027],
        [WRIST[0] + 0.040, WRIST[1] - 0.002, WRIST[2] + 0.000, 0.018, 0.017, 0.039],
        [WRIST[0] + 0.080, WRIST[1] - 0.004, WRIST[2] - 0.001, 0.014, 0.012, 0.043],
        [WRIST[0] + 0.097, WRIST[1] - 0.004, WRIST[2] - 0.001, 0.010, 0.009, 0.038],
        [WRIST[0] + 0.103, WRIST[1] - 0.004, WRIST[2] - 0.001, 0.003, 0.003, 0.012],
    ])
    d = pts[:, 0] - x0
    knots = np.stack([d, pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3], pts[:, 4], pts[:, 5]], 1)
    t = _axis_tube(knots, count, segments, [], (0, 1, 0), (0, 0, 1), power=3.0, cap=0.15)
    v = t.vertices
    # Behind the wrist joint the palm tube hides in the forearm and follows it.
    w = chain_weights(t.vertex_s(), [0.0, WRIST[0] - x0], [J["left_elbow"], J["left_wrist"]], [0, 0.01],
                      NUM_JOINTS)
    # Knuckle area follows the nearest finger's first joint.
    k = smoothstep(v[:, 0], WRIST[0] + 0.070, WRIST[0] + 0.092)
    bases = np.array([WRIST[2] + f[1][2] for f in FINGERS[:4]])
    nearest = np.argmin(np.abs(v[:, 2:3] - bases[None]), axis=1)
    first = np.array([J[f"left_{f[0]}1"] for f in FINGERS[:4]])[nearest]
    w *= (1.0 - k)[:, None]
    w[np.arange(len(v)), first] += k
    return Part("left_palm", PALM, 1, t, w, np.full(len(v), REGION_LEFT_HAND), {}, (0.54, 0.25, 0.64, 0.5))


def finger(index: int, count: int, segments: int) -> Part:
    name, off, direction, lengths, radius = FINGERS[index]
    base = WRIST + np.array(off)
    dvec = np.asarray(direction, np.float64)
    dvec /= np.linalg.norm(dvec)
    # Slight droop of each further segment, as in a relaxed flat hand.
    droop = np.array([0.0, -0.04, -0.06])
    joints = [base]
    dirs = []
    for k, seg in enumerate(lengths):
        dk = dvec + np.array([0.0, droop[k], 0.0])
        dk /= np.linalg.norm(dk)
        dirs.append(dk)
        joints.append(joints[-1] + dk * seg)
    start = base - dirs[0] * (0.028 if name != "thumb" else 0.012)
    end = joints[3] + dirs[-1] * radius * 0.3
    # The last stretch ends in a rounded tip: radius falls like a quarter circle over one radius.
    tip_t = np.array([1.0, 0.55, 0.25, 0.0])
    tip_pts = [end - dirs[-1] * radius * t for t in tip_t]
    path = np.stack([start] + joints[:3] + tip_pts)
    r_scale = np.concatenate([[1.25, 1.12, 1.0, 0.93], 0.88 * np.sqrt(np.clip(1 - (1 - tip_t) ** 2, 0.03, 1))])
    r_scale *= radius
    if name == "thumb":
        r_scale[0:2] = np.array([1.7, 1.3]) * radius
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    knots = np.stack([d, path[:, 0], path[:, 1], path[:, 2], r_scale * 0.9, r_scale * 0.85, r_scale], 1)
    br = [d[1], d[2], d[3]]
    density = [(0.0, 1.0), (d[4], 1.0), (d[-1], 4.0)]
    t = _axis_tube(knots, count, segments, br, (0, 1, 0), (0, 0, 1), power=2.2, density=density, cap=0.3)
    names = [f"left_{name}{k}" for k in (1, 2, 3)]
    w = chain_weights(t.vertex_s(), [0.0] + br, [J["left_wrist"]] + [J[n] for n in names],
                      [0, 0.008, 0.005, 0.004], NUM_JOINTS)
    rings = {J[n]: [(_ring_at(t, b), 1.0)] for n, b in zip(names, br)}
    col = 0.64 + 0.072 * index
    return Part(f"left_{name}", FINGER, 1, t, w, np.full(len(t.vertices), REGION_LEFT_HAND), rings,
                (col, 0.25, col + 0.07, 0.5))


def eye(count: int, segments: int) -> Part:
    z_eye = head_surface_z(EYE_POS[0], EYE_POS[1]) - 0.017
    centre = np.array([EYE_POS[0], EYE_POS[1], z_eye])
    s = sample_positions(2 * EYE_RADIUS, count + 2, [])[1:-1]
    zz = s - EYE_RADIUS
    rad = np.sqrt(np.maximum(EYE_RADIUS ** 2 - zz ** 2, 1e-10))
    off_a, off_b, phi = ellipse_offsets(rad, rad, rad, segments)
    cs = centre[None] + np.outer(zz, [0, 0, 1])
    t = tube(cs, s, off_a, off_b, phi, (0, 1, 0), (1, 0, 0), cap=0.0)
    t.vertices[-2] = centre - [0, 0, EYE_RADIUS]
    t.vertices[-1] = centre + [0, 0, EYE_RADIUS]  # the pupil: the "left_eye" vertex joint
    w = np.zeros((len(t.vertices), NUM_JOINTS))
    w[:, J["left_eye_smplhf"]] = 1.0
    rings = {J["left_eye_smplhf"]: [(r, 1.0 / t.rings) for r in range(t.rings)]}
    return Part("left_eye", EYE, 1, t, w, np.full(len(t.vertices), REGION_FACE), rings, (0.84, 0.0, 0.92, 0.12))


def ear(count: int, segments: int) -> Part:
    y_c, z_c = 0.445, -0.012
    rx = np.interp(y_c, HEAD_PROFILE[:, 0], HEAD_PROFILE[:, 1])
    half_h, half_d, half_w = 0.029, 0.017, 0.009
    s = sample_positions(2 * half_h, count + 2, [])[1:-1]
    yy = s - half_h
    k = np.sqrt(np.maximum(1 - (yy / half_h) ** 2, 1e-6))
    off_a, off_b, phi = ellipse_offsets(half_d * k, half_d * k, half_w * k, segments)
    cs = np.stack([np.full(count, rx - 0.001), y_c + yy, np.full(count, z_c)], 1)
    t = tube(cs, s, off_a, off_b, phi, (0, 0, 1), (1, 0, 0), cap=0.3)
    w = np.zeros((len(t.vertices), NUM_JOINTS))
    w[:, J["head"]] = 1.0
    return Part("left_ear", EAR, 1, t, w, np.full(len(t.vertices), REGION_BODY), {}, (0.92, 0.0, 1.0, 0.12))
