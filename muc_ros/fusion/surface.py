"""The SRN's input: UV vertex-normal maps of a body, in the body's own frame (no root rotation).

A map stack is (N, 6, S, S): channels 0-2 the whole-body UV normal map, 3-5 the face crop, both
S x S, exactly what muc_ros.body.uv.UVNormalMapper makes from the mesh. For speed the normals are
computed only where the maps read them: at the ~1/3 of the vertices that corner a texel's
triangle, from the faces around those vertices (area-weighted, as the mapper does), instead of
for the whole mesh. Differentiable with respect to betas and expression (for L_surface).
"""

from __future__ import annotations

import numpy as np
import torch

from muc_ros.body.uv import UVNormalMapper

_MAPS = ("body", "face")


class SurfaceMaps:
    """Body layer + UV layout: parameters -> (N, 6, S, S) normal maps."""

    def __init__(self, body_model, map_size: int = 32):
        self.body_model = body_model
        self.map_size = int(map_size)
        mapper = UVNormalMapper.from_model(body_model, size=self.map_size, face_size=self.map_size)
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
        self.corner_face = torch.as_tensor(corner_sub)
        self.corner_vertex = torch.as_tensor(local[corner_vertex[keep]])
        self.num_needed = len(needed)
        self.lookup = {m: (torch.as_tensor(local[vids[m]]), getattr(mapper, f"{m}_bary").float(), getattr(mapper, f"{m}_texel"))
                       for m in _MAPS}

    def normals_maps(self, vertices: torch.Tensor) -> torch.Tensor:
        """vertices (N, V, 3) metres -> (N, 6, S, S) body and face UV normal maps."""
        tri = vertices[:, self.faces]  # (N, Fs, 3, 3)
        face_normals = torch.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0], dim=-1)
        vn = vertices.new_zeros(vertices.shape[0], self.num_needed, 3).index_add(1, self.corner_vertex,
                                                                                 face_normals[:, self.corner_face])
        vn = vn / vn.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        n, s = vertices.shape[0], self.map_size
        out = []
        for name in _MAPS:
            vids, bary, texel = self.lookup[name]
            val = (vn[:, vids] * bary.to(vn.dtype)[None, :, :, None]).sum(2)
            val = val / val.norm(dim=-1, keepdim=True).clamp_min(1e-12)
            grid = vn.new_zeros(n, s * s, 3).index_copy(1, texel, val)
            out.append(grid.transpose(1, 2).reshape(n, 3, s, s))
        return torch.cat(out, 1)

    def __call__(self, pose: torch.Tensor, betas: torch.Tensor, expression: torch.Tensor) -> torch.Tensor:
        """pose (N, 52, 3) rad (fused order), betas (N, NB), expression (N, NE) -> (N, 6, S, S)."""
        out = self.body_model(body_pose=pose[:, :21].flatten(1), left_hand_pose=pose[:, 21:36].flatten(1),
                              right_hand_pose=pose[:, 36:51].flatten(1), jaw_pose=pose[:, 51], betas=betas,
                              expression=expression)
        return self.normals_maps(out.vertices)

    def views(self, pose: torch.Tensor, betas: torch.Tensor, expression: torch.Tensor) -> torch.Tensor:
        """One fused pose (B, 52, 3) with each view's betas (B, V, NB) / expression (B, V, NE) -> (B, V, 6, S, S)."""
        b, v = betas.shape[:2]
        stack = self(pose[:, None].expand(-1, v, -1, -1).reshape(b * v, 52, 3), betas.reshape(b * v, -1),
                     expression.reshape(b * v, -1))
        return stack.reshape(b, v, 6, self.map_size, self.map_size)
