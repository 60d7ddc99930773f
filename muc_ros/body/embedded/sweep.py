"""Swept tubes: the mesh primitive of the embedded body (numpy only).

A tube is a ring of S vertices at each of R centres along a path, closed by one cap vertex at each
end. Every ring knows its centre and its arc-length position, which the body builder uses for
skinning weights, joint regressors (a joint = the centroid of its ring) and shape deformations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np


def smoothstep(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    t = np.clip((np.asarray(x, dtype=np.float64) - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def sample_positions(total: float, count: int, breaks: Sequence[float],
                     density: Optional[Sequence] = None) -> np.ndarray:
    """`count` sorted arc-length positions in [0, total] that include every value in `breaks`.

    The rest are spread evenly inside the gaps between breaks; density is an optional list of
    (position, relative density) knots that crowd rings where detail is needed. (count,)
    """
    fixed = np.unique(np.concatenate([[0.0, total], np.asarray(breaks, np.float64)]))
    free = count - len(fixed)
    if free < 0:
        raise ValueError(f"sample_positions: {count} rings cannot hold {len(fixed)} fixed positions")
    grid = np.linspace(0.0, total, 2001)
    dens = np.ones_like(grid) if density is None else np.interp(grid, *np.asarray(density, np.float64).T)
    warped = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(grid))])
    wf = np.interp(fixed, grid, warped)
    gaps = np.diff(wf)
    share = gaps / gaps.sum() * free
    n = np.floor(share).astype(int)
    for k in np.argsort(-(share - n))[: free - n.sum()]:
        n[k] += 1
    out = [fixed[:1]]
    for k in range(len(gaps)):
        inner_w = wf[k] + gaps[k] * (np.arange(1, n[k] + 1) / (n[k] + 1))
        out.append(np.interp(inner_w, warped, grid))
        out.append(fixed[k + 1:k + 2])
    return np.concatenate(out)


def polyline_interp(knots: np.ndarray, s: np.ndarray) -> np.ndarray:
    """knots (K, 1 + D): arc-length then D values -> (len(s), D) linear interpolation."""
    return np.stack([np.interp(s, knots[:, 0], knots[:, d]) for d in range(1, knots.shape[1])], 1)


def sgnpow(x: np.ndarray, p: float) -> np.ndarray:
    return np.sign(x) * np.abs(x) ** p


@dataclass
class Tube:
    vertices: np.ndarray      # (R*S + 2, 3), ring-major, then start cap, end cap
    faces: np.ndarray         # (M, 3) local vertex indices, outward-facing
    uv: np.ndarray            # (R*(S+1) + 2, 2) local chart coordinates in [0, 1]
    faces_uv: np.ndarray      # (M, 3) indices into uv
    centres: np.ndarray       # (R, 3) ring centres
    s: np.ndarray             # (R,) arc-length position of each ring
    segments: int
    phi: np.ndarray           # (S,) ring angle of each column

    @property
    def rings(self) -> int:
        return len(self.s)

    def ring_ids(self, r: int) -> np.ndarray:
        return np.arange(r * self.segments, (r + 1) * self.segments)

    def vertex_ring(self) -> np.ndarray:
        """(N,) ring index per vertex (caps: first / last ring)."""
        rid = np.repeat(np.arange(self.rings), self.segments)
        return np.concatenate([rid, [0, self.rings - 1]])

    def vertex_s(self) -> np.ndarray:
        return self.s[self.vertex_ring()]

    def vertex_centre(self) -> np.ndarray:
        return self.centres[self.vertex_ring()]


def tube(centres: np.ndarray, s: np.ndarray, off_a: np.ndarray, off_b: np.ndarray, phi: np.ndarray,
         a_ref: Sequence[float], b_ref: Sequence[float], cap: float = 0.3) -> Tube:
    """Build a tube. centres (R,3); off_a, off_b (R,S) ring offsets along the frame axes a and b,
    which are a_ref and b_ref made orthogonal to the path; phi (S,) the ring angles (for UVs).
    cap: how far (as a fraction of the end ring's mean radius) the cap vertices stick out."""
    centres = np.asarray(centres, np.float64)
    nr, ns = off_a.shape
    tang = np.gradient(centres, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    a = np.asarray(a_ref, np.float64)[None] - (tang @ np.asarray(a_ref, np.float64))[:, None] * tang
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.asarray(b_ref, np.float64)[None]
    b = b - (b * tang).sum(1, keepdims=True) * tang - (b * a).sum(1, keepdims=True) * a
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    ring = centres[:, None] + off_a[..., None] * a[:, None] + off_b[..., None] * b[:, None]
    r0 = np.hypot(off_a[0], off_b[0]).mean()
    r1 = np.hypot(off_a[-1], off_b[-1]).mean()
    caps = np.stack([centres[0] - tang[0] * cap * r0, centres[-1] + tang[-1] * cap * r1])
    vertices = np.concatenate([ring.reshape(-1, 3), caps])

    i, k = np.meshgrid(np.arange(nr - 1), np.arange(ns), indexing="ij")
    k1 = (k + 1) % ns
    v00, v01 = i * ns + k, i * ns + k1
    v10, v11 = (i + 1) * ns + k, (i + 1) * ns + k1
    quads = np.stack([v00, v10, v11, v01], -1).reshape(-1, 4)
    c0, c1 = nr * ns, nr * ns + 1
    kk = np.arange(ns)
    faces = np.concatenate([
        quads[:, [0, 1, 2]], quads[:, [0, 2, 3]],
        np.stack([np.full(ns, c0), kk, (kk + 1) % ns], 1),
        np.stack([np.full(ns, c1), (nr - 1) * ns + (kk + 1) % ns, (nr - 1) * ns + kk], 1),
    ])
    # UVs: S + 1 columns so the seam gets its own texture coordinates.
    w = ns + 1
    u00, u01 = i * w + k, i * w + k + 1
    u10, u11 = (i + 1) * w + k, (i + 1) * w + k + 1
    uquads = np.stack([u00, u10, u11, u01], -1).reshape(-1, 4)
    uc0, uc1 = nr * w, nr * w + 1
    faces_uv = np.concatenate([
        uquads[:, [0, 1, 2]], uquads[:, [0, 2, 3]],
        np.stack([np.full(ns, uc0), kk, kk + 1], 1),
        np.stack([np.full(ns, uc1), (nr - 1) * w + kk + 1, (nr - 1) * w + kk], 1),
    ])
    vv = (np.arange(nr) + 1.0) / (nr + 1.0)
    uu = np.arange(w) / ns
    uv = np.concatenate([np.stack(np.meshgrid(uu, vv), -1).reshape(-1, 2), [[0.5, 0.0], [0.5, 1.0]]])
    # Outward orientation: face normals should point away from their ring centre.
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ring_of = np.concatenate([np.repeat(np.arange(nr), ns), [0, nr - 1]])
    out_dir = tri.mean(1) - centres[ring_of[faces[:, 0]]]
    if (normal * out_dir).sum() < 0:
        faces = faces[:, [0, 2, 1]]
        faces_uv = faces_uv[:, [0, 2, 1]]
    return Tube(vertices=vertices, faces=faces, uv=uv, faces_uv=faces_uv, centres=centres, s=s,
                segments=ns, phi=phi)


def ellipse_offsets(ra_pos: np.ndarray, ra_neg: np.ndarray, rb: np.ndarray, segments: int,
                    power: float = 2.0, phase: float = np.pi) -> tuple:
    """Ring offsets of a (super)ellipse per ring: half-axis ra_pos on the +a side, ra_neg on the -a
    side, rb along b. power 2 = ellipse, larger = boxier. Column 0 sits at angle `phase` (pi puts
    the UV seam on the -a side). Returns off_a, off_b (R,S) and phi (S,)."""
    phi = phase + 2.0 * np.pi * np.arange(segments) / segments
    c, s = np.cos(phi), np.sin(phi)
    e = 2.0 / power
    ra = np.where(c[None] >= 0, np.asarray(ra_pos)[:, None], np.asarray(ra_neg)[:, None])
    return ra * sgnpow(c, e)[None], np.asarray(rb)[:, None] * sgnpow(s, e)[None], phi


def mirror_x(t: Tube) -> Tube:
    """The same tube mirrored to the other side (x -> -x), faces re-oriented."""
    flip = np.array([-1.0, 1.0, 1.0])
    return Tube(vertices=t.vertices * flip, faces=t.faces[:, [0, 2, 1]], uv=t.uv.copy(),
                faces_uv=t.faces_uv[:, [0, 2, 1]], centres=t.centres * flip, s=t.s.copy(),
                segments=t.segments, phi=t.phi)


def chain_weights(s: np.ndarray, breaks: Sequence[float], joints: Sequence[int], half: Sequence[float],
                  num_joints: int) -> np.ndarray:
    """Skinning weights along a chain: the stretch after breaks[k] follows joints[k]; around each
    break the weight passes smoothly to the next joint over +-half[k]. (len(s), num_joints)."""
    w = np.zeros((len(s), num_joints))
    alphas = [np.ones(len(s))] + [smoothstep(s, b - h, b + h) for b, h in zip(breaks[1:], half[1:])]
    alphas.append(np.zeros(len(s)))
    for k, j in enumerate(joints):
        w[:, j] += alphas[k] - alphas[k + 1]
    return w
