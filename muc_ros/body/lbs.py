"""Linear blend skinning as a few tensor functions (shapes named on every argument).

B = batch, V = vertices, J = joints (55), C = shape + expression coefficients.
Rotations are axis-angle in radians; lengths in metres.
"""

from __future__ import annotations

from typing import Sequence, Tuple, Union

import torch

from muc_ros.body.skeleton import kinematic_levels


class KinematicTree:
    """A joint tree laid out for chaining transforms one batched step per depth.

    parents: parent of each joint, -1 for a root; levels: joint indices per depth (level 0 = the
    roots), as skeleton.kinematic_levels gives. Joints are kept in level order, so each level's
    parents are a gather from the level before it and its global transforms one batched 4x4 product.
    """

    def __init__(self, parents: Sequence[int], levels: Sequence[Sequence[int]],
                 device: Union[str, torch.device] = "cpu"):
        parents, levels = [int(p) for p in parents], [[int(j) for j in lv] for lv in levels]
        self._spec = (parents, levels)
        where = {j: k for lv in levels for k, j in enumerate(lv)}
        for depth, lv in enumerate(levels):
            for j in lv:
                if (parents[j] < 0) != (depth == 0) or (depth and parents[j] not in levels[depth - 1]):
                    raise ValueError(f"levels: joint {j} (parent {parents[j]}) at depth {depth}; expected "
                                     f"roots at depth 0 and every parent one level above its child")
        self.sizes = [len(lv) for lv in levels]
        longs = dict(dtype=torch.long, device=device)
        self.parents = torch.tensor([max(p, 0) for p in parents], **longs)
        self.is_child = torch.tensor([p >= 0 for p in parents], device=device)
        self.order = torch.tensor([j for lv in levels for j in lv], **longs)
        self.inverse = torch.argsort(self.order)
        #: per level after the first: each joint's parent as a position in the level before
        self.parent_pos = [torch.tensor([where[parents[j]] for j in lv], **longs) for lv in levels[1:]]

    @classmethod
    def of(cls, parents: Sequence[int], device: Union[str, torch.device] = "cpu") -> "KinematicTree":
        return cls(parents, kinematic_levels(list(parents)), device)

    def to(self, device: Union[str, torch.device]) -> "KinematicTree":
        return KinematicTree(*self._spec, device=device)

    def transforms(self, rot: torch.Tensor, joints: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Chain local joint rotations down the tree.

        rot (B, J, 3, 3) local rotations; joints (B, J, 3) rest joint positions.
        Returns posed joints (B, J, 3), and the skinning transforms (B, J, 3, 3) rotation and
        (B, J, 3) translation that map a rest-pose point to the posed one.
        """
        rel = joints - joints[:, self.parents] * self.is_child[:, None]  # roots keep their position
        local = torch.nn.functional.pad(torch.cat([rot, rel[..., None]], -1), (0, 0, 0, 1))  # (B, J, 4, 4)
        local[..., 3, 3] = 1.0
        blocks = local[:, self.order].split(self.sizes, 1)
        glob = [blocks[0][..., :3, :]]  # (B, n, 3, 4) global [R | t] per level
        for pos, block in zip(self.parent_pos, blocks[1:]):
            glob.append(glob[-1][:, pos] @ block)
        glob = torch.cat(glob, 1)[:, self.inverse]
        glob_r, glob_t = glob[..., :3], glob[..., 3]
        return glob_t, glob_r, glob_t - (glob_r @ joints[..., None])[..., 0]


def transform_rows(skin_r: torch.Tensor, skin_t: torch.Tensor) -> torch.Tensor:
    """The joints' [R | t] as rows to blend with the skinning weights.

    skin_r (B, J, 3, 3), skin_t (B, J, 3) from KinematicTree.transforms. Returns (B*12, J): row
    b*12 + 4*i + k holds entry (i, k) of item b's 3x4 [R | t] for every joint.
    """
    bsz, num_joints = skin_r.shape[:2]
    return torch.cat([skin_r, skin_t[..., None]], -1).permute(0, 2, 3, 1).reshape(bsz * 12, num_joints)


def skin(v_posed: torch.Tensor, blended: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
    """Apply the per-vertex blended transforms, then the translation.

    v_posed (B, 3, V) rest-pose vertices with blend shapes, planar (x, y, z rows); blended
    (B, 3, 4, V) per-vertex [R | t] (transform_rows times the (J, V) transposed skinning weights);
    transl (B, 3) metres. Returns (B, 3, V) planar, like v_posed. Planar operands keep every product a
    contiguous multiply-add over V.
    """
    out = torch.addcmul(blended[:, :, 3] + transl[..., None], blended[:, :, 0], v_posed[:, None, 0])
    out = torch.addcmul(out, blended[:, :, 1], v_posed[:, None, 1])
    return torch.addcmul(out, blended[:, :, 2], v_posed[:, None, 2])


def landmarks_from_faces(
    vertices: torch.Tensor, face_vertex_ids: torch.Tensor, bary: torch.Tensor
) -> torch.Tensor:
    """Points fixed on the surface by barycentric coordinates.

    vertices (B, V, 3); face_vertex_ids (L, 3) or (B, L, 3) long; bary (L, 3) or (B, L, 3).
    Returns (B, L, 3).
    """
    if face_vertex_ids.dim() == 2:
        tri = vertices[:, face_vertex_ids]  # (B, L, 3, 3)
    else:
        batch = torch.arange(vertices.shape[0], device=vertices.device)[:, None, None]
        tri = vertices[batch, face_vertex_ids]
    return (tri * bary[..., None]).sum(-2)
