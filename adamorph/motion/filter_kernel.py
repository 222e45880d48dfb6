"""The complementary filter of ``motion.features.dead_reckon_with_gravity``, compiled (numba).

Imported on first use only, so that `import adamorph.model` stays free of numba. Module-level
functions, so that numba's on-disk cache holds them across processes. The exp map and
Gram-Schmidt are written out here because nopython code cannot call ``adamorph.geometry``
(scipy/numpy); they follow its conventions (scipy's rotvec route, columns 0 and 1 kept).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def rotvec_matrix(x: float, y: float, z: float, out: np.ndarray) -> None:
    """Rodrigues via the unit quaternion (scipy's from_rotvec route, Taylor-expanded near 0)."""
    angle = np.sqrt(x * x + y * y + z * z)
    if angle <= 1e-3:
        a2 = angle * angle
        scale = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        scale = np.sin(0.5 * angle) / angle
    qx, qy, qz, qw = x * scale, y * scale, z * scale, np.cos(0.5 * angle)
    out[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
    out[0, 1] = 2.0 * (qx * qy - qz * qw)
    out[0, 2] = 2.0 * (qx * qz + qy * qw)
    out[1, 0] = 2.0 * (qx * qy + qz * qw)
    out[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
    out[1, 2] = 2.0 * (qy * qz - qx * qw)
    out[2, 0] = 2.0 * (qx * qz - qy * qw)
    out[2, 1] = 2.0 * (qy * qz + qx * qw)
    out[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)


@numba.njit(cache=True, nogil=True)
def gram_schmidt(m: np.ndarray) -> None:
    """In place: the first two columns orthonormalised, the third their cross product."""
    n0 = np.sqrt(m[0, 0] ** 2 + m[1, 0] ** 2 + m[2, 0] ** 2)
    b0 = m[:, 0] / n0
    dot = b0[0] * m[0, 1] + b0[1] * m[1, 1] + b0[2] * m[2, 1]
    b1 = m[:, 1] - dot * b0
    b1 = b1 / np.sqrt(b1[0] ** 2 + b1[1] ** 2 + b1[2] ** 2)
    m[:, 0] = b0
    m[:, 1] = b1
    m[0, 2] = b0[1] * b1[2] - b0[2] * b1[1]
    m[1, 2] = b0[2] * b1[0] - b0[0] * b1[2]
    m[2, 2] = b0[0] * b1[1] - b0[1] * b1[0]


@numba.njit(cache=True, nogil=True)
def complementary_filter(position, rotation, linear, angular, gravity, fps, gain, out_position, out_rotation):
    """Roots (R, 3) / (R, 3, 3) stepped through T frames of (R, T, 3) inputs."""
    step = np.empty((3, 3))
    for r in range(linear.shape[0]):
        p = position[r].copy()
        rot = rotation[r].copy()
        for t in range(linear.shape[1]):
            rotvec_matrix(angular[r, t, 0] / fps, angular[r, t, 1] / fps, angular[r, t, 2] / fps, step)
            rot = rot @ step
            gram_schmidt(rot)
            # current gravity in the base frame: R^T [0, 0, -1]
            cx, cy, cz = -rot[2, 0], -rot[2, 1], -rot[2, 2]
            gx, gy, gz = gravity[r, t, 0], gravity[r, t, 1], gravity[r, t, 2]
            norm = max(np.sqrt(gx * gx + gy * gy + gz * gz), 1e-9)
            gx, gy, gz = gx / norm, gy / norm, gz / norm
            ax, ay, az = gy * cz - gz * cy, gz * cx - gx * cz, gx * cy - gy * cx
            sin = np.sqrt(ax * ax + ay * ay + az * az)
            if sin > 1e-12:
                factor = np.arctan2(sin, gx * cx + gy * cy + gz * cz) * gain / sin
                rotvec_matrix(ax * factor, ay * factor, az * factor, step)
                rot = rot @ step
            p = p + rot @ linear[r, t] / fps
            out_position[r, t] = p
            out_rotation[r, t] = rot
