"""A calibrated reference from several views' 2D landmarks: triangulation robust to left/right swaps.

Used only to *score* the uncalibrated fusion on real footage (`muc-ros eval --real`); the fusion
never sees a calibration. Inputs per camera: the landmarks' undistorted normalised image
coordinates (x/z, y/z; geometry.calibration.undistort_points), a weight per landmark (the
detector's visibility) and the camera's pose. Every point is triangulated by weighted DLT (linear
least squares on the projection equations, Hartley & Zisserman 12.2).

A single-view detector swaps the person's left and right in some frames (MediaPipe does so in a
quarter of the frames of one camera of ../shared/real), which would corrupt a plain triangulation.
So `triangulate_frame` tries every left/right labelling of the cameras (2^C, a labelling and its
complement give the same points with the sides exchanged: the one with fewer swapped cameras is
kept), takes the one with the lowest median reprojection error of the limb landmarks, then leaves
out a camera whose landmarks do not reproject (the detector followed someone else) while at least
three remain, and finally drops per point the camera that disagrees most when three or more saw it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

#: a point is kept when it reprojects within this many pixels (median over its cameras)
POINT_TOLERANCE_PX = 30.0
#: a camera whose limb landmarks reproject worse than this (median, pixels) is left out
CAMERA_TOLERANCE_PX = 60.0
MIN_WEIGHT = 0.3


@dataclass
class FrameReference:
    """The triangulated points of one frame.

    points (N, 3) world metres; valid (N,) bool (seen by two cameras or more and reprojecting
    within POINT_TOLERANCE_PX); error_px (N,) median reprojection error; swapped: the cameras whose
    left and right labels were exchanged; left_out: cameras not used (no detection, or another
    person)."""

    points: np.ndarray
    valid: np.ndarray
    error_px: np.ndarray
    swapped: List[str] = field(default_factory=list)
    left_out: List[str] = field(default_factory=list)


def triangulate(rays: np.ndarray, camera_T_world: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted DLT of N points from C cameras.

    rays (C, N, 2) normalised coordinates; camera_T_world (C, 4, 4) (or (C, 3, 4)); weights (C, N)
    >= 0 (0: the camera did not see the point). Returns (N, 3); points with fewer than two weighted
    cameras come back as NaN."""
    proj = np.asarray(camera_T_world, np.float64)[:, :3, :4]  # (C, 3, 4)
    x, y = rays[..., 0:1], rays[..., 1:2]  # (C, N, 1)
    rows_x = x * proj[:, None, 2] - proj[:, None, 0]  # (C, N, 4)
    rows_y = y * proj[:, None, 2] - proj[:, None, 1]
    w = np.asarray(weights, np.float64)[..., None]
    a = np.concatenate([rows_x * w, rows_y * w], 0).transpose(1, 0, 2)  # (N, 2C, 4)
    _, _, vh = np.linalg.svd(a)
    h = vh[:, -1]  # (N, 4)
    points = h[:, :3] / np.where(np.abs(h[:, 3:]) < 1e-12, np.nan, h[:, 3:])
    enough = (np.asarray(weights) > 0).sum(0) >= 2
    points[~enough] = np.nan
    return points


def reprojection_px(points: np.ndarray, rays: np.ndarray, camera_T_world: np.ndarray, focal_px: np.ndarray
                    ) -> np.ndarray:
    """(C, N) distance in pixels (focal length x normalised distance) between each camera's ray and
    the projection of points (N, 3); inf behind a camera or for NaN points."""
    m = np.asarray(camera_T_world, np.float64)
    cam = np.einsum("cij,nj->cni", m[:, :3, :3], points) + m[:, None, :3, 3]  # (C, N, 3)
    z = cam[..., 2:3]
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.linalg.norm(cam[..., :2] / z - rays, axis=-1) * np.asarray(focal_px)[:, None]
    return np.where((z[..., 0] > 1e-6) & np.isfinite(err), err, np.inf)


def _median_error(err: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(C, N) errors -> (N,) median over the cameras that saw each point (inf where none)."""
    masked = np.where(weights > 0, np.minimum(err, 1e9), np.nan)
    seen = (weights > 0).any(0)
    out = np.full(err.shape[1], np.inf)
    out[seen] = np.nanmedian(masked[:, seen], 0)
    return out


def _camera_error(err: np.ndarray, weights: np.ndarray) -> float:
    """Median reprojection error (pixels) of one camera over the points it saw (inf: none)."""
    seen = weights > 0
    return float(np.median(err[seen])) if seen.any() else float("inf")


def triangulate_frame(rays: Sequence[Optional[np.ndarray]], weights: Sequence[Optional[np.ndarray]],
                      camera_T_world: np.ndarray, focal_px: np.ndarray, camera_ids: Sequence[str],
                      mirror: np.ndarray, limb_points: np.ndarray) -> FrameReference:
    """One frame's reference (module docstring).

    rays[c] (N, 2) normalised coordinates of camera c's landmarks, or None (nothing detected);
    weights[c] (N,) visibility in [0, 1]; camera_T_world (C, 4, 4); focal_px (C,); mirror (N,) the
    landmark index of each landmark's other-side twin; limb_points: the landmark indices that
    decide the labelling and the camera checks."""
    num = len(mirror)
    seen = [c for c, r in enumerate(rays) if r is not None]
    left_out = [camera_ids[c] for c in range(len(rays)) if rays[c] is None]
    nan = np.full((num, 3), np.nan)
    if len(seen) < 2:
        return FrameReference(nan, np.zeros(num, bool), np.full(num, np.inf), [], list(camera_ids))

    def solve(cams: List[int], swap: Sequence[bool]):
        r = np.stack([rays[c][mirror] if s else rays[c] for c, s in zip(cams, swap)])
        w = np.stack([weights[c][mirror] if s else weights[c] for c, s in zip(cams, swap)])
        w = np.where(w >= MIN_WEIGHT, w, 0.0)
        pts = triangulate(r, camera_T_world[cams], w)
        err = reprojection_px(pts, r, camera_T_world[cams], focal_px[cams])
        return pts, err, w

    def labelling(cams: List[int]):
        best = None
        for swap in itertools.product((False, True), repeat=len(cams)):
            if sum(swap) * 2 > len(cams) or (sum(swap) * 2 == len(cams) and swap[0]):
                continue  # the complement of a labelling already tried
            pts, err, w = solve(cams, swap)
            cost = float(np.median(_median_error(err, w)[limb_points]))
            if best is None or cost < best[0]:
                best = (cost, swap)
        return best[1]

    cams = list(seen)
    swap = labelling(cams)
    while len(cams) >= 3:
        pts, err, w = solve(cams, swap)
        per_camera = np.array([_camera_error(err[k, limb_points], w[k, limb_points]) for k in range(len(cams))])
        worst = int(np.argmax(per_camera))
        if per_camera[worst] <= CAMERA_TOLERANCE_PX:
            break
        left_out.append(camera_ids[cams[worst]])
        del cams[worst]
        swap = labelling(cams)
    pts, err, w = solve(cams, swap)
    # per point: with three or more cameras, leave out the one that disagrees most if it is off
    for n in range(num):
        seen_n = np.flatnonzero(w[:, n] > 0)
        if len(seen_n) >= 3:
            k = seen_n[np.argmax(err[seen_n, n])]
            if err[k, n] > POINT_TOLERANCE_PX:
                w[k, n] = 0.0
    r = np.stack([rays[c][mirror] if s else rays[c] for c, s in zip(cams, swap)])
    pts = triangulate(r, camera_T_world[cams], w)
    error = _median_error(reprojection_px(pts, r, camera_T_world[cams], focal_px[cams]), w)
    valid = np.isfinite(pts).all(1) & (error <= POINT_TOLERANCE_PX)
    return FrameReference(points=pts, valid=valid, error_px=error,
                          swapped=[camera_ids[c] for c, s in zip(cams, swap) if s], left_out=sorted(left_out))
