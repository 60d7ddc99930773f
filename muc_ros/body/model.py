"""The SMPL-X layer: parameters -> vertices, skinned joints and the 127/144-joint set.

Same model and output order as the smplx library (joints: 55 skinned, 21 read off vertices, 51 face
landmarks, then optionally 17 face-contour landmarks), written for speed: joints come straight from
the betas through a precomputed regressor; shape, expression and pose blend shapes are one product
with one constant matrix (pose correctives skipped when the file has none), kept in planar (x, y, z)
vertex order so skinning is contiguous multiply-adds; products with the constant matrices run on the
kernel measured fastest for the CPU and batch size (see fixed_matmul); the kinematic chain runs one
batched step per tree level.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Dict, Optional, Union

import numpy as np
import torch
from torch import nn

from muc_ros.body.fixed_matmul import FixedProduct
from muc_ros.body.lbs import KinematicTree, landmarks_from_faces, skin, transform_rows
from muc_ros.geometry.rotations import axis_angle_to_matrix
from muc_ros.body.model_file import (
    EXPRESSION_SPACE_DIM, SHAPE_SPACE_DIM, ModelData, read_model_file, resolve_model_path,
)
from muc_ros.body.skeleton import JOINT_NAMES, NECK_JOINT, NUM_BODY_JOINTS, NUM_HAND_JOINTS, NUM_JOINTS

log = logging.getLogger(__name__)
_said_embedded: list = []  # the embedded-model notice is logged once per process

# name -> number of axis-angle values (hands: when not using PCA)
POSE_ARGS = {
    "global_orient": 3, "body_pose": 3 * NUM_BODY_JOINTS, "jaw_pose": 3, "leye_pose": 3, "reye_pose": 3,
    "left_hand_pose": 3 * NUM_HAND_JOINTS, "right_hand_pose": 3 * NUM_HAND_JOINTS,
}


@dataclass
class BodyOutput:
    """vertices (B, V, 3) m; joints (B, 127 or 144, 3) m in smplx-library order;
    skinned_joints (B, 55, 3) m; full_pose (B, 55, 3) axis-angle radians (hand mean added)."""

    vertices: torch.Tensor
    joints: torch.Tensor
    skinned_joints: torch.Tensor
    full_pose: torch.Tensor


@dataclass
class _Posed:
    """The layer's work before the joint set: planar vertices (B, 3, V) m, posed joints before the
    translation (B, 55, 3) m, local rotations (B, 55, 3, 3), full pose (B, 55, 3) rad, transl (B, 3) m."""

    planar: torch.Tensor
    joints: torch.Tensor
    rot: torch.Tensor
    full_pose: torch.Tensor
    transl: torch.Tensor


def _neck_chain(parents: np.ndarray) -> list:
    chain, j = [], NECK_JOINT
    while j != -1:
        chain.append(j)
        j = int(parents[j])
    return chain


class BodyModel(nn.Module):
    """A SMPL-X body. Build with load_body_model(); call with axis-angle poses (see forward)."""

    def __init__(self, data: ModelData, num_betas: int = 10, num_expression: int = 10,
                 use_pca: bool = False, num_pca_comps: int = 6, flat_hand_mean: bool = True,
                 use_face_contour: bool = False, dtype: torch.dtype = torch.float32,
                 device: Union[str, torch.device] = "cpu", is_embedded: bool = False):
        super().__init__()
        if not 0 <= num_betas <= SHAPE_SPACE_DIM:
            raise ValueError(f"num_betas: got {num_betas}, expected 0..{SHAPE_SPACE_DIM}")
        if not 0 <= num_expression <= EXPRESSION_SPACE_DIM:
            raise ValueError(f"num_expression: got {num_expression}, expected 0..{EXPRESSION_SPACE_DIM}")
        self.path = data.path
        self.is_embedded = is_embedded
        self.num_betas = min(num_betas, data.betadirs.shape[2])
        self.num_expression = min(num_expression, data.exprdirs.shape[2])
        if (self.num_betas, self.num_expression) != (num_betas, num_expression):
            log.info("%s has %d shape and %d expression components; using %d and %d", data.path,
                     data.betadirs.shape[2], data.exprdirs.shape[2], self.num_betas, self.num_expression)
        self.use_pca = use_pca
        self.num_pca_comps = num_pca_comps
        self.flat_hand_mean = flat_hand_mean
        self.use_face_contour = use_face_contour
        self.joint_names = list(JOINT_NAMES)
        opts = dict(dtype=dtype, device=device)

        def buf(name: str, value, **kw) -> None:
            self.register_buffer(name, torch.as_tensor(np.ascontiguousarray(value), **(kw or opts)), persistent=False)

        dirs = np.concatenate([data.betadirs[:, :, :self.num_betas], data.exprdirs[:, :, :self.num_expression]], 2)
        self.has_posedirs = data.posedirs is not None
        blend = np.concatenate([dirs, data.posedirs], 2) if self.has_posedirs else dirs  # (V, 3, C [+ 486])
        buf("v_template", data.v_template)
        # Planar vertex order (all x, then y, then z): row k of blend_dirs is blend shape k as (3, V).
        buf("rest_planar", data.v_template.T.reshape(-1))  # (3V,)
        buf("blend_dirs", blend.transpose(2, 1, 0).reshape(blend.shape[2], -1))  # (C [+ 486], 3V)
        buf("j_template", data.j_regressor @ data.v_template)  # (J, 3)
        buf("j_shape_dirs", np.einsum("jv,vkc->cjk", data.j_regressor, dirs).reshape(dirs.shape[2], -1))  # (C, J*3)
        buf("lbs_weights", data.weights)
        longs = dict(dtype=torch.long, device=device)
        buf("faces", data.faces, **longs)
        buf("parents", data.parents, **longs)
        buf("vertex_region", data.vertex_region, **longs)
        buf("vertex_joint_ids", data.vertex_joint_ids, **longs)
        buf("lmk_face_vertices", data.faces[data.lmk_faces_idx], **longs)  # (51, 3)
        buf("lmk_bary", data.lmk_bary_coords)
        buf("dyn_lmk_face_vertices", data.faces[data.dyn_lmk_faces_idx], **longs)  # (79, 17, 3)
        buf("dyn_lmk_bary", data.dyn_lmk_bary_coords)
        buf("neck_chain", np.array(_neck_chain(data.parents)), **longs)
        for side, comps, mean in zip("lr", data.hands_components, data.hands_mean):
            if use_pca:
                if not 1 <= num_pca_comps <= comps.shape[0]:
                    raise ValueError(f"num_pca_comps: got {num_pca_comps}, expected 1..{comps.shape[0]} "
                                     f"(components in {data.path})")
                buf(f"hand_components_{side}", comps[:num_pca_comps])
            buf(f"hand_mean_{side}", np.zeros(45) if flat_hand_mean else mean)
        self._tree = KinematicTree.of(data.parents.tolist(), device)
        self.vt = None if data.vt is None else torch.as_tensor(data.vt, dtype=torch.float32)
        self.ft = None if data.ft is None else torch.as_tensor(data.ft, dtype=torch.long)
        self._pack()

    def _pack(self) -> None:
        """The products with the constant matrices, for the current device and dtype."""
        self._blend = FixedProduct(self.blend_dirs, self.rest_planar)
        self._skin = FixedProduct(self.lbs_weights.T)

    @property
    def product_kernels(self) -> Dict[str, Dict[int, str]]:
        """The kernel each constant product runs on per batch bucket so far: {'blend': {1: 'onednn'}, 'skin': ...}."""
        return {"blend": self._blend.kernels, "skin": self._skin.kernels}

    def __getstate__(self) -> dict:  # copy.deepcopy, pickle: packed copies have no storage to copy
        return {**super().__getstate__(), "_blend": None, "_skin": None}

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        self._pack()

    # ---------------------------------------------------------------- properties
    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def dtype(self) -> torch.dtype:
        return self.v_template.dtype

    @property
    def device(self) -> torch.device:
        return self.v_template.device

    @property
    def num_output_joints(self) -> int:
        return NUM_JOINTS + int(self.vertex_joint_ids.numel()) + self.lmk_bary.shape[0] + (
            self.dyn_lmk_bary.shape[1] if self.use_face_contour else 0)

    def _apply(self, fn, recurse=True):
        out = super()._apply(fn, recurse)
        self._tree = self._tree.to(self.parents.device)
        self._pack()
        return out

    # ---------------------------------------------------------------- input checks
    def _batch(self, params: Dict[str, Optional[torch.Tensor]]) -> int:
        for name, value in params.items():
            if value is not None:
                if not torch.is_tensor(value) or value.dim() < 1:
                    raise ValueError(f"{name}: got {type(value).__name__} {getattr(value, 'shape', '')}, "
                                     f"expected a tensor of shape (B, ...)")
                return int(value.shape[0])
        return 1

    def _flat(self, name: str, value: Optional[torch.Tensor], size: int, bsz: int) -> torch.Tensor:
        if value is None:
            return self.v_template.new_zeros(bsz, size)
        if value.shape[0] != bsz or value[0].numel() != size or (value.dim() == 3 and value.shape[2] != 3) \
                or value.dim() > 3:
            raise ValueError(f"{name}: got shape {tuple(value.shape)}, expected ({bsz}, {size})"
                             + (f" or ({bsz}, {size // 3}, 3)" if size % 3 == 0 and size > 3 else ""))
        return value.reshape(bsz, size).to(self.v_template)

    def _coeffs(self, name: str, value: Optional[torch.Tensor], size: int, bsz: int) -> torch.Tensor:
        if value is None:
            return self.v_template.new_zeros(bsz, size)
        if value.dim() != 2 or value.shape[0] != bsz or value.shape[1] > size:
            raise ValueError(f"{name}: got shape {tuple(value.shape)}, expected ({bsz}, {size}) "
                             f"(fewer columns are padded with zeros)")
        value = value.to(self.v_template)
        if value.shape[1] < size:
            value = torch.nn.functional.pad(value, (0, size - value.shape[1]))
        return value

    # ---------------------------------------------------------------- forward
    def forward(
        self,
        global_orient: Optional[torch.Tensor] = None,
        body_pose: Optional[torch.Tensor] = None,
        left_hand_pose: Optional[torch.Tensor] = None,
        right_hand_pose: Optional[torch.Tensor] = None,
        jaw_pose: Optional[torch.Tensor] = None,
        leye_pose: Optional[torch.Tensor] = None,
        reye_pose: Optional[torch.Tensor] = None,
        betas: Optional[torch.Tensor] = None,
        expression: Optional[torch.Tensor] = None,
        transl: Optional[torch.Tensor] = None,
    ) -> BodyOutput:
        """Pose and shape the body. Any omitted argument is zeros.

        global_orient (B,3), body_pose (B,63) or (B,21,3), jaw/leye/reye_pose (B,3): axis-angle,
        radians. left/right_hand_pose (B,45) axis-angle relative to the flat hand (plus the file's
        mean hand when flat_hand_mean=False), or (B,num_pca_comps) when use_pca. betas (B,<=NB),
        expression (B,<=NE): unitless. transl (B,3) metres.
        """
        posed = self._posed(global_orient=global_orient, body_pose=body_pose, left_hand_pose=left_hand_pose,
                            right_hand_pose=right_hand_pose, jaw_pose=jaw_pose, leye_pose=leye_pose,
                            reye_pose=reye_pose, betas=betas, expression=expression, transl=transl)
        vertices = posed.planar.transpose(1, 2).contiguous()
        skinned_joints = posed.joints + posed.transl[:, None]
        parts = [skinned_joints, vertices[:, self.vertex_joint_ids],
                 landmarks_from_faces(vertices, self.lmk_face_vertices, self.lmk_bary)]
        if self.use_face_contour:
            parts.append(self._contour_landmarks(vertices, posed.rot))
        return BodyOutput(vertices=vertices, joints=torch.cat(parts, 1), skinned_joints=skinned_joints,
                          full_pose=posed.full_pose)

    def vertices_planar(self, **params: Optional[torch.Tensor]) -> torch.Tensor:
        """Only the vertices, planar: (B, 3, V) metres, rows x, y, z (forward's vertices transposed),
        without the joints: what the SRN's surface maps read. Takes forward's arguments."""
        return self._posed(**params).planar

    def _posed(self, global_orient=None, body_pose=None, left_hand_pose=None, right_hand_pose=None, jaw_pose=None,
               leye_pose=None, reye_pose=None, betas=None, expression=None, transl=None) -> "_Posed":
        poses = dict(global_orient=global_orient, body_pose=body_pose, left_hand_pose=left_hand_pose,
                     right_hand_pose=right_hand_pose, jaw_pose=jaw_pose, leye_pose=leye_pose, reye_pose=reye_pose)
        bsz = self._batch({**poses, "betas": betas, "expression": expression, "transl": transl})
        flat = {}
        for name, value in poses.items():
            hand = name.endswith("hand_pose")
            size = self.num_pca_comps if hand and self.use_pca else POSE_ARGS[name]
            flat[name] = self._flat(name, value, size, bsz)
        for side, name in (("l", "left_hand_pose"), ("r", "right_hand_pose")):
            if self.use_pca:
                flat[name] = flat[name] @ getattr(self, f"hand_components_{side}")
            if not self.flat_hand_mean:
                flat[name] = flat[name] + getattr(self, f"hand_mean_{side}")
        full_pose = torch.cat([flat[n] for n in ("global_orient", "body_pose", "jaw_pose", "leye_pose",
                                                 "reye_pose", "left_hand_pose", "right_hand_pose")], 1)
        full_pose = full_pose.reshape(bsz, NUM_JOINTS, 3)
        coeffs = torch.cat([self._coeffs("betas", betas, self.num_betas, bsz),
                            self._coeffs("expression", expression, self.num_expression, bsz)], 1)
        trans = self._flat("transl", transl, 3, bsz)

        rot = axis_angle_to_matrix(full_pose)  # (B, J, 3, 3)
        blend_in = coeffs
        if self.has_posedirs:  # pose-corrective inputs: R - I of every non-root joint
            eye = torch.eye(3, dtype=rot.dtype, device=rot.device)
            blend_in = torch.cat([coeffs, (rot[:, 1:] - eye).reshape(bsz, -1)], 1)
        v_posed = self._blend(blend_in)  # (B, 3V)
        j_rest = self.j_template + (coeffs @ self.j_shape_dirs).reshape(bsz, NUM_JOINTS, 3)
        posed_joints, skin_r, skin_t = self._tree.transforms(rot, j_rest)
        blended = self._skin(transform_rows(skin_r, skin_t))
        planar = skin(v_posed.reshape(bsz, 3, -1), blended.reshape(bsz, 3, 4, -1), trans)
        return _Posed(planar=planar, joints=posed_joints, rot=rot, full_pose=full_pose, transl=trans)

    def _contour_landmarks(self, vertices: torch.Tensor, rot: torch.Tensor) -> torch.Tensor:
        """The 17 face-contour landmarks, chosen from a table by the head's yaw (whole-degree bins,
        0..39 for yaw 0..39 degrees, 40..78 for -1..-39), as the smplx library does. (B, 17, 3)."""
        chain = rot[:, self.neck_chain]  # (B, n, 3, 3), neck first
        rel = chain[:, 0]
        for k in range(1, chain.shape[1]):
            rel = chain[:, k] @ rel
        yaw = torch.atan2(-rel[:, 2, 0], torch.sqrt(rel[:, 0, 0] ** 2 + rel[:, 1, 0] ** 2))
        deg = torch.round(torch.clamp(-yaw * 180.0 / np.pi, max=39)).long()
        idx = torch.where(deg < 0, torch.where(deg < -39, torch.full_like(deg, 78), 39 - deg), deg)
        return landmarks_from_faces(vertices, self.dyn_lmk_face_vertices[idx], self.dyn_lmk_bary[idx])


def load_body_model(path: Optional[str] = None, gender: str = "neutral", num_betas: int = 10,
                    num_expression: int = 10, dtype: torch.dtype = torch.float32,
                    device: Union[str, torch.device] = "cpu", use_pca: bool = False,
                    num_pca_comps: int = 6, flat_hand_mean: bool = True,
                    use_face_contour: bool = False) -> BodyModel:
    """Load a SMPL-X body model.

    path: a SMPLX_{NEUTRAL,MALE,FEMALE}.npz file or a folder holding them; None -> the embedded
    procedural model (generated and cached on first use, see muc_ros.body.embedded; gender-neutral,
    logged once per process). gender picks the file in a folder. use_pca: hand poses are num_pca_comps PCA coefficients instead of 45
    axis-angle values. flat_hand_mean=True: hand poses are relative to the flat hand (the smplx
    library's default is False: relative to the file's mean hand). use_face_contour: 144 joints.
    """
    if path is None:
        from muc_ros.body.embedded import embedded_model_path

        file_path, embedded = embedded_model_path(), True
        if not _said_embedded:
            log.info("no SMPL-X model file given: using the embedded procedural body model %s (not the real "
                     "SMPL-X; pass path= a SMPLX_*.npz for that)", file_path)
            _said_embedded.append(file_path)
    else:
        file_path, embedded = resolve_model_path(str(path), gender), False
    data = read_model_file(file_path)
    return BodyModel(data, num_betas=num_betas, num_expression=num_expression, use_pca=use_pca,
                     num_pca_comps=num_pca_comps, flat_hand_mean=flat_hand_mean,
                     use_face_contour=use_face_contour, dtype=dtype, device=device, is_embedded=embedded)
