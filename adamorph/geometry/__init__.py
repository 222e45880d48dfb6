"""The one rotation toolkit (NumPy side; the differentiable twin lives in ``geometry.torch``).

Conventions, fixed for the whole project:

* Rotation matrices act on column vectors: ``v_world = R @ v_local``. Arrays are ``(..., 3, 3)``.
* Quaternions are named by their order, always: ``*_wxyz`` (MuJoCo) or ``*_xyzw`` (SciPy, Rerun,
  Foxglove). No function here takes an "unnamed" quaternion.
* 6D rotation (Zhou et al., CVPR 2019) = the first two *columns* of R, stored
  ``[R00, R10, R20, R01, R11, R21]`` (column 0 then column 1).
* exp/log are the SO(3) exponential and logarithm in axis-angle (rotation-vector) form.

SciPy's ``Rotation`` does the batched conversions (it is vectorised C); we hand-write only the
pieces SciPy lacks (6D, Gram-Schmidt) or where the matrix<->matrix path through SciPy's quaternion
round trip would cost precision or speed (relative rotations are plain matmuls).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "matrix_to_quat_xyzw",
    "matrix_to_quat_wxyz",
    "quat_xyzw_to_matrix",
    "quat_wxyz_to_matrix",
    "quat_xyzw_to_wxyz",
    "quat_wxyz_to_xyzw",
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "so3_exp",
    "so3_log",
    "euler_to_matrix",
    "matrix_to_rot6d",
    "rot6d_to_matrix",
    "gram_schmidt",
    "geodesic_angle",
    "slerp_resample",
    "rotation_between",
    "swing",
    "canonical_quat_wxyz",
    "wahba",
    "chordal_mean",
    "nearest_rotation",
]


def _flat(mats: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    mats = np.asarray(mats, dtype=np.float64)
    return mats.reshape(-1, 3, 3), mats.shape[:-2]


def matrix_to_quat_xyzw(mats: np.ndarray, assume_valid: bool = True) -> np.ndarray:
    """``assume_valid`` skips SciPy's per-matrix orthogonalisation (13x faster, measured): every
    matrix this project makes is orthonormal to round-off. Pass False for noisy input."""
    flat, lead = _flat(mats)
    if flat.shape[0] == 0:
        return np.zeros(lead + (4,))
    return Rotation.from_matrix(flat, assume_valid=assume_valid).as_quat(canonical=False).reshape(lead + (4,))


def matrix_to_quat_wxyz(mats: np.ndarray, assume_valid: bool = True) -> np.ndarray:
    return quat_xyzw_to_wxyz(matrix_to_quat_xyzw(mats, assume_valid))


def quat_xyzw_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    quat_xyzw = np.asarray(quat_xyzw, dtype=np.float64)
    lead = quat_xyzw.shape[:-1]
    flat = quat_xyzw.reshape(-1, 4)
    if flat.shape[0] == 0:
        return np.zeros(lead + (3, 3))
    return Rotation.from_quat(flat).as_matrix().reshape(lead + (3, 3))


def quat_wxyz_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    return quat_xyzw_to_matrix(quat_wxyz_to_xyzw(quat_wxyz))


def quat_xyzw_to_wxyz(quat_xyzw: np.ndarray) -> np.ndarray:
    return np.roll(np.asarray(quat_xyzw), 1, axis=-1)


def quat_wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    return np.roll(np.asarray(quat_wxyz), -1, axis=-1)


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    rotvec = np.asarray(rotvec, dtype=np.float64)
    lead = rotvec.shape[:-1]
    flat = rotvec.reshape(-1, 3)
    if flat.shape[0] == 0:
        return np.zeros(lead + (3, 3))
    return Rotation.from_rotvec(flat).as_matrix().reshape(lead + (3, 3))


def matrix_to_axis_angle(mats: np.ndarray, assume_valid: bool = True) -> np.ndarray:
    flat, lead = _flat(mats)
    if flat.shape[0] == 0:
        return np.zeros(lead + (3,))
    return Rotation.from_matrix(flat, assume_valid=assume_valid).as_rotvec().reshape(lead + (3,))


# exp/log are the same maps as axis-angle<->matrix; the Lie-group names are kept because the paper
# (and the dead-reckoning code) is written with them.
so3_exp = axis_angle_to_matrix
so3_log = matrix_to_axis_angle


class _One:
    """An exact 1 entry (a marker: numpy scalars are floats too, so 1.0 cannot mark it)."""


_ONE = _One()


def _axis_entries(axis: str, cos: np.ndarray, sin: np.ndarray) -> dict[tuple[int, int], object]:
    """Non-zero entries of the rotation about ``axis``: _ONE or an array."""
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3  # cyclic, so the sign pattern is the same for x, y and z
    return {(i, i): _ONE, (j, j): cos, (k, k): cos, (j, k): -sin, (k, j): sin}


def _sparse_product(a: dict, b: dict) -> dict:
    """Product of two 3x3 matrices given by their non-zero entries, entry by entry (multiplying
    by an exact 1.0 is skipped, so no work is spent on the zeros and ones of axis rotations)."""
    out: dict[tuple[int, int], object] = {}
    for (i, k), x in a.items():
        for (k2, j), y in b.items():
            if k2 != k:
                continue
            term = y if x is _ONE else x if y is _ONE else x * y
            out[(i, j)] = term if (i, j) not in out else out[(i, j)] + term
    return out


def euler_to_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles in degrees, ``order`` as written in a BVH CHANNELS line (e.g. "ZXY").

    BVH applies the channels left to right as intrinsic rotations: R = R_first @ R_second @ R_third
    (SciPy's upper-case convention). Written out entry by entry instead of ``Rotation.from_euler``
    or stacked 3x3 matmuls because this is the BVH hot path: only the non-zero products of the
    three axis rotations are formed, each one numpy operation over all frames and joints
    (measured 2x faster than the matmul form, which was 4.6x faster than SciPy; tests compare
    against SciPy to 1e-15).
    """
    angles = np.radians(np.asarray(angles_deg, dtype=np.float64))
    order = order.upper()
    cos, sin = np.cos(angles), np.sin(angles)
    product = _axis_entries(order[0], cos[..., 0], sin[..., 0])
    for n in (1, 2):
        product = _sparse_product(product, _axis_entries(order[n], cos[..., n], sin[..., n]))
    mats = (np.empty if len(product) == 9 else np.zeros)(angles.shape[:-1] + (3, 3))
    for (i, j), value in product.items():
        mats[..., i, j] = 1.0 if value is _ONE else value
    return mats


def matrix_to_rot6d(mats: np.ndarray) -> np.ndarray:
    mats = np.asarray(mats)
    return np.concatenate([mats[..., :, 0], mats[..., :, 1]], axis=-1)


def gram_schmidt(col0: np.ndarray, col1: np.ndarray) -> np.ndarray:
    """Orthonormal frame from two (not necessarily orthonormal) columns; returns (..., 3, 3)."""
    b0 = col0 / np.linalg.norm(col0, axis=-1, keepdims=True)
    b1 = col1 - np.sum(b0 * col1, axis=-1, keepdims=True) * b0
    b1 = b1 / np.linalg.norm(b1, axis=-1, keepdims=True)
    b2 = np.cross(b0, b1)
    return np.stack([b0, b1, b2], axis=-1)


def rot6d_to_matrix(rot6d: np.ndarray) -> np.ndarray:
    rot6d = np.asarray(rot6d, dtype=np.float64)
    return gram_schmidt(rot6d[..., 0:3], rot6d[..., 3:6])


def orthonormalize(mats: np.ndarray) -> np.ndarray:
    """Project near-rotations back onto SO(3) by Gram-Schmidt on the first two columns."""
    return gram_schmidt(mats[..., :, 0], mats[..., :, 1])


def geodesic_angle(mats_a: np.ndarray, mats_b: np.ndarray) -> np.ndarray:
    """Angle (rad) of R_a^T R_b, computed from the trace (clipped for round-off)."""
    rel_trace = np.einsum("...ij,...ij->...", mats_a, mats_b)
    return np.arccos(np.clip((rel_trace - 1.0) * 0.5, -1.0, 1.0))


def slerp_resample(mats: np.ndarray, src_times: np.ndarray, dst_times: np.ndarray) -> np.ndarray:
    """SLERP a (T, ..., 3, 3) rotation track from ``src_times`` to ``dst_times`` (seconds).

    Output times outside the source range are clamped to its ends. The same arithmetic as SciPy's
    ``Slerp`` run per joint (interval search, weight, ``start * exp(alpha * log(start^-1 end))``),
    to the bit, but every joint in one batch of SciPy calls and only the source frames that bound
    an output time converted: one ``Slerp`` object per joint cost ~25 ms per 350-frame AMASS
    clip, ~70% of its conversion (measured).
    """
    mats = np.asarray(mats, dtype=np.float64)
    times = np.asarray(src_times, dtype=np.float64)
    if mats.shape[0] != len(times) or len(times) < 2:
        raise ValueError(f"need one rotation per source time, at least 2 (got {mats.shape[0]}, {len(times)})")
    timedelta = np.diff(times)
    if np.any(timedelta <= 0):
        raise ValueError("Times must be in strictly increasing order.")
    inner = mats.shape[1:-2]
    tracks = mats.reshape(len(times), -1, 3, 3)
    num_tracks = tracks.shape[1]
    dst = np.asarray(np.clip(dst_times, src_times[0], src_times[-1]), dtype=np.float64)
    # Slerp.__call__: the interval ending at or after t (the first one for t = t_0) and its weight.
    interval = np.searchsorted(times, dst) - 1
    interval[dst == times[0]] = 0
    alpha = (dst - times[interval]) / timedelta[interval]
    needed, where = np.unique(np.concatenate([interval, interval + 1]), return_inverse=True)
    rotations = Rotation.from_matrix(tracks[needed].reshape(-1, 3, 3))
    joints = np.arange(num_tracks)
    start = rotations[(where[: len(dst), None] * num_tracks + joints).ravel()]
    end = rotations[(where[len(dst) :, None] * num_tracks + joints).ravel()]
    rotvecs = (start.inv() * end).as_rotvec()
    result = start * Rotation.from_rotvec(rotvecs * np.repeat(alpha, num_tracks)[:, None])
    return result.as_matrix().reshape((len(dst),) + inner + (3, 3))


def canonical_quat_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """The same rotation with w >= 0 (q and -q are one rotation; files store one of them)."""
    quat_wxyz = np.asarray(quat_wxyz, dtype=np.float64)
    return np.where(quat_wxyz[..., :1] < 0, -quat_wxyz, quat_wxyz)


def rotation_between(src_dirs: np.ndarray, dst_dirs: np.ndarray) -> np.ndarray:
    """Smallest rotation(s) taking unit direction ``src`` onto ``dst`` (the 'swing')."""
    src = np.asarray(src_dirs, dtype=np.float64)
    dst = np.asarray(dst_dirs, dtype=np.float64)
    src = src / np.linalg.norm(src, axis=-1, keepdims=True)
    dst = dst / np.linalg.norm(dst, axis=-1, keepdims=True)
    axis = np.cross(src, dst)
    sin = np.linalg.norm(axis, axis=-1, keepdims=True)
    cos = np.sum(src * dst, axis=-1, keepdims=True)
    angle = np.arctan2(sin, cos)
    # Antiparallel: any axis orthogonal to src works; pick the one from the least aligned basis axis.
    fallback = np.cross(src, np.eye(3)[np.argmin(np.abs(src), axis=-1)])
    axis = np.where(sin > 1e-9, axis, fallback)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return axis_angle_to_matrix(axis * angle)


def swing(mats: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The swing part of rotations ``mats`` (..., 3, 3) about a unit ``axis`` (3,) of their frame:
    ``mats = swing @ twist``, with the twist a rotation about ``axis`` and the swing the
    smallest rotation taking ``axis`` to ``mats @ axis``."""
    mats = np.asarray(mats, dtype=np.float64)
    axis = np.broadcast_to(np.asarray(axis, dtype=np.float64), mats.shape[:-1])
    return rotation_between(axis, np.einsum("...ij,...j->...i", mats, axis))


def wahba(src_dirs: np.ndarray, dst_dirs: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Rotation R minimising sum_k w_k |R src_k - dst_k|^2 (Kabsch/SVD), for (K, 3) inputs, K >= 2."""
    src = np.asarray(src_dirs, dtype=np.float64)
    dst = np.asarray(dst_dirs, dtype=np.float64)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    return nearest_rotation((dst * w[:, None]).T @ src)


def nearest_rotation(mats: np.ndarray) -> np.ndarray:
    """The rotation nearest (Frobenius norm) to each (..., 3, 3) matrix: the SVD's U V^T, with
    the least-significant axis flipped where that would be a reflection."""
    u, _, vt = np.linalg.svd(np.asarray(mats, dtype=np.float64))
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def chordal_mean(mats: np.ndarray, axis: int = 0) -> np.ndarray:
    """The rotation nearest (Frobenius norm) to the sum of ``mats`` along ``axis``: the chordal
    L2 mean, argmin_R sum_k |R - R_k|_F^2. Batched over the other leading axes."""
    return nearest_rotation(np.asarray(mats, dtype=np.float64).sum(axis=axis))
