"""Every rotation conversion of muc_ros, in torch, batched over any leading dimensions.

Conventions, the same everywhere in the project:
- axis-angle (..., 3), radians: direction = axis, norm = angle;
- rotation matrices (..., 3, 3), acting on column vectors (p' = R p);
- unit quaternions (..., 4) in the order (w, x, y, z): scalar first, Hamilton product, as in
  pytorch3d. ROS messages (geometry_msgs/Quaternion) name their fields, so the order only matters
  inside arrays; the message converters (muc_ros.bag.convert) map fields to this order;
- 6D rotations (..., 6): SMPLer-X's layout, the first two columns of the matrix, interleaved.

Callers holding numpy arrays use the `*_np` variants: the same torch functions run in float64 on
the array, numpy in and out (see as_numpy).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

_EPS = 1e-8
_VEE = torch.tensor([7, 2, 3])  # (m - m^T) entries (2, 1), (0, 2), (1, 0) of a flattened 3 x 3
_FAR_COS = -0.85  # rotation_log falls back to Shepperd's method beyond this cosine (about 148 degrees)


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


def axis_angle_to_quaternion(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle, radians -> (..., 4) unit quaternion (w, x, y, z), w >= 0 for angle <= pi."""
    angle_sq = (aa * aa).sum(-1, keepdim=True)
    half = 0.5 * torch.sqrt(angle_sq + _EPS * _EPS)
    small = angle_sq < 1e-6
    # sin(angle/2)/angle
    scale = torch.where(small, 0.5 - angle_sq / 48.0, torch.sin(half) / (2.0 * half))
    return torch.cat([torch.cos(half), aa * scale], -1)


def quaternion_to_axis_angle(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternion (w, x, y, z), any norm > 0 -> (..., 3) axis-angle with angle in [0, pi]."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    q = torch.where(q[..., :1] < 0, -q, q)
    w, xyz = q[..., :1], q[..., 1:]
    sin_half = xyz.norm(dim=-1, keepdim=True)
    half = torch.atan2(sin_half, w)
    small = sin_half < 1e-6
    # angle / sin(angle/2) = 2 * half / sin(half), -> 2 near zero
    scale = torch.where(small, 2.0 + (half * half) / 3.0, 2.0 * half / sin_half.clamp_min(_EPS))
    return xyz * scale


def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternion (w, x, y, z), any norm > 0 -> (..., 3, 3) rotation matrices."""
    w, x, y, z = (q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)).unbind(-1)
    rows = (
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    )
    return torch.stack(rows, -1).reshape(q.shape[:-1] + (3, 3))


def matrix_to_quaternion(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), numerically stable
    (Shepperd's method: the best conditioned of the four cases), w >= 0. NaN matrices give NaN."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    candidates = torch.stack(
        [
            torch.stack([1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22, m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        -2,
    )  # (..., 4, 4): row i is 4 * q * q_i (before normalising), best conditioned where q_i is largest
    diag = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = diag.argmax(-1)
    q = torch.gather(candidates, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = torch.where(q[..., :1] < 0, -q, q)
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def matrix_to_axis_angle(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 3) axis-angle, radians, angle in [0, pi] (via
    quaternions, so stable near 0 and near pi)."""
    return quaternion_to_axis_angle(matrix_to_quaternion(m))


def rot6d_to_matrix(x: torch.Tensor) -> torch.Tensor:
    """(..., 6) 6D rotations (SMPLer-X layout) -> (..., 3, 3) rotation matrices.

    The 6 numbers are read as a 3 x 2 matrix [[a1x, a2x], [a1y, a2y], [a1z, a2z]]; its columns are
    Gram-Schmidt orthonormalised into the first two columns of the rotation.
    """
    m = x.reshape(x.shape[:-1] + (3, 2))
    a1, a2 = m[..., 0], m[..., 1]
    b1 = F.normalize(a1, dim=-1)
    b2 = F.normalize(a2 - (b1 * a2).sum(dim=-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack((b1, b2, b3), dim=-1)


def rot6d_to_axis_angle(x: torch.Tensor) -> torch.Tensor:
    """(..., 6) 6D rotations (SMPLer-X layout) -> (..., 3) axis-angle, radians."""
    return matrix_to_axis_angle(rot6d_to_matrix(x))


def skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrices: skew(v) @ p = v x p."""
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(v.shape[:-1] + (3, 3))


def swing(current: torch.Tensor, wanted: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) smallest rotations turning direction `current` (..., 3) onto `wanted` (..., 3)."""
    a = current / current.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    b = wanted / wanted.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    cross = torch.cross(a, b, dim=-1)
    angle = torch.atan2(cross.norm(dim=-1, keepdim=True), (a * b).sum(-1, keepdim=True))
    axis = cross / cross.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    return axis_angle_to_matrix(axis * angle)


def rotation_log(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 3) axis-angle, radians: the log map from the
    antisymmetric part, v = sin(angle) axis, and angle = atan2(|v|, (trace - 1) / 2) (accurate
    near zero, where acos of the trace is not). Rotations beyond about 148 degrees, where |v|
    loses the axis, take matrix_to_axis_angle instead, element by element, so a sample's result
    does not depend on the rest of the batch. About a quarter of the cost of matrix_to_axis_angle
    at the landmark fits' sizes (its op count), which take it every evaluation."""
    flat = (m - m.transpose(-1, -2)).flatten(-2)
    v = 0.5 * flat[..., _VEE]
    cos = 0.5 * (torch.diagonal(m, dim1=-2, dim2=-1).sum(-1, keepdim=True) - 1.0)
    sin_sq = (v * v).sum(-1, keepdim=True)
    sin = sin_sq.sqrt()
    ratio = torch.where(sin_sq < 1e-8, 1.0 + sin_sq / 6.0, torch.atan2(sin, cos) / sin.clamp_min(1e-12))
    out = v * ratio
    far = cos < _FAR_COS
    if bool(far.any()):
        out = torch.where(far, matrix_to_axis_angle(m), out)
    return out


def inverse_right_jacobian(theta: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3): d log(R exp(d)) / dd at d = 0."""
    angle_sq = (theta * theta).sum(-1, keepdim=True)[..., None]
    angle = angle_sq.clamp_min(1e-12).sqrt()
    small = angle_sq < 1e-6
    safe = torch.where(small, torch.ones_like(angle), angle)
    coeff = torch.where(small, torch.full_like(angle, 1.0 / 12.0),
                        1.0 / safe**2 - (1.0 + torch.cos(safe)) / (2.0 * safe * torch.sin(safe)))
    k = skew(theta)
    return torch.eye(3, dtype=theta.dtype, device=theta.device) + 0.5 * k + coeff * (k @ k)


def geodesic_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(...,) angle in radians between the rotations given as axis-angle (..., 3)."""
    qa, qb = axis_angle_to_quaternion(a), axis_angle_to_quaternion(b)
    dot = (qa * qb).sum(-1).abs().clamp(max=1.0)
    return 2.0 * torch.acos(dot)


def rotation_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(...,) geodesic angle in radians between rotation matrices a and b (..., 3, 3), accurate near 0
    and near pi (atan2 of the antisymmetric part and the trace)."""
    r = a.transpose(-1, -2) @ b
    cos = 0.5 * (r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2] - 1.0)
    sin = 0.5 * torch.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]],
                            -1).norm(dim=-1)
    return torch.atan2(sin, cos)


def as_numpy(fn: Callable[[torch.Tensor], torch.Tensor]) -> Callable[[np.ndarray], np.ndarray]:
    """`fn` for numpy arrays: the array (any float or int dtype) is taken as float64, the torch
    function runs on it, a float64 numpy array comes back. Same maths, one implementation."""

    def on_arrays(values: np.ndarray) -> np.ndarray:
        return fn(torch.as_tensor(np.asarray(values, np.float64))).numpy()

    on_arrays.__name__ = on_arrays.__qualname__ = f"{fn.__name__}_np"
    on_arrays.__doc__ = f"numpy float64 version of {fn.__name__}: {fn.__doc__}"
    return on_arrays


axis_angle_to_matrix_np = as_numpy(axis_angle_to_matrix)
matrix_to_axis_angle_np = as_numpy(matrix_to_axis_angle)
matrix_to_quaternion_np = as_numpy(matrix_to_quaternion)
quaternion_to_matrix_np = as_numpy(quaternion_to_matrix)
