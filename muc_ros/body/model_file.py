"""Reading and validating SMPL-X model files (SMPLX_{NEUTRAL,MALE,FEMALE}.npz).

The arrays and their shapes are the official ones (V = 10,475 vertices, F = 20,908 faces, J = 55):
v_template (V,3), f (F,3), shapedirs (V,3,S) with betas in [:300] and expression in [300:400] when
S >= 400 (else betas [:10] and expression [10:20], as the smplx library reads short files),
posedirs (V,3,486), J_regressor (J,V), weights (V,J), kintree_table (2,J),
hands_components{l,r} (>=1,45), hands_mean{l,r} (45,), lmk_faces_idx (51,), lmk_bary_coords (51,3),
dynamic_lmk_faces_idx (79,17), dynamic_lmk_bary_coords (79,17,3).
Optional keys written by the embedded model: vertex_region (V,), vertex_joint_ids (21,),
vt (T,2), ft (F,3).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

import numpy as np

from muc_ros.body.skeleton import (
    HEAD_JOINTS, JOINT_NAMES, LEFT_HAND_JOINTS, MIN_VERTICES, NUM_CONTOUR_LANDMARKS, NUM_JOINTS,
    NUM_POSE_FEATURES, NUM_STATIC_LANDMARKS, REGION_BODY, REGION_FACE, REGION_LEFT_HAND,
    REGION_RIGHT_HAND, RIGHT_HAND_JOINTS, VERTEX_JOINTS,
)

GENDERS = ("neutral", "male", "female")
SHAPE_SPACE_DIM = 300
EXPRESSION_SPACE_DIM = 100
NUM_DYNAMIC_BINS = 79


class ModelFileError(ValueError):
    """A model file that is missing, unreadable or has arrays of the wrong shape."""


def expected_file_names() -> str:
    return ", ".join(f"SMPLX_{g.upper()}.npz" for g in GENDERS)


def resolve_model_path(path: str, gender: str) -> str:
    """A file path, or a folder holding SMPLX_<GENDER>.npz (directly or in smplx/) -> the .npz path."""
    if gender not in GENDERS:
        raise ValueError(f"gender: got {gender!r}, expected one of {', '.join(GENDERS)}")
    name = f"SMPLX_{gender.upper()}.npz"
    if os.path.isdir(path):
        for candidate in (os.path.join(path, name), os.path.join(path, "smplx", name)):
            if os.path.isfile(candidate):
                return candidate
        raise ModelFileError(
            f"SMPL-X model folder {path} holds no {name} (looked in {path} and {os.path.join(path, 'smplx')}); "
            f"expected one of {expected_file_names()}")
    if not os.path.isfile(path):
        raise ModelFileError(
            f"SMPL-X model file not found: {path}; expected a .npz file named like {expected_file_names()} "
            f"or a folder holding them")
    if path.endswith(".pkl"):
        raise ModelFileError(
            f"{path}: .pkl SMPL-X files need chumpy, which does not run on Python 3.11; "
            f"use the .npz release ({expected_file_names()})")
    return path


@dataclass
class ModelData:
    """The validated arrays of one model file (numpy; float64 geometry, int64 indices)."""

    path: str
    v_template: np.ndarray          # (V, 3) metres
    faces: np.ndarray               # (F, 3) int64
    betadirs: np.ndarray            # (V, 3, NB) metres per unit beta
    exprdirs: np.ndarray            # (V, 3, NE) metres per unit expression coefficient
    posedirs: Optional[np.ndarray]  # (V, 3, 486) or None when all zero
    j_regressor: np.ndarray         # (J, V)
    weights: np.ndarray             # (V, J)
    parents: np.ndarray             # (J,) int64, -1 at the root
    hands_components: Tuple[np.ndarray, np.ndarray]  # left, right (K, 45)
    hands_mean: Tuple[np.ndarray, np.ndarray]        # left, right (45,)
    lmk_faces_idx: np.ndarray       # (51,) int64
    lmk_bary_coords: np.ndarray     # (51, 3)
    dyn_lmk_faces_idx: np.ndarray   # (79, 17) int64
    dyn_lmk_bary_coords: np.ndarray  # (79, 17, 3)
    vertex_joint_ids: np.ndarray    # (21,) int64
    vertex_region: np.ndarray       # (V,) int64, REGION_*
    vt: Optional[np.ndarray]        # (T, 2) UV coordinates or None
    ft: Optional[np.ndarray]        # (F, 3) int64 indices into vt or None

    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])


class _Reader:
    """Key access with messages that name the file, the key, what was found and what was expected."""

    def __init__(self, path: str, arrays: Dict[str, np.ndarray]):
        self.path = path
        self.arrays = arrays

    def get(self, key: str, shape: Tuple, dtype=np.float64, optional: bool = False) -> Optional[np.ndarray]:
        """shape uses None for 'any size' and -1 for 'at least 1'."""
        want = "(" + ", ".join("N" if s in (None, -1) else str(s) for s in shape) + ")"
        if key not in self.arrays:
            if optional:
                return None
            raise ModelFileError(f"{self.path}: missing key '{key}', expected an array of shape {want}")
        arr = np.asarray(self.arrays[key])
        ok = arr.ndim == len(shape) and all(s is None or (s == -1 and g >= 1) or s == g
                                            for s, g in zip(shape, arr.shape))
        if not ok:
            raise ModelFileError(f"{self.path}: key '{key}' has shape {tuple(arr.shape)}, expected {want}")
        return arr.astype(dtype)


def derive_regions(weights: np.ndarray, v_template: np.ndarray, j_rest: np.ndarray) -> np.ndarray:
    """Region labels for files that carry none: hands = vertices driven mostly by finger joints,
    face = head-driven vertices in front of the head joint, below the brow top. (V,) int64."""
    main = weights.argmax(axis=1)
    region = np.full(len(main), REGION_BODY, np.int64)
    hand_w_l = weights[:, LEFT_HAND_JOINTS].sum(1)
    hand_w_r = weights[:, RIGHT_HAND_JOINTS].sum(1)
    region[hand_w_l > 0.5] = REGION_LEFT_HAND
    region[hand_w_r > 0.5] = REGION_RIGHT_HAND
    head = j_rest[JOINT_NAMES.index("head")]
    head_w = weights[:, HEAD_JOINTS].sum(1)
    front = v_template[:, 2] > head[2] + 0.02
    in_band = v_template[:, 1] < head[1] + 0.16
    region[(head_w > 0.5) & front & in_band & (main != JOINT_NAMES.index("neck"))] = REGION_FACE
    return region


def read_model_file(path: str) -> ModelData:
    """Load and validate one SMPL-X .npz file. Raises ModelFileError with key, got and expected."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ModelFileError(
            f"{path}: not a readable .npz file ({exc}); expected one of {expected_file_names()}") from exc
    r = _Reader(path, arrays)
    v_template = r.get("v_template", (None, 3))
    nv = v_template.shape[0]
    faces = r.get("f", (None, 3), np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= nv):
        raise ModelFileError(f"{path}: key 'f' indexes vertex {int(faces.max())}, expected indices in [0, {nv})")
    shapedirs = r.get("shapedirs", (nv, 3, -1))
    if shapedirs.shape[2] >= SHAPE_SPACE_DIM + EXPRESSION_SPACE_DIM:
        betadirs = shapedirs[:, :, :SHAPE_SPACE_DIM]
        exprdirs = shapedirs[:, :, SHAPE_SPACE_DIM:SHAPE_SPACE_DIM + EXPRESSION_SPACE_DIM]
    else:
        betadirs = shapedirs[:, :, :10]
        exprdirs = shapedirs[:, :, 10:20]
    posedirs = r.get("posedirs", (nv, 3, NUM_POSE_FEATURES))
    j_regressor = r.get("J_regressor", (NUM_JOINTS, nv))
    weights = r.get("weights", (nv, NUM_JOINTS))
    kintree = r.get("kintree_table", (2, NUM_JOINTS), np.int64)
    parents = kintree[0].copy()
    parents[0] = -1
    if np.any(parents[1:] < 0) or np.any(parents[1:] >= np.arange(1, NUM_JOINTS)):
        raise ModelFileError(f"{path}: key 'kintree_table' row 0 is not a tree with parents before children")
    comps = tuple(r.get(f"hands_components{s}", (-1, 45)) for s in "lr")
    means = tuple(r.get(f"hands_mean{s}", (45,)) for s in "lr")
    lmk_faces_idx = r.get("lmk_faces_idx", (NUM_STATIC_LANDMARKS,), np.int64)
    lmk_bary = r.get("lmk_bary_coords", (NUM_STATIC_LANDMARKS, 3))
    dyn_idx = r.get("dynamic_lmk_faces_idx", (NUM_DYNAMIC_BINS, NUM_CONTOUR_LANDMARKS), np.int64)
    dyn_bary = r.get("dynamic_lmk_bary_coords", (NUM_DYNAMIC_BINS, NUM_CONTOUR_LANDMARKS, 3))
    for key, idx in (("lmk_faces_idx", lmk_faces_idx), ("dynamic_lmk_faces_idx", dyn_idx)):
        if idx.min() < 0 or idx.max() >= len(faces):
            raise ModelFileError(
                f"{path}: key '{key}' indexes face {int(idx.max())}, expected indices in [0, {len(faces)})")
    vj = r.get("vertex_joint_ids", (len(VERTEX_JOINTS),), np.int64, optional=True)
    if vj is None:
        if nv < MIN_VERTICES:
            raise ModelFileError(
                f"{path}: {nv} vertices and no key 'vertex_joint_ids'; the SMPL-X vertex ids of the 21 "
                f"extra joints need at least {MIN_VERTICES} vertices")
        vj = np.array([i for _, i in VERTEX_JOINTS], np.int64)
    region = r.get("vertex_region", (nv,), np.int64, optional=True)
    if region is None:
        region = derive_regions(weights, v_template, j_regressor @ v_template)
    vt = r.get("vt", (None, 2), optional=True)
    ft = r.get("ft", (len(faces), 3), np.int64, optional=True)
    if (vt is None) != (ft is None):
        raise ModelFileError(f"{path}: keys 'vt' and 'ft' come together; found only one of them")
    return ModelData(
        path=path, v_template=v_template, faces=faces, betadirs=betadirs, exprdirs=exprdirs,
        posedirs=posedirs if np.any(posedirs) else None, j_regressor=j_regressor, weights=weights,
        parents=parents, hands_components=comps, hands_mean=means, lmk_faces_idx=lmk_faces_idx,
        lmk_bary_coords=lmk_bary, dyn_lmk_faces_idx=dyn_idx, dyn_lmk_bary_coords=dyn_bary,
        vertex_joint_ids=vj, vertex_region=region, vt=vt, ft=ft)
