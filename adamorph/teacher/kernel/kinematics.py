"""Forward kinematics and point Jacobians of one frame, on the kinematic tree as flat arrays.

The maths is ``adamorph.robots.kinematics``'s (tests check both against it to 1e-9), walking only
the bodies and Jacobian columns the tracked points need.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from adamorph import geometry as geo
from adamorph.robots.tree import HINGE, KinematicTree


FK_SKIP, FK_GENERAL, FK_IDENTITY = 0, 1, 2  # how the per-frame FK treats a body


class CompiledTree(NamedTuple):
    """The kinematic tree as flat arrays, plus each tracked point's non-zero Jacobian columns
    (a named tuple, so that the compiled kernels take it as one argument)."""

    parent: np.ndarray  # (nbody,) int64
    fk_kind: np.ndarray  # (nbody,) int64: FK_SKIP, FK_GENERAL or FK_IDENTITY (see compile_tree)
    body_pos: np.ndarray  # (nbody, 3)
    body_rot: np.ndarray  # (nbody, 3, 3) rotation relative to the parent
    joint_start: np.ndarray  # (nbody,) first dof index of the body's joints
    joint_end: np.ndarray  # (nbody,) one past the last
    joint_hinge: np.ndarray  # (N,) bool
    joint_axis: np.ndarray  # (N, 3) body frame
    joint_anchor: np.ndarray  # (N, 3) body frame
    joint_ref: np.ndarray  # (N,)
    root_body: int
    column_ptr: np.ndarray  # (P + 1,) CSR over the tracked points (mapped bodies, then feet)
    columns: np.ndarray  # state columns (0..5 root, 6 + k dof k) each point depends on


def compile_tree(tree: KinematicTree, point_bodies: np.ndarray) -> CompiledTree:
    """Flatten the tree; each point's columns come out sorted (the kernels rely on it)."""
    starts = np.zeros(tree.nbody, dtype=np.int64)
    ends = np.zeros(tree.nbody, dtype=np.int64)
    for b, joints in enumerate(tree.body_joints):
        if joints:
            if list(joints) != list(range(joints[0], joints[0] + len(joints))):
                raise ValueError(f"body {tree.body_names[b]}: joints are not contiguous dofs")
            starts[b], ends[b] = joints[0], joints[0] + len(joints)
    ptr, cols = [0], []
    for b in point_bodies:
        own = ([0, 1, 2, 3, 4, 5] if tree.under_root[b] else []) + [6 + k for k in np.flatnonzero(tree.ancestor[b])]
        cols.extend(own)
        ptr.append(len(cols))
    # The per-frame FK visits only the bodies the tracked points hang from (TALOS: 31 of 61,
    # G1 with hands: 30 of 45), and skips the product with a body's fixed rotation where that is
    # the identity (most MJCF bodies): about a third of the per-frame evaluation is FK.
    body_rot = geo.quat_wxyz_to_matrix(np.asarray(tree.body_quat, dtype=np.float64))
    fk_kind = np.full(tree.nbody, FK_SKIP, dtype=np.int64)
    for b in point_bodies:
        while b > 0 and fk_kind[b] == FK_SKIP:
            fk_kind[b] = FK_IDENTITY if np.array_equal(body_rot[b], np.eye(3)) else FK_GENERAL
            b = tree.parent[b]
    return CompiledTree(
        parent=tree.parent.astype(np.int64), fk_kind=fk_kind,
        body_pos=np.ascontiguousarray(tree.body_pos, dtype=np.float64),
        body_rot=body_rot,
        joint_start=starts, joint_end=ends, joint_hinge=np.asarray(tree.joint_type == HINGE),
        joint_axis=np.ascontiguousarray(tree.joint_axis, dtype=np.float64),
        joint_anchor=np.ascontiguousarray(tree.joint_anchor, dtype=np.float64),
        joint_ref=np.asarray(tree.joint_ref, dtype=np.float64), root_body=int(tree.root_body),
        column_ptr=np.asarray(ptr, dtype=np.int64), columns=np.asarray(cols, dtype=np.int64))


@numba.njit(cache=True, nogil=True)
def frame_fk(tree, root_p, root_r, q, bpos, brot, axis_w, anchor_w, tmp):
    """FK of one frame (q relative to joint_ref) into bpos (nb,3), brot (nb,3,3), axis_w, anchor_w
    for the bodies tree.fk_kind asks for (the others are left as they were); tmp: (3, 3) work array."""
    parent, fk_kind, body_pos, body_rot = tree.parent, tree.fk_kind, tree.body_pos, tree.body_rot
    joint_start, joint_end, joint_hinge = tree.joint_start, tree.joint_end, tree.joint_hinge
    joint_axis, joint_anchor, root_body = tree.joint_axis, tree.joint_anchor, tree.root_body
    nb = parent.shape[0]
    for b in range(nb):
        if b == 0:
            for i in range(3):
                bpos[0, i] = 0.0
                for j in range(3):
                    brot[0, i, j] = 1.0 if i == j else 0.0
            continue
        if b == root_body:
            for i in range(3):
                bpos[b, i] = root_p[i]
                for j in range(3):
                    brot[b, i, j] = root_r[i, j]
            continue
        kind = fk_kind[b]
        if kind == FK_SKIP:  # no tracked point below this body
            continue
        pb = parent[b]
        for i in range(3):
            bpos[b, i] = bpos[pb, i] + brot[pb, i, 0] * body_pos[b, 0] + brot[pb, i, 1] * body_pos[b, 1] \
                + brot[pb, i, 2] * body_pos[b, 2]
            if kind == FK_IDENTITY:
                for j in range(3):
                    brot[b, i, j] = brot[pb, i, j]
            else:
                for j in range(3):
                    brot[b, i, j] = brot[pb, i, 0] * body_rot[b, 0, j] + brot[pb, i, 1] * body_rot[b, 1, j] \
                        + brot[pb, i, 2] * body_rot[b, 2, j]
        for k in range(joint_start[b], joint_end[b]):
            ax, ay, az = joint_axis[k, 0], joint_axis[k, 1], joint_axis[k, 2]
            for i in range(3):
                axis_w[k, i] = brot[b, i, 0] * ax + brot[b, i, 1] * ay + brot[b, i, 2] * az
                anchor_w[k, i] = bpos[b, i] + brot[b, i, 0] * joint_anchor[k, 0] + brot[b, i, 1] * joint_anchor[k, 1] \
                    + brot[b, i, 2] * joint_anchor[k, 2]
            if joint_hinge[k]:
                s, c1 = np.sin(q[k]), 1.0 - np.cos(q[k])
                # Rodrigues: rot = I + s K + (1 - c) K^2 for the body-frame axis.
                rj00 = 1.0 - c1 * (ay * ay + az * az)
                rj11 = 1.0 - c1 * (ax * ax + az * az)
                rj22 = 1.0 - c1 * (ax * ax + ay * ay)
                rj01, rj10 = -s * az + c1 * ax * ay, s * az + c1 * ax * ay
                rj02, rj20 = s * ay + c1 * ax * az, -s * ay + c1 * ax * az
                rj12, rj21 = -s * ax + c1 * ay * az, s * ax + c1 * ay * az
                for i in range(3):
                    r0, r1, r2 = brot[b, i, 0], brot[b, i, 1], brot[b, i, 2]
                    tmp[i, 0] = r0 * rj00 + r1 * rj10 + r2 * rj20
                    tmp[i, 1] = r0 * rj01 + r1 * rj11 + r2 * rj21
                    tmp[i, 2] = r0 * rj02 + r1 * rj12 + r2 * rj22
                for i in range(3):
                    for j in range(3):
                        brot[b, i, j] = tmp[i, j]
                for i in range(3):
                    bpos[b, i] = anchor_w[k, i] - (brot[b, i, 0] * joint_anchor[k, 0] + brot[b, i, 1] * joint_anchor[k, 1]
                                                   + brot[b, i, 2] * joint_anchor[k, 2])
            else:
                for i in range(3):
                    bpos[b, i] += axis_w[k, i] * q[k]



@numba.njit(cache=True, nogil=True)
def point_jacobian(x, root_pos, cols, c0, c1, joint_hinge, axis_w, anchor_w, jac):
    """Position Jacobian columns (3, ncols) of world point x for the columns cols[c0:c1]."""
    for c in range(c0, c1):
        col = cols[c]
        out = c - c0
        if col < 3:
            for i in range(3):
                jac[i, out] = 1.0 if i == col else 0.0
        elif col < 6:
            # d x / d w_col = e_col x (x - root)
            rx, ry, rz = x[0] - root_pos[0], x[1] - root_pos[1], x[2] - root_pos[2]
            if col == 3:
                jac[0, out], jac[1, out], jac[2, out] = 0.0, -rz, ry
            elif col == 4:
                jac[0, out], jac[1, out], jac[2, out] = rz, 0.0, -rx
            else:
                jac[0, out], jac[1, out], jac[2, out] = -ry, rx, 0.0
        else:
            k = col - 6
            a0, a1, a2 = axis_w[k, 0], axis_w[k, 1], axis_w[k, 2]
            if joint_hinge[k]:
                d0, d1, d2 = x[0] - anchor_w[k, 0], x[1] - anchor_w[k, 1], x[2] - anchor_w[k, 2]
                jac[0, out], jac[1, out], jac[2, out] = a1 * d2 - a2 * d1, a2 * d0 - a0 * d2, a0 * d1 - a1 * d0
            else:
                jac[0, out], jac[1, out], jac[2, out] = a0, a1, a2



@numba.njit(cache=True, nogil=True)
def rotation_jacobian(cols, c0, c1, joint_hinge, axis_w, jac):
    """World angular Jacobian columns (rows 3-5 of jac) of a body for the columns cols[c0:c1]."""
    for c in range(c0, c1):
        col = cols[c]
        out = c - c0
        if col < 3:
            jac[3, out], jac[4, out], jac[5, out] = 0.0, 0.0, 0.0
        elif col < 6:
            for i in range(3):
                jac[3 + i, out] = 1.0 if i == col - 3 else 0.0
        else:
            k = col - 6
            for i in range(3):
                jac[3 + i, out] = axis_w[k, i] if joint_hinge[k] else 0.0


@numba.njit(cache=True, nogil=True)
def summed_rotation_offsets(tree, root_p, root_r, dof, map_ids, target_rot, out):
    """out (M, 3, 3) = sum over frames of R*_m(t)^T R_m(t): each mapped body's rotation relative
    to its target, in the target's frame, summed (``geometry.chordal_mean`` of it is the mean).
    Compiled: the FK of all frames in NumPy (``Robot.fk``) was a noticeable share of a solve."""
    nb, ndof = tree.parent.shape[0], tree.joint_ref.shape[0]
    bpos, brot, tmp, qrel = np.empty((nb, 3)), np.empty((nb, 3, 3)), np.empty((3, 3)), np.empty(max(ndof, 1))
    axis_w, anchor_w = np.zeros((max(ndof, 1), 3)), np.zeros((max(ndof, 1), 3))
    out[:] = 0.0
    for t in range(root_p.shape[0]):
        for k in range(ndof):
            qrel[k] = dof[t, k] - tree.joint_ref[k]
        frame_fk(tree, root_p[t], root_r[t], qrel, bpos, brot, axis_w, anchor_w, tmp)
        for m in range(map_ids.shape[0]):
            b = map_ids[m]
            for i in range(3):
                for j in range(3):
                    out[m, i, j] += target_rot[t, m, 0, i] * brot[b, 0, j] + target_rot[t, m, 1, i] * brot[b, 1, j] \
                        + target_rot[t, m, 2, i] * brot[b, 2, j]
