"""``kinematics.forward_kinematics_full`` compiled (numba): the loop over frames and bodies.

Imported on first use only (``import adamorph.model`` stays free of numba). Written with scalar
arithmetic into preallocated outputs: numba allocates for every array expression, and with
allocations the kernel was no faster than the numpy version.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def body_frames(parent, body_pos, local_rot, root_body, joint_start, joint_list, joint_hinge, joint_axis, joint_anchor,
                axis_skew, axis_skew2, root_pos, root_rot, q, out_pos, out_rot, out_axis, out_anchor):
    """Every body's world frame and every dof joint's world axis/anchor, frame by frame."""
    frames, bodies = out_pos.shape[0], out_pos.shape[1]
    r = np.empty((3, 3))
    a = np.empty((3, 3))
    b2 = np.empty((3, 3))
    for t in range(frames):
        for i in range(3):
            out_pos[t, 0, i] = 0.0
            for j in range(3):
                out_rot[t, 0, i, j] = 1.0 if i == j else 0.0
        for b in range(1, bodies):
            if b == root_body:  # a free joint replaces the body's own offset (as in MuJoCo)
                for i in range(3):
                    out_pos[t, b, i] = root_pos[t, i]
                    for j in range(3):
                        out_rot[t, b, i, j] = root_rot[t, i, j]
                continue
            p = parent[b]
            px = out_pos[t, p, 0] + out_rot[t, p, 0, 0] * body_pos[b, 0] + out_rot[t, p, 0, 1] * body_pos[b, 1] + out_rot[t, p, 0, 2] * body_pos[b, 2]
            py = out_pos[t, p, 1] + out_rot[t, p, 1, 0] * body_pos[b, 0] + out_rot[t, p, 1, 1] * body_pos[b, 1] + out_rot[t, p, 1, 2] * body_pos[b, 2]
            pz = out_pos[t, p, 2] + out_rot[t, p, 2, 0] * body_pos[b, 0] + out_rot[t, p, 2, 1] * body_pos[b, 1] + out_rot[t, p, 2, 2] * body_pos[b, 2]
            for i in range(3):
                for j in range(3):
                    r[i, j] = out_rot[t, p, i, 0] * local_rot[b, 0, j] + out_rot[t, p, i, 1] * local_rot[b, 1, j] + out_rot[t, p, i, 2] * local_rot[b, 2, j]
            for idx in range(joint_start[b], joint_start[b + 1]):
                k = joint_list[idx]
                ax = r[0, 0] * joint_axis[k, 0] + r[0, 1] * joint_axis[k, 1] + r[0, 2] * joint_axis[k, 2]
                ay = r[1, 0] * joint_axis[k, 0] + r[1, 1] * joint_axis[k, 1] + r[1, 2] * joint_axis[k, 2]
                az = r[2, 0] * joint_axis[k, 0] + r[2, 1] * joint_axis[k, 1] + r[2, 2] * joint_axis[k, 2]
                out_axis[t, k, 0], out_axis[t, k, 1], out_axis[t, k, 2] = ax, ay, az
                nx = px + r[0, 0] * joint_anchor[k, 0] + r[0, 1] * joint_anchor[k, 1] + r[0, 2] * joint_anchor[k, 2]
                ny = py + r[1, 0] * joint_anchor[k, 0] + r[1, 1] * joint_anchor[k, 1] + r[1, 2] * joint_anchor[k, 2]
                nz = pz + r[2, 0] * joint_anchor[k, 0] + r[2, 1] * joint_anchor[k, 1] + r[2, 2] * joint_anchor[k, 2]
                out_anchor[t, k, 0], out_anchor[t, k, 1], out_anchor[t, k, 2] = nx, ny, nz
                if joint_hinge[k]:
                    # Rodrigues, R @ (I + s K + (1-c) K^2), with K the joint axis's skew matrix.
                    s, c = np.sin(q[t, k]), 1.0 - np.cos(q[t, k])
                    for i in range(3):
                        for j in range(3):
                            a[i, j] = r[i, 0] * axis_skew[k, 0, j] + r[i, 1] * axis_skew[k, 1, j] + r[i, 2] * axis_skew[k, 2, j]
                            b2[i, j] = r[i, 0] * axis_skew2[k, 0, j] + r[i, 1] * axis_skew2[k, 1, j] + r[i, 2] * axis_skew2[k, 2, j]
                    for i in range(3):
                        for j in range(3):
                            r[i, j] = r[i, j] + s * a[i, j] + c * b2[i, j]
                    px = nx - (r[0, 0] * joint_anchor[k, 0] + r[0, 1] * joint_anchor[k, 1] + r[0, 2] * joint_anchor[k, 2])
                    py = ny - (r[1, 0] * joint_anchor[k, 0] + r[1, 1] * joint_anchor[k, 1] + r[1, 2] * joint_anchor[k, 2])
                    pz = nz - (r[2, 0] * joint_anchor[k, 0] + r[2, 1] * joint_anchor[k, 1] + r[2, 2] * joint_anchor[k, 2])
                else:  # slide
                    px, py, pz = px + ax * q[t, k], py + ay * q[t, k], pz + az * q[t, k]
            out_pos[t, b, 0], out_pos[t, b, 1], out_pos[t, b, 2] = px, py, pz
            for i in range(3):
                for j in range(3):
                    out_rot[t, b, i, j] = r[i, j]
