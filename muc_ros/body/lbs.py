"""Linear blend skinning as a few tensor functions (shapes named on every argument).

B = batch, V = vertices, J = joints (55), C = shape + expression coefficients.
Rotations are axis-angle in radians; lengths in metres.
"""

from __future__ import annotations

from typing import List, Tuple

import torch


def axis_angle_to_matrix(rotvec: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula. rotvec (..., 3) axis-angle, radians -> (..., 3, 3) rotation matrices.

    Uses the Taylor series of sin(t)/t and (1 - cos(t))/t^2 near zero, so it is exact and has
    finite gradients at the zero rotation.
    """
    theta2 = (rotvec * rotvec).sum(-1, keepdim=True)
    small = theta2 < 1e-8
    safe2 = torch.where(small, torch.ones_like(theta2), theta2)
    theta = safe2.sqrt()
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / safe2)
    x, y, z = rotvec.unbind(-1)
    a = a[..., 0]
    b = b[..., 0]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    rows = (
        1.0 - b * (yy + zz), b * xy - a * z, b * xz + a * y,
        b * xy + a * z, 1.0 - b * (xx + zz), b * yz - a * x,
        b * xz - a * y, b * yz + a * x, 1.0 - b * (xx + yy),
    )
    return torch.stack(rows, dim=-1).reshape(rotvec.shape[:-1] + (3, 3))


def rigid_transforms(
    rot: torch.Tensor, joints: torch.Tensor, parents: torch.Tensor, levels: List[torch.Tensor]
) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Chain local joint rotations down the kinematic tree, one batched step per tree level.

    rot (B, J, 3, 3) local rotations; joints (B, J, 3) rest joint positions; parents (J,) long with
    -1 for the root; levels: joint indices per tree depth (level 0 = the root).
    Returns posed joints (B, J, 3), and the skinning transforms (B, J, 3, 3) rotation and
    (B, J, 3) translation that map a rest-pose point to the posed one.
    """
    rel = joints.clone()
    rel[:, 1:] = joints[:, 1:] - joints[:, parents[1:]]
    glob_r = torch.empty_like(rot)
    glob_t = torch.empty_like(joints)
    root = levels[0]
    glob_r[:, root] = rot[:, root]
    glob_t[:, root] = rel[:, root]
    for idx in levels[1:]:
        par = parents[idx]
        pr = glob_r[:, par]
        glob_r[:, idx] = pr @ rot[:, idx]
        glob_t[:, idx] = (pr @ rel[:, idx, :, None])[..., 0] + glob_t[:, par]
    skin_t = glob_t - (glob_r @ joints[..., None])[..., 0]
    return glob_t, glob_r, skin_t


def skin(
    v_posed: torch.Tensor, weights: torch.Tensor, skin_r: torch.Tensor, skin_t: torch.Tensor
) -> torch.Tensor:
    """Blend the joint transforms per vertex and apply them.

    v_posed (B, V, 3) rest-pose vertices with blend shapes; weights (V, J) rows summing to 1;
    skin_r (B, J, 3, 3), skin_t (B, J, 3) from rigid_transforms. Returns (B, V, 3).
    """
    bsz, num_joints = skin_r.shape[:2]
    a = torch.cat([skin_r.reshape(bsz, num_joints, 9), skin_t], dim=-1)  # (B, J, 12)
    # One (V, J) x (J, B*12) product for the whole batch, then R @ v + t as three multiply-adds.
    t = (weights @ a.transpose(0, 1).reshape(num_joints, bsz * 12)).reshape(-1, bsz, 12).transpose(0, 1)
    return (t[..., 0:9:3] * v_posed[..., 0:1] + t[..., 1:9:3] * v_posed[..., 1:2]
            + t[..., 2:9:3] * v_posed[..., 2:3] + t[..., 9:])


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
