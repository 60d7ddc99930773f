"""Assemble the embedded body model and write it as a SMPL-X-format .npz.

Steps: build the tubes (anatomy.py), mirror the left ones, size the torso so the model has exactly
10,475 vertices, carve the face (face.py), derive shape blendshapes as finite differences of
parametric deformations (height, girth, shoulders, hips, legs, belly, arms, head, chest, neck),
regress joints as ring centroids, place the 21 SMPL-X vertex-joint ids, and lay out the UV atlas.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List

import numpy as np

from muc_ros.body.embedded import anatomy as A
from muc_ros.body.embedded import face as F
from muc_ros.body.embedded.sweep import Tube, mirror_x, smoothstep
from muc_ros.body.skeleton import (
    JOINT_NAMES, NUM_JOINTS, NUM_POSE_FEATURES, PARENTS, REGION_FACE, REGION_LEFT_HAND, REGION_RIGHT_HAND,
    VERTEX_JOINTS,
)

NUM_VERTICES = 10475
NUM_SHAPE = 10
NUM_EXPRESSION = 10

# Ring and segment counts per part (the torso's are solved to hit NUM_VERTICES).
RES = dict(head=(48, 56), leg=(36, 20), foot=(16, 16), arm=(36, 18), palm=(12, 16), finger=(11, 8),
           eye=(8, 10), ear=(8, 8))


def _mirror_joint(j: int) -> int:
    name = JOINT_NAMES[j]
    if name.startswith("left_"):
        return JOINT_NAMES.index("right_" + name[5:])
    if name.startswith("right_"):
        return JOINT_NAMES.index("left_" + name[6:])
    return j


MIRROR = np.array([_mirror_joint(j) for j in range(NUM_JOINTS)])


def _mirror_part(p: A.Part) -> A.Part:
    u0, v0, u1, v1 = p.atlas
    atlas = (u0, v0, u1, v1)
    if p.kind in (A.LEG, A.ARM):
        atlas = (u1, v0, 2 * u1 - u0, v1)
    elif p.kind in (A.PALM, A.FINGER):
        atlas = (u0, v0 - 0.25, u1, v1 - 0.25)
    elif p.kind == A.FOOT:
        atlas = (u0 + 0.15, v0, u1 + 0.15, v1)
    elif p.kind in (A.EYE, A.EAR):
        atlas = (u0, v0 + 0.13, u1, v1 + 0.13)
    w = np.zeros_like(p.weights)
    w[:, MIRROR] = p.weights
    region = np.where(p.region == REGION_LEFT_HAND, REGION_RIGHT_HAND, p.region)
    rings = {int(MIRROR[j]): r for j, r in p.joint_rings.items()}
    return A.Part(p.name.replace("left_", "right_"), p.kind, -p.side, mirror_x(p.tube), w, region, rings, atlas)


def _parts(torso_rings: int, torso_segments: int, head_rings: int, leg_rings: int) -> List[A.Part]:
    left = [A.leg(leg_rings, RES["leg"][1]), A.foot(*RES["foot"]), A.arm(*RES["arm"]), A.palm(*RES["palm"])]
    left += [A.finger(i, *RES["finger"]) for i in range(5)]
    left += [A.eye(*RES["eye"]), A.ear(*RES["ear"])]
    return [A.torso(torso_rings, torso_segments), A.head(head_rings, RES["head"][1])] + left + \
        [_mirror_part(p) for p in left]


def _resolution() -> tuple:
    """(torso rings, torso segments, head rings, leg rings) that make NUM_VERTICES vertices: the
    head and leg ring counts move a little from RES until the torso's ring grid fits the rest."""
    (hr, hs), (lr, ls) = RES["head"], RES["leg"]
    others = sum(len(p.tube.vertices) for p in _parts(40, 40, hr, lr)) - (40 * 40 + 2) - hr * hs - 2 * lr * ls
    for dh in (0, -1, 1, -2, 2, -3, 3):
        for dl in (0, -1, 1, -2, 2):
            need = NUM_VERTICES - others - (hr + dh) * hs - 2 * (lr + dl) * ls - 2
            for segs in range(48, 37, -1):
                if need % segs == 0 and 50 <= need // segs <= 100:
                    return need // segs, segs, hr + dh, lr + dl
    raise RuntimeError(f"no torso resolution gives {NUM_VERTICES} vertices")


@dataclass
class Assembly:
    vertices: np.ndarray   # (V, 3) neutral rest shape, face relief included
    centres: np.ndarray    # (V, 3) ring centre of each vertex
    kind: np.ndarray       # (V,) part kind
    side: np.ndarray       # (V,) +1 / -1 / 0
    faces: np.ndarray
    uv: np.ndarray
    faces_uv: np.ndarray
    weights: np.ndarray
    region: np.ndarray
    regressor: np.ndarray  # (55, V)
    part_of: np.ndarray    # (V,) index into parts
    parts: List[A.Part]
    offsets: List[int]


def assemble() -> Assembly:
    parts = _parts(*_resolution())
    verts, cents, kinds, sides, faces, uvs, fuv, ws, regs, part_of = [], [], [], [], [], [], [], [], [], []
    regressor_rows: Dict[int, list] = {}
    offsets, vo, uo = [], 0, 0
    for pi, p in enumerate(parts):
        t: Tube = p.tube
        n = len(t.vertices)
        offsets.append(vo)
        verts.append(t.vertices)
        cents.append(t.vertex_centre())
        kinds.append(np.full(n, p.kind))
        sides.append(np.full(n, p.side))
        part_of.append(np.full(n, pi))
        faces.append(t.faces + vo)
        u0, v0, u1, v1 = p.atlas
        m = 0.004
        uvs.append(np.stack([u0 + m + t.uv[:, 0] * (u1 - u0 - 2 * m), v0 + m + t.uv[:, 1] * (v1 - v0 - 2 * m)], 1))
        fuv.append(t.faces_uv + uo)
        ws.append(p.weights)
        regs.append(p.region)
        for j, rings in p.joint_rings.items():
            for r, wt in rings:
                regressor_rows.setdefault(j, []).append((vo + t.ring_ids(r), wt))
        vo += n
        uo += len(t.uv)
    v = np.concatenate(verts)
    reg = np.zeros((NUM_JOINTS, len(v)))
    for j, entries in regressor_rows.items():
        for ids, wt in entries:
            reg[j, ids] += wt / len(ids)
    missing = [JOINT_NAMES[j] for j in range(NUM_JOINTS) if abs(reg[j].sum() - 1.0) > 1e-9]
    if missing:
        raise RuntimeError(f"joint regressor rows do not sum to 1 for {missing}")
    asm = Assembly(vertices=v, centres=np.concatenate(cents), kind=np.concatenate(kinds),
                   side=np.concatenate(sides), faces=np.concatenate(faces), uv=np.concatenate(uvs),
                   faces_uv=np.concatenate(fuv), weights=np.concatenate(ws), region=np.concatenate(regs),
                   regressor=reg, part_of=np.concatenate(part_of), parts=parts, offsets=offsets)
    head = asm.kind == A.HEAD
    n, _ = F.outward(asm.vertices[head], asm.centres[head])
    asm.vertices[head] += F.relief(asm.vertices[head], asm.centres[head])[:, None] * n
    return asm


# ------------------------------------------------------------------------------ shape space
def deform(asm: Assembly, p: np.ndarray) -> np.ndarray:
    """Neutral vertices under shape parameters p (10,): height, girth, shoulder width, hip width,
    leg length, belly, arm length, head size, chest depth, neck length (unit = one step)."""
    stature, girth, shoulder, hip, leg_len, belly, arm_len, head_size, chest, neck = p
    v = asm.vertices.copy()
    c = asm.centres.copy()
    k, side = asm.kind, asm.side
    y = asm.vertices[:, 1]
    # Limb lengths (along the limb, radii kept).
    arm = k == A.ARM
    xs = A.SHOULDER[0]
    rel = np.abs(v[:, 0]) - xs
    stretch = arm & (rel > 0)
    grow = 0.06 * arm_len
    v[stretch, 0] += side[stretch] * rel[stretch] * grow
    c[stretch, 0] += side[stretch] * (np.abs(c[stretch, 0]) - xs).clip(0) * grow
    hand = (k == A.PALM) | (k == A.FINGER)
    dx_wrist = (A.WRIST[0] - xs) * grow
    v[hand, 0] += side[hand] * dx_wrist
    c[hand, 0] += side[hand] * dx_wrist
    legs = k == A.LEG
    rel_y = v[:, 1] - A.HIP[1]
    below = legs & (rel_y < 0)
    lgrow = 0.06 * leg_len
    v[below, 1] += rel_y[below] * lgrow
    c[below, 1] += (c[below, 1] - A.HIP[1]).clip(max=0) * lgrow
    feet = k == A.FOOT
    v[feet, 1] += (A.ANKLE[1] - A.HIP[1]) * lgrow
    c[feet, 1] += (A.ANKLE[1] - A.HIP[1]) * lgrow
    # Girth: radial scaling about each ring centre.
    gain = np.select([k == A.TORSO, k == A.LEG, k == A.ARM, k == A.HEAD],
                     [0.11, 0.10, 0.09, 0.06 * (1 - smoothstep(y, 0.33, 0.36))], 0.03)
    gain = np.where((k == A.EYE) | (k == A.EAR), 0.0, gain)
    v = c + (v - c) * (1.0 + girth * gain)[:, None]
    torso = k == A.TORSO
    front = np.clip((v[:, 2] - c[:, 2]) / 0.1, 0, 1) ** 2
    v[torso, 2] += (0.020 * belly * np.exp(-0.5 * ((y - (-0.06)) / 0.08) ** 2) * front)[torso]
    v[torso, 2] += (0.012 * chest * np.exp(-0.5 * ((y - 0.12) / 0.06) ** 2) * front)[torso]
    # Widths: torso bands scale in x, attached limbs move sideways.
    hipband = np.exp(-0.5 * ((y - (-0.34)) / 0.08) ** 2)
    shoulderband = smoothstep(y, 0.05, 0.2) * (1 - smoothstep(y, 0.27, 0.31))
    v[torso, 0] *= (1.0 + 0.07 * hip * hipband + 0.07 * shoulder * shoulderband)[torso]
    lower = legs | feet
    v[lower, 0] += side[lower] * 0.010 * hip
    upper = arm | hand
    v[upper, 0] += side[upper] * 0.014 * shoulder
    # Neck length and head size.
    top = (k == A.HEAD) | (k == A.EYE) | (k == A.EAR)
    v[torso, 1] += (0.02 * neck * smoothstep(y, 0.26, 0.34))[torso]
    v[top, 1] += 0.02 * neck
    hc = np.array([0.0, 0.43 + 0.02 * neck, 0.0])
    hw = np.where(top, np.where(k == A.HEAD, smoothstep(y, 0.30, 0.36), 1.0), 0.0)
    v += (v - hc) * (0.05 * head_size * hw)[:, None]
    # Height: uniform scale about the pelvis.
    origin = np.array([0.0, A.PELVIS_Y, 0.0])
    return origin + (v - origin) * (1.0 + 0.04 * stature)


# beta k -> shape parameters (height also carries some mass, mass some belly, as in real bodies)
BETA_MIX = np.eye(NUM_SHAPE)
BETA_MIX[0, 1] = 0.25
BETA_MIX[1, 5] = 0.6


def shape_dirs(asm: Assembly) -> np.ndarray:
    """(V, 3, 10) offsets per unit beta: finite differences of deform()."""
    base = deform(asm, np.zeros(NUM_SHAPE))
    return np.stack([deform(asm, BETA_MIX[b]) - base for b in range(NUM_SHAPE)], -1)


# ------------------------------------------------------------------------------ hands
def hand_pca(side: int) -> tuple:
    """(45, 45) orthonormal hand components (rows) and (45,) mean pose for one hand.

    The first components are synergies (fist, thumb opposition, spread, point, hook); the rest
    complete the basis. The mean is a relaxed, slightly curled hand."""
    palm_n = np.array([0.0, -1.0, 0.0])
    flex = np.zeros((15, 3))
    for f, (name, _, d, _, _) in enumerate(A.FINGERS):
        d = np.array(d) * np.array([side, 1, 1])
        ax = np.cross(d / np.linalg.norm(d), palm_n)
        flex[3 * f:3 * f + 3] = ax / np.linalg.norm(ax)
    spread = np.zeros((15, 3))
    spread_sign = {"index": 1, "middle": 0, "pinky": -1.5, "ring": -0.6, "thumb": 1.5}
    for f, (name, *_rest) in enumerate(A.FINGERS):
        spread[3 * f, 1] = -side * spread_sign[name]
    thumb = slice(12, 15)
    syn = []
    fist = flex.copy()
    syn.append(fist)
    opp = np.zeros((15, 3))
    opp[thumb] = flex[thumb]
    opp[12] += np.array([side * 0.5, 0.0, 0.0])
    syn.append(opp)
    syn.append(spread)
    point = flex.copy()
    point[0:3] *= -1.0
    syn.append(point)
    hook = flex.copy()
    hook[0::3] *= 0.2
    syn.append(hook)
    basis = []
    for s in [x.reshape(-1) for x in syn] + list(np.eye(45)):
        for b in basis:
            s = s - (s @ b) * b
        if np.linalg.norm(s) > 1e-6:
            basis.append(s / np.linalg.norm(s))
    comps = np.stack(basis[:45])
    mean = (flex * np.array([[0.25], [0.2], [0.15]] * 5)).reshape(-1)
    mean[36:45] = (flex[12:15] * 0.1).reshape(-1)
    return comps, mean


# ------------------------------------------------------------------------------ landmarks
def _ray_hits(origins: np.ndarray, dirs: np.ndarray, tri: np.ndarray) -> tuple:
    """Farthest hit of each horizontal ray (dir y = 0) with triangles (T, 3, 3), Moller-Trumbore
    on the triangles whose height range holds the ray. Returns (L,) triangle index and (L, 3)
    barycentric coordinates; a ray that misses raises."""
    ylo, yhi = tri[:, :, 1].min(1), tri[:, :, 1].max(1)
    idx = np.zeros(len(origins), np.int64)
    bary = np.zeros((len(origins), 3))
    for r, (o, d) in enumerate(zip(origins, dirs)):
        cand = np.nonzero((ylo <= o[1]) & (yhi >= o[1]))[0]
        tr = tri[cand]
        e1, e2 = tr[:, 1] - tr[:, 0], tr[:, 2] - tr[:, 0]
        p = np.cross(d, e2)
        det = (e1 * p).sum(-1)
        det = np.where(np.abs(det) < 1e-14, 1e-14, det)
        s = o - tr[:, 0]
        u = (s * p).sum(-1) / det
        q = np.cross(s, e1)
        w = (q @ d) / det
        t = (e2 * q).sum(-1) / det
        ok = (u >= -1e-9) & (w >= -1e-9) & (u + w <= 1 + 1e-9) & (t > 0)
        if not ok.any():
            raise RuntimeError(f"landmark ray from {o} along {d} missed the head surface")
        best = np.nonzero(ok)[0][np.argmax(t[ok])]
        idx[r] = cand[best]
        bary[r] = (1 - u[best] - w[best], u[best], w[best])
    return idx, bary


def landmarks(asm: Assembly) -> tuple:
    """Static (51,) face ids + (51,3) bary; dynamic (79,17) ids + (79,17,3) bary, on head faces."""
    head_part = [i for i, p in enumerate(asm.parts) if p.kind == A.HEAD][0]
    fmask = asm.part_of[asm.faces[:, 0]] == head_part
    fids = np.nonzero(fmask)[0]
    tri = asm.vertices[asm.faces[fids]]
    xy = F.static_landmarks()
    org = np.stack([xy[:, 0], xy[:, 1], np.zeros(len(xy))], 1)
    dirs = np.tile([0.0, 0.0, 1.0], (len(xy), 1))
    sid, sbary = _ray_hits(org, dirs, tri)
    az, height = F.contour_azimuths()
    org = np.stack([np.zeros(az.size), height.reshape(-1), np.zeros(az.size)], 1)
    dirs = np.stack([np.sin(az.reshape(-1)), np.zeros(az.size), np.cos(az.reshape(-1))], 1)
    did, dbary = _ray_hits(org, dirs, tri)
    return fids[sid], sbary, fids[did].reshape(az.shape), dbary.reshape(az.shape + (3,))


# ------------------------------------------------------------------------------ vertex ids
def semantic_vertices(asm: Assembly, v: np.ndarray) -> Dict[str, int]:
    """Index of the vertex that plays each SMPL-X vertex joint (nose tip, pupils, ears, toes,
    heels, fingertips) in the assembled mesh."""
    out: Dict[str, int] = {}
    by_name = {p.name: (i, p) for i, p in enumerate(asm.parts)}
    hi, hp = by_name["head"]
    hv = np.arange(asm.offsets[hi], asm.offsets[hi] + len(hp.tube.vertices))
    out["nose"] = int(hv[np.argmax(v[hv, 2] - 10 * np.abs(v[hv, 0]))])
    for side, sgn in (("left", 1), ("right", -1)):
        ei, ep = by_name[f"{side}_eye"]
        out[f"{side}_eye"] = asm.offsets[ei] + len(ep.tube.vertices) - 1
        ri, rp = by_name[f"{side}_ear"]
        rv = np.arange(asm.offsets[ri], asm.offsets[ri] + len(rp.tube.vertices))
        out[f"{side}_ear"] = int(rv[np.argmax(sgn * v[rv, 0] + 0.2 * v[rv, 1])])
        fi, fp = by_name[f"{side}_foot"]
        fv = np.arange(asm.offsets[fi], asm.offsets[fi] + len(fp.tube.vertices))
        low = fv[v[fv, 1] < A.FLOOR_Y + 0.012]
        front = fv[v[fv, 2] > v[fv, 2].max() - 0.03]
        out[f"{side}_big_toe"] = int(front[np.argmin(sgn * v[front, 0] - 0.3 * v[front, 2])])
        out[f"{side}_small_toe"] = int(front[np.argmax(sgn * v[front, 0] + 0.3 * v[front, 2])])
        out[f"{side}_heel"] = int(low[np.argmin(v[low, 2])])
        for name, *_ in A.FINGERS:
            gi, gp = by_name[f"{side}_{name}"]
            out[f"{side}_{name}"] = asm.offsets[gi] + len(gp.tube.vertices) - 1
    return out


def vertex_permutation(n: int, placements: Dict[int, int]) -> np.ndarray:
    """new -> old index order that moves vertex old to position new for each {new: old}."""
    perm = np.arange(n)
    pos = np.arange(n)
    for new, old in placements.items():
        p = pos[old]
        a, b = perm[new], perm[p]
        perm[new], perm[p] = b, a
        pos[b], pos[a] = new, p
    return perm


# ------------------------------------------------------------------------------ the file
def build_arrays() -> Dict[str, np.ndarray]:
    """All arrays of the embedded SMPLX-format file (float64 geometry, int64 indices)."""
    asm = assemble()
    v_template = deform(asm, np.zeros(NUM_SHAPE))
    dirs = np.concatenate([shape_dirs(asm), np.zeros((len(v_template), 3, NUM_EXPRESSION))], 2)
    head = asm.kind == A.HEAD
    dirs[head, :, NUM_SHAPE:] = F.expression_dirs(asm.vertices[head], asm.centres[head],
                                                  asm.region[head] == REGION_FACE)
    lmk_idx, lmk_bary, dyn_idx, dyn_bary = landmarks(asm)
    sem = semantic_vertices(asm, v_template)
    perm = vertex_permutation(len(v_template), {vid: sem[name] for name, vid in VERTEX_JOINTS})
    inv = np.argsort(perm)
    faces = inv[asm.faces]
    lc, rc = hand_pca(1), hand_pca(-1)
    kintree = np.stack([np.array(PARENTS), np.arange(NUM_JOINTS)]).astype(np.int64)
    return {
        "v_template": v_template[perm],
        "f": faces.astype(np.int64),
        "shapedirs": dirs[perm],
        "posedirs": np.zeros((len(v_template), 3, NUM_POSE_FEATURES), np.float32),
        "J_regressor": asm.regressor[:, perm],
        "weights": asm.weights[perm],
        "kintree_table": kintree,
        "hands_componentsl": lc[0], "hands_meanl": lc[1],
        "hands_componentsr": rc[0], "hands_meanr": rc[1],
        "lmk_faces_idx": lmk_idx.astype(np.int64), "lmk_bary_coords": lmk_bary,
        "dynamic_lmk_faces_idx": dyn_idx.astype(np.int64), "dynamic_lmk_bary_coords": dyn_bary,
        "vertex_region": asm.region[perm].astype(np.int64),
        "vertex_joint_ids": np.array([vid for _, vid in VERTEX_JOINTS], np.int64),
        "vt": asm.uv, "ft": asm.faces_uv.astype(np.int64),
    }
