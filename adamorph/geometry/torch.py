"""Differentiable twin of ``adamorph.geometry`` for the model's losses and the torch FK.

Same conventions as the NumPy module: column-vector matrices, quaternions named by order, 6D =
first two columns. Tests check every function here against its NumPy/SciPy counterpart.
"""

from __future__ import annotations

import torch

__all__ = [
    "gram_schmidt",
    "rot6d_to_matrix",
    "matrix_to_rot6d",
    "so3_exp",
    "so3_log",
    "quat_wxyz_to_matrix",
    "axis_angle_to_matrix_about",
    "geodesic_trace_loss",
    "orthonormalize",
]


def gram_schmidt(col0: torch.Tensor, col1: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    b0 = col0 / col0.norm(dim=-1, keepdim=True).clamp_min(eps)
    b1 = col1 - (b0 * col1).sum(dim=-1, keepdim=True) * b0
    b1 = b1 / b1.norm(dim=-1, keepdim=True).clamp_min(eps)
    b2 = torch.cross(b0, b1, dim=-1)
    return torch.stack([b0, b1, b2], dim=-1)


def orthonormalize(mats: torch.Tensor) -> torch.Tensor:
    return gram_schmidt(mats[..., :, 0], mats[..., :, 1])


def rot6d_to_matrix(rot6d: torch.Tensor) -> torch.Tensor:
    return gram_schmidt(rot6d[..., 0:3], rot6d[..., 3:6])


def matrix_to_rot6d(mats: torch.Tensor) -> torch.Tensor:
    return torch.cat([mats[..., :, 0], mats[..., :, 1]], dim=-1)


def _skew(vec: torch.Tensor) -> torch.Tensor:
    zero = torch.zeros_like(vec[..., 0])
    x, y, z = vec.unbind(-1)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(vec.shape[:-1] + (3, 3))


def so3_exp(rotvec: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula, with the Taylor series near zero so gradients stay finite."""
    theta_sq = (rotvec * rotvec).sum(dim=-1, keepdim=True)[..., None]
    theta = theta_sq.clamp_min(1e-12).sqrt()
    small = theta_sq < 1e-8
    sin_term = torch.where(small, 1.0 - theta_sq / 6.0, torch.sin(theta) / theta)
    cos_term = torch.where(small, 0.5 - theta_sq / 24.0, (1.0 - torch.cos(theta)) / theta_sq.clamp_min(1e-12))
    k = _skew(rotvec)
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand(k.shape)
    return eye + sin_term * k + cos_term * (k @ k)


def so3_log(mats: torch.Tensor) -> torch.Tensor:
    """Rotation vector of R (valid for angles below pi - 1e-3; used for small relative rotations)."""
    cos = ((mats.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0) * 0.5).clamp(-1.0 + 1e-7, 1.0 - 1e-7)
    theta = torch.acos(cos)
    vee = torch.stack([mats[..., 2, 1] - mats[..., 1, 2], mats[..., 0, 2] - mats[..., 2, 0],
                       mats[..., 1, 0] - mats[..., 0, 1]], dim=-1)
    scale = torch.where(theta < 1e-4, 0.5 + theta * theta / 12.0, theta / (2.0 * torch.sin(theta)))
    return vee * scale[..., None]


def quat_wxyz_to_matrix(quat_wxyz: torch.Tensor) -> torch.Tensor:
    q = quat_wxyz / quat_wxyz.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], dim=-1).reshape(q.shape[:-1] + (3, 3))


def axis_angle_to_matrix_about(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotation by ``angle`` (...,) about fixed unit ``axis`` (3,) — a hinge joint's local rotation."""
    k = _skew(axis.to(angle.dtype))
    s = torch.sin(angle)[..., None, None]
    c = torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=angle.dtype, device=angle.device)
    return eye + s * k + (1.0 - c) * (k @ k)


def geodesic_trace_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The paper's L_rot term per rotation: 1 - (tr(R_pred^T R_gt) - 1) / 2, in [0, 2]."""
    trace = (pred * target).sum(dim=(-2, -1))
    return 1.0 - (trace - 1.0) * 0.5
