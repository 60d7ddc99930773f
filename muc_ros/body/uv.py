"""UV vertex-normal maps for the SRN: per-vertex normals of posed meshes -> (B, 3, S, S) maps.

The texel -> (triangle, barycentric) lookup is rasterised once, vectorised, at construction; a call
is then a gather and a weighted sum, batched and differentiable with respect to the vertices.
Rows run top to bottom from v = 1 to v = 0 (image convention), columns from u = 0 to u = 1.
Texels outside every UV triangle are 0.

    mapper = UVNormalMapper.from_model(model)                  # embedded / file UVs
    mapper = UVNormalMapper.from_model(model, uv_obj="smplx_uv.obj")   # official SMPL-X UVs
    maps = mapper(out.vertices)   # maps.body (B,3,64,64), maps.face (B,3,32,32), unit normals
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
import torch
from torch import nn

from muc_ros.body.skeleton import JOINT_NAMES, REGION_FACE


class UVLayoutError(ValueError):
    """A UV layout (.obj or model file) that is missing or does not fit the model."""


def read_uv_obj(path: str, num_vertices: Optional[int] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parse `vt` lines and `f` lines (v/vt or v/vt/vn, triangles or polygons, fanned) of an .obj.

    Returns vt (T, 2), faces (F, 3) vertex indices and faces_uv (F, 3) vt indices, 0-based.
    Raises UVLayoutError naming the path and what is missing or out of range.
    """
    if not os.path.isfile(path):
        raise UVLayoutError(f"UV .obj not found: {path}; expected the SMPL-X UV file (e.g. smplx_uv.obj)")
    vts, fv, ft = [], [], []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            if line.startswith("vt "):
                parts = line.split()
                vts.append((float(parts[1]), float(parts[2])))
            elif line.startswith("f "):
                corners = line.split()[1:]
                try:
                    pairs = [(int(c.split("/")[0]), int(c.split("/")[1])) for c in corners]
                except (IndexError, ValueError) as exc:
                    raise UVLayoutError(f"{path}:{lineno}: face '{line.strip()}' has no v/vt indices") from exc
                for k in range(1, len(pairs) - 1):
                    tri = (pairs[0], pairs[k], pairs[k + 1])
                    fv.append([p[0] for p in tri])
                    ft.append([p[1] for p in tri])
    if not vts or not fv:
        raise UVLayoutError(f"{path}: found {len(vts)} 'vt' lines and {len(fv)} faces with v/vt indices; expected both")
    vt = np.asarray(vts, np.float64)
    faces = np.asarray(fv, np.int64)
    faces_uv = np.asarray(ft, np.int64)
    faces = np.where(faces < 0, faces + (num_vertices or 0), faces - 1)
    faces_uv = np.where(faces_uv < 0, faces_uv + len(vt), faces_uv - 1)
    if faces_uv.min() < 0 or faces_uv.max() >= len(vt):
        raise UVLayoutError(f"{path}: a face uses vt {int(faces_uv.max()) + 1}, expected 1..{len(vt)}")
    if num_vertices is not None and (faces.min() < 0 or faces.max() >= num_vertices):
        raise UVLayoutError(f"{path}: a face uses vertex {int(faces.max()) + 1}, expected 1..{num_vertices} "
                            f"(the model's vertex count)")
    return vt, faces, faces_uv


def rasterize_uv(vt: np.ndarray, faces_uv: np.ndarray, size: int,
                 box: Sequence[float] = (0.0, 0.0, 1.0, 1.0)) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which UV triangle covers each texel centre of a size x size grid over box (u0, v0, u1, v1).

    Returns texel ids (P,) (row-major, row 0 = top = v1), triangle ids (P,) and barycentric
    coordinates (P, 3), for the P covered texels. Vectorised over triangles and texels.
    """
    u0, v0, u1, v1 = box
    tri = vt[faces_uv]  # (F, 3, 2)
    # texel coordinates: column c centre at u0 + (c + .5) du; row r centre at v1 - (r + .5) dv
    col = (tri[..., 0] - u0) / (u1 - u0) * size - 0.5
    row = (v1 - tri[..., 1]) / (v1 - v0) * size - 0.5
    pts = np.stack([col, row], -1)
    cmin = np.clip(np.ceil(col.min(1)), 0, size).astype(np.int64)
    cmax = np.clip(np.floor(col.max(1)), -1, size - 1).astype(np.int64)
    rmin = np.clip(np.ceil(row.min(1)), 0, size).astype(np.int64)
    rmax = np.clip(np.floor(row.max(1)), -1, size - 1).astype(np.int64)
    nc, nr = np.maximum(cmax - cmin + 1, 0), np.maximum(rmax - rmin + 1, 0)
    count = nc * nr
    fid = np.repeat(np.arange(len(tri)), count)
    start = np.repeat(np.cumsum(count) - count, count)
    local = np.arange(count.sum()) - start
    cc = cmin[fid] + local % np.maximum(nc[fid], 1)
    rr = rmin[fid] + local // np.maximum(nc[fid], 1)
    a, b, c = pts[fid, 0], pts[fid, 1], pts[fid, 2]
    p = np.stack([cc, rr], 1).astype(np.float64)
    v0_, v1_, v2_ = b - a, c - a, p - a
    den = v0_[:, 0] * v1_[:, 1] - v1_[:, 0] * v0_[:, 1]
    ok = np.abs(den) > 1e-12
    den = np.where(ok, den, 1.0)
    l1 = (v2_[:, 0] * v1_[:, 1] - v1_[:, 0] * v2_[:, 1]) / den
    l2 = (v0_[:, 0] * v2_[:, 1] - v2_[:, 0] * v0_[:, 1]) / den
    l0 = 1.0 - l1 - l2
    eps = 1e-9
    inside = ok & (l0 >= -eps) & (l1 >= -eps) & (l2 >= -eps)
    texel = (rr * size + cc)[inside]
    fid, bary = fid[inside], np.stack([l0, l1, l2], 1)[inside]
    texel, first = np.unique(texel, return_index=True)  # a texel on a shared edge: keep one triangle
    return texel, fid[first], bary[first]


def vertex_incidence(faces: torch.Tensor, num_vertices: int) -> torch.Tensor:
    """(V, F) sparse CSR matrix with a 1 where a vertex belongs to a face (sums face values onto
    their vertices, several times faster than index_add on the CPU)."""
    faces = faces.long()
    rows = faces.T.reshape(-1)
    cols = torch.arange(faces.shape[0], device=faces.device).repeat(3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # sparse support "in beta", invariant checks off
        coo = torch.sparse_coo_tensor(torch.stack([rows, cols]), torch.ones(rows.numel(), device=faces.device),
                                      (num_vertices, faces.shape[0]))
        return coo.coalesce().to_sparse_csr()


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor,
                   incidence: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Area-weighted unit vertex normals. vertices (B, V, 3), faces (F, 3) long -> (B, V, 3).
    incidence: vertex_incidence(faces, V), precomputed (else built here)."""
    bsz, nv = vertices.shape[:2]
    if incidence is None:
        incidence = vertex_incidence(faces, nv)
    v0, v1, v2 = (vertices[:, faces[:, k]] for k in range(3))
    fn = torch.cross(v1 - v0, v2 - v0, dim=-1)  # (B, F, 3), length = twice the area
    acc = incidence.to(fn.dtype) @ fn.transpose(0, 1).reshape(fn.shape[1], bsz * 3)  # (V, B*3)
    acc = acc.reshape(nv, bsz, 3).transpose(0, 1)
    return acc / acc.norm(dim=-1, keepdim=True).clamp_min(1e-12)


@dataclass
class UVMaps:
    """body (B, 3, S, S) and face (B, 3, Sf, Sf) unit normals in the mesh frame (0 off-chart);
    body_mask (S, S) and face_mask (Sf, Sf) bool: texels covered by the layout."""

    body: torch.Tensor
    face: torch.Tensor
    body_mask: torch.Tensor
    face_mask: torch.Tensor


class UVNormalMapper(nn.Module):
    """Vertex normals -> UV maps (whole body and a face crop).

    faces (F, 3) vertex ids and faces_uv (F, 3) ids into vt (T, 2) describe the UV layout;
    face_box (u0, v0, u1, v1) is the UV rectangle of the face crop.
    """

    def __init__(self, faces: np.ndarray, vt: np.ndarray, faces_uv: np.ndarray, face_box: Sequence[float],
                 size: int = 64, face_size: int = 32, normal_faces: Optional[np.ndarray] = None):
        super().__init__()
        self.size, self.face_size = int(size), int(face_size)
        self.face_box = tuple(float(x) for x in face_box)
        faces = np.asarray(faces, np.int64)
        self.register_buffer("normal_faces", torch.as_tensor(faces if normal_faces is None else normal_faces),
                             persistent=False)
        self.register_buffer("incidence", vertex_incidence(self.normal_faces, int(self.normal_faces.max()) + 1),
                             persistent=False)
        for name, n, box in (("body", self.size, (0.0, 0.0, 1.0, 1.0)), ("face", self.face_size, self.face_box)):
            texel, fid, bary = rasterize_uv(np.asarray(vt, np.float64), np.asarray(faces_uv, np.int64), n, box)
            mask = np.zeros(n * n, bool)
            mask[texel] = True
            self.register_buffer(f"{name}_texel", torch.as_tensor(texel), persistent=False)
            self.register_buffer(f"{name}_vids", torch.as_tensor(faces[fid]), persistent=False)
            self.register_buffer(f"{name}_bary", torch.as_tensor(bary, dtype=torch.float32), persistent=False)
            self.register_buffer(f"{name}_mask", torch.as_tensor(mask.reshape(n, n)), persistent=False)

    @classmethod
    def from_model(cls, model, uv_obj: Optional[str] = None, size: int = 64, face_size: int = 32) -> "UVNormalMapper":
        """UV layout from an official SMPL-X UV .obj (uv_obj) or from the model file's vt/ft
        (the embedded model has them). The face crop is the UV box of the face skin's triangles
        (face region minus the eyeballs) plus a 3% margin."""
        faces = model.faces.cpu().numpy()
        if uv_obj is not None:
            vt, uv_faces, faces_uv = read_uv_obj(uv_obj, model.num_vertices)
        elif model.vt is not None:
            vt, uv_faces, faces_uv = model.vt.numpy().astype(np.float64), faces, model.ft.numpy()
        else:
            raise UVLayoutError(f"{model.path} has no UV coordinates (keys 'vt'/'ft'); pass uv_obj= the SMPL-X "
                                f"UV .obj (e.g. smplx_uv.obj)")
        # Face skin: face-region vertices not driven by the eyeballs (they have UV islands of their own).
        eyes = [JOINT_NAMES.index("left_eye_smplhf"), JOINT_NAMES.index("right_eye_smplhf")]
        skin = (model.vertex_region.cpu().numpy() == REGION_FACE) & \
            ~np.isin(model.lbs_weights.argmax(1).cpu().numpy(), eyes)
        on_face = skin[uv_faces].all(1)
        if not on_face.any():
            raise UVLayoutError("no face-region triangle in the UV layout; cannot place the face crop")
        uvs = vt[faces_uv[on_face]].reshape(-1, 2)
        lo, hi = uvs.min(0), uvs.max(0)
        pad = 0.03 * (hi - lo)
        mapper = cls(uv_faces, vt, faces_uv, (lo[0] - pad[0], lo[1] - pad[1], hi[0] + pad[0], hi[1] + pad[1]),
                     size=size, face_size=face_size, normal_faces=faces)
        return mapper.to(model.device)

    def _scatter(self, normals: torch.Tensor, name: str, n: int) -> torch.Tensor:
        vids, bary = getattr(self, f"{name}_vids"), getattr(self, f"{name}_bary").to(normals.dtype)
        val = (normals[:, vids] * bary[None, :, :, None]).sum(2)  # (B, P, 3)
        val = val / val.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        out = normals.new_zeros(normals.shape[0], n * n, 3)
        out = out.index_copy(1, getattr(self, f"{name}_texel"), val)
        return out.transpose(1, 2).reshape(normals.shape[0], 3, n, n)

    def forward(self, vertices: torch.Tensor) -> UVMaps:
        """vertices (B, V, 3) metres -> UVMaps with body (B, 3, size, size), face (B, 3, face_size, face_size)."""
        if vertices.dim() != 3 or vertices.shape[-1] != 3:
            raise ValueError(f"vertices: got shape {tuple(vertices.shape)}, expected (B, V, 3)")
        if vertices.shape[1] != self.incidence.shape[0]:
            raise ValueError(f"vertices: got {vertices.shape[1]} per mesh, expected {self.incidence.shape[0]} "
                             f"(the mesh this mapper was built for)")
        normals = vertex_normals(vertices, self.normal_faces, self.incidence)
        return UVMaps(body=self._scatter(normals, "body", self.size),
                      face=self._scatter(normals, "face", self.face_size),
                      body_mask=self.body_mask, face_mask=self.face_mask)
