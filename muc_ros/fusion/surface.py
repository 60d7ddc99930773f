"""The SRN's input: UV vertex-normal maps of a body, in the body's own frame (no root rotation).

A map stack is (N, 6, S, S): channels 0-2 the whole-body UV normal map, 3-5 the face crop, both
S x S, exactly what muc_ros.body.uv.UVNormalMapper makes from the mesh. For speed the normals are
computed only where the maps read them: at the ~1/3 of the vertices that corner a texel's
triangle, from the faces around those vertices (area-weighted, as the mapper does), instead of
for the whole mesh; both sums (faces -> vertex normals, corner normals -> texels) are sparse
matrix products over a vertex-major planar (vertices, 3 N) layout. Differentiable with respect to
betas and expression (for L_surface).
"""

from __future__ import annotations

import warnings
from typing import Optional

import numpy as np
import torch

from muc_ros.body.uv import UVNormalMapper

_MAPS = ("body", "face")
#: bodies per body-layer call: 16 maps 64 views ~12 % faster per view than 8 or 32 (planar path, 1 thread)
BODY_CHUNK = 16


def _csr(rows: np.ndarray, cols: np.ndarray, values: np.ndarray, shape) -> torch.Tensor:
    """A float32 CSR matrix; repeated (row, col) entries are summed."""
    coo = torch.sparse_coo_tensor(torch.as_tensor(np.stack([rows, cols])), torch.as_tensor(values, dtype=torch.float32),
                                  shape).coalesce()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
        return coo.to_sparse_csr()


def _unit_planes(x: torch.Tensor, n: int) -> torch.Tensor:
    """x (R, 3 n): n vectors per row as x, y, z planes, each scaled to unit length (zero stays zero)."""
    planes = x.view(x.shape[0], 3, n)
    return (planes / planes.square().sum(1, keepdim=True).sqrt().clamp_min(1e-12)).view(x.shape[0], 3 * n)


class SurfaceMaps:
    """Body layer + UV layout: parameters -> (N, 6, S, S) normal maps."""

    def __init__(self, body_model, map_size: int = 32):
        self.body_model = body_model
        self.map_size = s = int(map_size)
        mapper = UVNormalMapper.from_model(body_model, size=s, face_size=s)
        faces = body_model.faces.cpu().numpy().astype(np.int64)
        vids = {m: getattr(mapper, f"{m}_vids").cpu().numpy() for m in _MAPS}
        needed = np.unique(np.concatenate([v.reshape(-1) for v in vids.values()]))  # (U,)
        local = np.full(body_model.num_vertices, -1, np.int64)
        local[needed] = np.arange(len(needed))
        # the corners of the faces around the needed vertices: (face in the subset, needed vertex)
        corner_face = np.repeat(np.arange(len(faces)), 3)
        corner_vertex = faces.reshape(-1)
        keep = local[corner_vertex] >= 0
        sub_faces, corner_sub = np.unique(corner_face[keep], return_inverse=True)
        self.faces = torch.as_tensor(faces[sub_faces])  # (Fs, 3) full-mesh vertex ids
        self._corners = [self.faces[:, k].contiguous() for k in range(3)]  # 3 x (Fs,): first, second, third
        # (U, Fs): vertex normal = sum of the (area-weighted) normals of the faces around it
        self._vertex_sum = _csr(local[corner_vertex[keep]], corner_sub, np.ones(len(corner_sub)),
                                (len(needed), len(sub_faces)))
        # (2 S S, U): texel value = barycentric mix of its triangle's corner normals; rows are the
        # cells of the body map then the face map, uncovered cells stay zero
        rows, cols, bary = [], [], []
        for k, name in enumerate(_MAPS):
            texel = getattr(mapper, f"{name}_texel").cpu().numpy()
            rows.append(np.repeat(k * s * s + texel, 3))
            cols.append(local[vids[name]].reshape(-1))
            bary.append(getattr(mapper, f"{name}_bary").float().cpu().numpy().reshape(-1))
        self._texel_mix = _csr(np.concatenate(rows), np.concatenate(cols), np.concatenate(bary),
                               (len(_MAPS) * s * s, len(needed)))

    def normals_maps(self, vertices: torch.Tensor) -> torch.Tensor:
        """vertices (N, V, 3) metres -> (N, 6, S, S) body and face UV normal maps."""
        return self.planar_normals_maps(vertices.transpose(1, 2))

    def planar_normals_maps(self, planar: torch.Tensor) -> torch.Tensor:
        """planar vertices (N, 3, V) metres (BodyModel.vertices_planar) -> (N, 6, S, S) normal maps.

        Works on rows of x, y, z planes: (vertices, 3 N) gathered once per corner, every cross
        product and length a contiguous multiply-add over 3 N columns."""
        n, s = planar.shape[0], self.map_size
        by_vertex = planar.permute(2, 1, 0).reshape(-1, 3 * n)  # (V, 3 N): x of every body, then y, then z
        a, b, c = (by_vertex.index_select(0, corner) for corner in self._corners)  # (Fs, 3 N) each
        (x1, y1, z1), (x2, y2, z2) = (b - a).split(n, 1), (c - a).split(n, 1)
        face_normals = torch.cat([y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2], 1)  # (Fs, 3 N)
        vn = _unit_planes(self._vertex_sum @ face_normals, n)  # (U, 3 N)
        val = _unit_planes(self._texel_mix @ vn, n)  # (2 S S, 3 N)
        return val.reshape(len(_MAPS), s * s, 3, n).permute(3, 0, 2, 1).reshape(n, 3 * len(_MAPS), s, s)

    def __call__(self, pose: torch.Tensor, betas: torch.Tensor, expression: torch.Tensor) -> torch.Tensor:
        """pose (N, 52, 3) rad (fused order), betas (N, NB), expression (N, NE) -> (N, 6, S, S)."""
        chunks = []
        for i in range(0, max(len(pose), 1), BODY_CHUNK):
            p, b, e = pose[i:i + BODY_CHUNK], betas[i:i + BODY_CHUNK], expression[i:i + BODY_CHUNK]
            planar = self.body_model.vertices_planar(
                body_pose=p[:, :21].flatten(1), left_hand_pose=p[:, 21:36].flatten(1),
                right_hand_pose=p[:, 36:51].flatten(1), jaw_pose=p[:, 51], betas=b, expression=e)
            chunks.append(self.planar_normals_maps(planar))
        return torch.cat(chunks)

    def views(self, pose: torch.Tensor, betas: torch.Tensor, expression: torch.Tensor,
              mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """One fused pose (B, 52, 3) with each view's betas (B, V, NB) / expression (B, V, NE) -> (B, V, 6, S, S).

        mask (B, V) bool: maps only for the True views, zeros for the others (padding)."""
        b, v = betas.shape[:2]
        pose, betas, expression = (pose[:, None].expand(-1, v, -1, -1).reshape(b * v, 52, 3),
                                   betas.reshape(b * v, -1), expression.reshape(b * v, -1))
        if mask is None:
            stack = self(pose, betas, expression)
        else:
            idx = mask.reshape(-1).nonzero().squeeze(1)
            valid = self(pose[idx], betas[idx], expression[idx])
            stack = valid.new_zeros((b * v,) + valid.shape[1:]).index_copy(0, idx, valid)
        return stack.reshape(b, v, 6, self.map_size, self.map_size)
