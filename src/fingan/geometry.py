"""Rotations and rigid transforms: the one place that converts between representations.

Conventions (everywhere in fingan):
- quaternions are (w, x, y, z) inside the project; `quat_wxyz_to_xyzw` / `quat_xyzw_to_wxyz`
  convert at the boundary to PyBullet (x, y, z, w);
- axis-angle vectors r (..., 3): direction = axis, norm = angle in radians;
- poses are homogeneous (..., 4, 4) matrices, T_parent_child, metres.
All functions take and return torch tensors, are batched over leading dimensions and
differentiable (with a safe gradient at zero rotation).
"""

from __future__ import annotations

import math

import torch

Tensor = torch.Tensor


def skew(v: Tensor) -> Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrix."""
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(v.shape[:-1] + (3, 3))


def axis_angle_to_matrix(r: Tensor) -> Tensor:
    """Rodrigues' formula. r (..., 3) axis-angle -> (..., 3, 3) rotation matrix.

    Uses Taylor expansions below 1e-4 rad so the gradient at r = 0 is exact and finite.
    """
    theta2 = (r * r).sum(-1, keepdim=True)
    theta = torch.sqrt(theta2.clamp_min(1e-24))
    small = theta2 < 1e-8
    # a = sin(t)/t, b = (1 - cos(t))/t^2
    t_safe = torch.where(small, torch.ones_like(theta), theta)
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(t_safe) / t_safe)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(t_safe)) / (t_safe * t_safe))
    K = skew(r)
    eye = torch.eye(3, dtype=r.dtype, device=r.device).expand(K.shape)
    return eye + a[..., None] * K + b[..., None] * (K @ K)


def _sqrt_nonneg(x: Tensor) -> Tensor:
    """sqrt(max(x, 0)) with a zero gradient where x <= 0: sqrt's infinite slope at 0 would turn
    the unselected candidates of `matrix_to_quat_wxyz` into NaN gradients (inf x 0) at half turns."""
    pos = x > 0
    return torch.where(pos, torch.sqrt(torch.where(pos, x, torch.ones_like(x))), torch.zeros_like(x))


def matrix_to_quat_wxyz(R: Tensor) -> Tensor:
    """(..., 3, 3) rotation -> (..., 4) unit quaternion (w, x, y, z) with w >= 0."""
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Four candidate formulas; pick the numerically best per element (Shepperd's method).
    qw = _sqrt_nonneg(1 + tr) / 2
    qx = _sqrt_nonneg(1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2]) / 2
    qy = _sqrt_nonneg(1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2]) / 2
    qz = _sqrt_nonneg(1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]) / 2
    cands = torch.stack(
        [
            torch.stack(
                [
                    qw,
                    (m[..., 2, 1] - m[..., 1, 2]) / (4 * qw.clamp_min(1e-12)),
                    (m[..., 0, 2] - m[..., 2, 0]) / (4 * qw.clamp_min(1e-12)),
                    (m[..., 1, 0] - m[..., 0, 1]) / (4 * qw.clamp_min(1e-12)),
                ],
                -1,
            ),
            torch.stack(
                [
                    (m[..., 2, 1] - m[..., 1, 2]) / (4 * qx.clamp_min(1e-12)),
                    qx,
                    (m[..., 0, 1] + m[..., 1, 0]) / (4 * qx.clamp_min(1e-12)),
                    (m[..., 0, 2] + m[..., 2, 0]) / (4 * qx.clamp_min(1e-12)),
                ],
                -1,
            ),
            torch.stack(
                [
                    (m[..., 0, 2] - m[..., 2, 0]) / (4 * qy.clamp_min(1e-12)),
                    (m[..., 0, 1] + m[..., 1, 0]) / (4 * qy.clamp_min(1e-12)),
                    qy,
                    (m[..., 1, 2] + m[..., 2, 1]) / (4 * qy.clamp_min(1e-12)),
                ],
                -1,
            ),
            torch.stack(
                [
                    (m[..., 1, 0] - m[..., 0, 1]) / (4 * qz.clamp_min(1e-12)),
                    (m[..., 0, 2] + m[..., 2, 0]) / (4 * qz.clamp_min(1e-12)),
                    (m[..., 1, 2] + m[..., 2, 1]) / (4 * qz.clamp_min(1e-12)),
                    qz,
                ],
                -1,
            ),
        ],
        dim=-2,
    )
    best = torch.stack([qw, qx, qy, qz], -1).argmax(-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quat_wxyz_to_matrix(q: Tensor) -> Tensor:
    """(..., 4) quaternion (w, x, y, z), any norm > 0 -> (..., 3, 3) rotation."""
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))


def quat_wxyz_to_axis_angle(q: Tensor) -> Tensor:
    """(..., 4) quaternion (w, x, y, z) -> (..., 3) axis-angle with angle in [0, pi]."""
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = v.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(s, q[..., :1])
    # angle / s -> 2 as s -> 0
    scale = torch.where(s > 1e-8, angle / s.clamp_min(1e-12), 2.0 / q[..., :1].clamp_min(1e-12))
    return v * scale


def matrix_to_axis_angle(R: Tensor) -> Tensor:
    """(..., 3, 3) rotation -> (..., 3) axis-angle (angle in [0, pi])."""
    return quat_wxyz_to_axis_angle(matrix_to_quat_wxyz(R))


def axis_angle_to_quat_wxyz(r: Tensor) -> Tensor:
    """(..., 3) axis-angle -> (..., 4) unit quaternion (w, x, y, z)."""
    angle = r.norm(dim=-1, keepdim=True)
    half = angle / 2
    small = angle < 1e-8
    k = torch.where(small, 0.5 - angle * angle / 48, torch.sin(half) / angle.clamp_min(1e-12))
    return torch.cat([torch.cos(half), r * k], dim=-1)


def quat_wxyz_to_xyzw(q: Tensor) -> Tensor:
    """(w, x, y, z) -> (x, y, z, w), PyBullet's order."""
    return torch.cat([q[..., 1:], q[..., :1]], dim=-1)


def quat_xyzw_to_wxyz(q: Tensor) -> Tensor:
    """(x, y, z, w), PyBullet's order -> (w, x, y, z)."""
    return torch.cat([q[..., 3:], q[..., :3]], dim=-1)


def pose_matrix(translation: Tensor, rotation: Tensor) -> Tensor:
    """Homogeneous transform (..., 4, 4) from t (..., 3) and either R (..., 3, 3) or axis-angle
    r (..., 3) (told apart by rank: r has the same number of dimensions as t)."""
    R = axis_angle_to_matrix(rotation) if rotation.dim() == translation.dim() else rotation
    T = torch.zeros(translation.shape[:-1] + (4, 4), dtype=translation.dtype, device=translation.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = translation
    T[..., 3, 3] = 1.0
    return T


def pose_to_translation_axis_angle(T: Tensor) -> tuple[Tensor, Tensor]:
    """(..., 4, 4) -> (t (..., 3), r (..., 3) axis-angle)."""
    return T[..., :3, 3], matrix_to_axis_angle(T[..., :3, :3])


def invert_pose(T: Tensor) -> Tensor:
    """Inverse of a rigid (..., 4, 4) transform without a general matrix inverse."""
    R = T[..., :3, :3].transpose(-1, -2)
    t = -(R @ T[..., :3, 3:4])
    out = torch.zeros_like(T)
    out[..., :3, :3] = R
    out[..., :3, 3:4] = t
    out[..., 3, 3] = 1.0
    return out


def transform_points(T: Tensor, points: Tensor) -> Tensor:
    """Apply T (..., 4, 4) to points (..., N, 3) -> (..., N, 3)."""
    return points @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


def rotate_vectors(T_or_R: Tensor, v: Tensor) -> Tensor:
    """Rotate direction vectors v (..., N, 3) by R (..., 3, 3) or the rotation part of T (..., 4, 4)."""
    R = T_or_R[..., :3, :3]
    return v @ R.transpose(-1, -2)


def random_rotations(
    n: int, *, generator: torch.Generator | None = None, dtype=torch.float32, device=None
) -> Tensor:
    """n rotation matrices uniform on SO(3) (normalised Gaussian quaternions) -> (n, 3, 3)."""
    q = torch.randn(n, 4, generator=generator, dtype=dtype, device=device)
    return quat_wxyz_to_matrix(q)


def rotation_angle(R: Tensor) -> Tensor:
    """Angle in radians of a rotation (..., 3, 3), robust near 0 and pi."""
    cos = ((R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]) - 1) / 2
    return torch.acos(cos.clamp(-1.0, 1.0))


DEG = math.pi / 180.0
