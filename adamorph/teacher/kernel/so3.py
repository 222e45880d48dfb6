"""SO(3) exp and log for the compiled kernels.

Written here, not taken from ``adamorph.geometry`` (scipy): numba's nopython kernels cannot call
back into Python, and these run once per tracked body and frame inside them.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False, nogil=True)
def log_so3(m: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector of a rotation matrix (robust at 0 and pi)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    c = min(1.0, max(-1.0, 0.5 * (tr - 1.0)))
    vx, vy, vz = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]
    angle = np.arccos(c)
    if angle < 1e-6:
        out[0], out[1], out[2] = 0.5 * vx, 0.5 * vy, 0.5 * vz
    elif angle < np.pi - 1e-4:
        k = angle / (2.0 * np.sin(angle))
        out[0], out[1], out[2] = k * vx, k * vy, k * vz
    else:  # near pi: axis from the largest diagonal of (R + I) / 2
        d0, d1, d2 = m[0, 0], m[1, 1], m[2, 2]
        if d0 >= d1 and d0 >= d2:
            x = np.sqrt(max(0.0, 0.5 * (d0 + 1.0)))
            y, z = (m[0, 1] + m[1, 0]) / (4.0 * x), (m[0, 2] + m[2, 0]) / (4.0 * x)
        elif d1 >= d2:
            y = np.sqrt(max(0.0, 0.5 * (d1 + 1.0)))
            x, z = (m[0, 1] + m[1, 0]) / (4.0 * y), (m[1, 2] + m[2, 1]) / (4.0 * y)
        else:
            z = np.sqrt(max(0.0, 0.5 * (d2 + 1.0)))
            x, y = (m[0, 2] + m[2, 0]) / (4.0 * z), (m[1, 2] + m[2, 1]) / (4.0 * z)
        if x * vx + y * vy + z * vz < 0.0:
            x, y, z = -x, -y, -z
        norm = np.sqrt(x * x + y * y + z * z)
        out[0], out[1], out[2] = angle * x / norm, angle * y / norm, angle * z / norm


@numba.njit(cache=True, nogil=True)
def exp_so3_left(w, rot, out):
    """out = exp([w]x) rot (Rodrigues)."""
    theta2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    if theta2 < 1e-16:  # series: sin(t)/t = 1 - t^2/6, (1 - cos t)/t^2 = 1/2 - t^2/24 (to double precision here)
        s, c1 = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        theta = np.sqrt(theta2)
        s, c1 = np.sin(theta) / theta, (1.0 - np.cos(theta)) / theta2
    wx, wy, wz = w[0], w[1], w[2]
    e00, e11, e22 = 1.0 - c1 * (wy * wy + wz * wz), 1.0 - c1 * (wx * wx + wz * wz), 1.0 - c1 * (wx * wx + wy * wy)
    e01, e10 = -s * wz + c1 * wx * wy, s * wz + c1 * wx * wy
    e02, e20 = s * wy + c1 * wx * wz, -s * wy + c1 * wx * wz
    e12, e21 = -s * wx + c1 * wy * wz, s * wx + c1 * wy * wz
    for j in range(3):
        r0, r1, r2 = rot[0, j], rot[1, j], rot[2, j]
        out[0, j] = e00 * r0 + e01 * r1 + e02 * r2
        out[1, j] = e10 * r0 + e11 * r1 + e12 * r2
        out[2, j] = e20 * r0 + e21 * r1 + e22 * r2

