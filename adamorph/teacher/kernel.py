r"""Compiled per-frame kernels of the teacher's Gauss-Newton system (numba).

Why compiled: per frame the problem is small (tens of bodies, n = 6 + N <= 50 unknowns) and
*sparse*: a foot's Jacobian touches the root and its own leg, about a third of the columns. The
NumPy version (``kinematics.jacobians`` + a dense batched J^T W J) spends its time on array
temporaries and on the zero columns; one loop per frame that walks each tracked point's own
chain and accumulates only the non-zero products builds G1's 290-frame walk system in ~3 ms
against ~35-50 ms for the NumPy version (measured here). The maths is the same as ``adamorph.robots.kinematics`` (tests check
the compiled FK and Jacobian-based normal equations against it to 1e-9).

Conventions (as in ``solver.py``): unknowns per frame ``[dp (3), dw (3, world frame), dq (N)]``;
root update R <- exp(dw) R; rotation residual log(R_b R*_b^T) with the world angular Jacobian
(the Gauss-Newton approximation that ignores the right Jacobian of log).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from adamorph import geometry as geo
from adamorph.robots.tree import HINGE, KinematicTree


# Lets LLVM vectorise the dot products (sums in a different order); no finite-math assumptions, so
# the positive-definiteness test still sees a NaN.
REASSOCIATE = {"reassoc", "contract"}


FK_SKIP, FK_GENERAL, FK_IDENTITY = 0, 1, 2  # how the per-frame FK treats a body


@dataclass(frozen=True)
class CompiledTree:
    """The kinematic tree as flat arrays, plus each tracked point's non-zero Jacobian columns."""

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


@numba.njit(cache=True, fastmath=False, nogil=True)
def _log_so3(m: np.ndarray, out: np.ndarray) -> None:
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
def _frame_fk(parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge, joint_axis, joint_anchor,
              root_body, root_p, root_r, q, bpos, brot, axis_w, anchor_w, tmp):
    """FK of one frame (q relative to joint_ref) into bpos (nb,3), brot (nb,3,3), axis_w, anchor_w
    for the bodies fk_kind asks for (the others are left as they were); tmp: (3, 3) work array."""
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
        if kind == 0:  # FK_SKIP: no tracked point below this body
            continue
        pb = parent[b]
        for i in range(3):
            bpos[b, i] = bpos[pb, i] + brot[pb, i, 0] * body_pos[b, 0] + brot[pb, i, 1] * body_pos[b, 1] \
                + brot[pb, i, 2] * body_pos[b, 2]
            if kind == 2:  # FK_IDENTITY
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
def _point_jacobian(x, root_pos, cols, c0, c1, joint_hinge, axis_w, anchor_w, jac):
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
def _accumulate(jac, res, w, cols, c0, c1, hess, grad, with_hess):
    """grad[cols] += w J^T r and (with_hess) hess[cols, cols] += w J^T J (upper triangle), for 3 rows."""
    m = c1 - c0
    for a in range(m):
        ca = cols[c0 + a]
        grad[ca] += w * (jac[0, a] * res[0] + jac[1, a] * res[1] + jac[2, a] * res[2])
        if not with_hess:
            continue
        wa0, wa1, wa2 = w * jac[0, a], w * jac[1, a], w * jac[2, a]
        row = hess[ca]
        for b in range(a, m):  # columns are sorted, so (ca, cb) is in the upper triangle
            row[cols[c0 + b]] += wa0 * jac[0, b] + wa1 * jac[1, b] + wa2 * jac[2, b]


@numba.njit(cache=True, nogil=True)
def _accumulate_pose(jac, res, rot_res, w_p, w_r, cols, c0, c1, hess, grad, with_hess):
    """``_accumulate`` of a position (jac rows 0-2, res) and a rotation residual (rows 3-5,
    rot_res) on the same columns in one pass: half the scattered read-modify-writes of hess,
    which are what the per-frame build spends its time on."""
    m = c1 - c0
    for a in range(m):
        ca = cols[c0 + a]
        grad[ca] += w_p * (jac[0, a] * res[0] + jac[1, a] * res[1] + jac[2, a] * res[2]) \
            + w_r * (jac[3, a] * rot_res[0] + jac[4, a] * rot_res[1] + jac[5, a] * rot_res[2])
        if not with_hess:
            continue
        pa0, pa1, pa2 = w_p * jac[0, a], w_p * jac[1, a], w_p * jac[2, a]
        ra0, ra1, ra2 = w_r * jac[3, a], w_r * jac[4, a], w_r * jac[5, a]
        row = hess[ca]
        for b in range(a, m):
            row[cols[c0 + b]] += pa0 * jac[0, b] + pa1 * jac[1, b] + pa2 * jac[2, b] \
                + ra0 * jac[3, b] + ra1 * jac[4, b] + ra2 * jac[5, b]


@numba.njit(cache=True, nogil=True)
def _accumulate_root(jac, res, rot_res, w_p, w_r, with_rot, x, root_pos, cols, c0, c1, hess, grad, with_hess):
    """The root's share (columns 0-5) of ``_accumulate_pose`` for a point below the root, in
    closed form. The root's Jacobian columns are known: position rows [I, -[r]x] with
    r = x - root, rotation rows [0, I]. So the root-root block is w_p [[I, -[r]x], [[r]x,
    |r|^2 I - r r^T]] + w_r [[0, 0], [0, I]], and each joint column (jac[:, j] for
    cols[c0 + j]) meets the root as [w_p a; r x (w_p a) + w_r omega]. On a typical 11-column
    point this is about a third of the products of the generic loop, which the per-frame
    build spends most of its time on."""
    r0, r1, r2 = x[0] - root_pos[0], x[1] - root_pos[1], x[2] - root_pos[2]
    e0, e1, e2 = w_p * res[0], w_p * res[1], w_p * res[2]
    grad[0] += e0
    grad[1] += e1
    grad[2] += e2
    grad[3] += r1 * e2 - r2 * e1
    grad[4] += r2 * e0 - r0 * e2
    grad[5] += r0 * e1 - r1 * e0
    if with_rot:
        grad[3] += w_r * rot_res[0]
        grad[4] += w_r * rot_res[1]
        grad[5] += w_r * rot_res[2]
    if not with_hess:
        return
    rr = w_r if with_rot else 0.0
    hess[0, 0] += w_p
    hess[1, 1] += w_p
    hess[2, 2] += w_p
    hess[0, 4] += w_p * r2
    hess[0, 5] -= w_p * r1
    hess[1, 3] -= w_p * r2
    hess[1, 5] += w_p * r0
    hess[2, 3] += w_p * r1
    hess[2, 4] -= w_p * r0
    hess[3, 3] += w_p * (r1 * r1 + r2 * r2) + rr
    hess[4, 4] += w_p * (r0 * r0 + r2 * r2) + rr
    hess[5, 5] += w_p * (r0 * r0 + r1 * r1) + rr
    hess[3, 4] -= w_p * r0 * r1
    hess[3, 5] -= w_p * r0 * r2
    hess[4, 5] -= w_p * r1 * r2
    for j in range(c1 - c0):
        cb = cols[c0 + j]
        a0, a1, a2 = w_p * jac[0, j], w_p * jac[1, j], w_p * jac[2, j]
        hess[0, cb] += a0
        hess[1, cb] += a1
        hess[2, cb] += a2
        m0, m1, m2 = r1 * a2 - r2 * a1, r2 * a0 - r0 * a2, r0 * a1 - r1 * a0
        if with_rot:
            m0 += w_r * jac[3, j]
            m1 += w_r * jac[4, j]
            m2 += w_r * jac[5, j]
        hess[3, cb] += m0
        hess[4, cb] += m1
        hess[5, cb] += m2


@numba.njit(cache=True, nogil=True)
def _frame_scratch(nb, ndof):
    """Work arrays of ``_evaluate_frame``, allocated once per kernel call."""
    n = 6 + ndof
    return (np.empty((nb, 3)), np.empty((nb, 3, 3)), np.zeros((max(ndof, 1), 3)), np.zeros((max(ndof, 1), 3)),
            np.empty(max(ndof, 1)), np.empty((6, n)), np.empty(3), np.empty(3), np.empty((3, 3)), np.empty(3))


@numba.njit(cache=True, nogil=True)
def _evaluate_frame(build, t, parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge,
                    joint_axis, joint_anchor, joint_ref, root_body, column_ptr, columns, root_p_t, root_r_t,
                    dof_t, map_ids, points, w_pos, w_rot, target_pos, target_rot, foot_ids, foot_points,
                    planted, ground_w, ground_margin, contact_w, posture_w, posture, scratch, hess_t, grad_t,
                    foot_pos_t, foot_jxy_t):
    """One frame of ``evaluate_frames``: the state (root_p_t, root_r_t, dof_t) against target
    frame t. Returns (cost, keypoint error); fills foot_pos_t and, as build asks, grad_t,
    foot_jxy_t and hess_t (upper triangle)."""
    bpos, brot, axis_w, anchor_w, qrel, jac, x, res, err, rot_res = scratch
    ndof = joint_ref.shape[0]
    n = 6 + ndof
    num_mapped = map_ids.shape[0]
    for k in range(ndof):
        qrel[k] = dof_t[k] - joint_ref[k]
    # err (the rotation residual's 3 x 3, used only after the FK) doubles as the FK's work array.
    _frame_fk(parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge, joint_axis, joint_anchor,
              root_body, root_p_t, root_r_t, qrel, bpos, brot, axis_w, anchor_w, err)
    root_pos = bpos[root_body]
    total = 0.0
    kp = 0.0
    with_hess = build == 2
    if build:
        grad_t[:] = 0.0
        if with_hess:
            hess_t[:, :] = 0.0
    for m in range(num_mapped):
        b = map_ids[m]
        for i in range(3):
            x[i] = bpos[b, i] + brot[b, i, 0] * points[m, 0] + brot[b, i, 1] * points[m, 1] \
                + brot[b, i, 2] * points[m, 2]
            res[i] = x[i] - target_pos[t, m, i]
        sq = res[0] * res[0] + res[1] * res[1] + res[2] * res[2]
        kp += np.sqrt(sq)
        total += w_pos[m] * sq
        # rotation residual log(R_b R*^T)
        for i in range(3):
            for j in range(3):
                err[i, j] = brot[b, i, 0] * target_rot[t, m, j, 0] + brot[b, i, 1] * target_rot[t, m, j, 1] \
                    + brot[b, i, 2] * target_rot[t, m, j, 2]
        _log_so3(err, rot_res)
        total += w_rot[m] * (rot_res[0] ** 2 + rot_res[1] ** 2 + rot_res[2] ** 2)
        if build:
            c0, c1 = column_ptr[m], column_ptr[m + 1]
            # A point below the root: its first six columns are the root's (compile_tree),
            # handled in closed form; the generic loops below see the joint columns only.
            rooted = c1 - c0 >= 6 and columns[c0] == 0 and columns[c0 + 5] == 5
            if rooted:
                c0 += 6
            _point_jacobian(x, root_pos, columns, c0, c1, joint_hinge, axis_w, anchor_w, jac)
            if w_rot[m] > 0.0:
                for c in range(c0, c1):  # rotation rows 3..5 of the same columns
                    col = columns[c]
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
                _accumulate_pose(jac, res, rot_res, w_pos[m], w_rot[m], columns, c0, c1, hess_t, grad_t,
                                 with_hess)
            else:
                _accumulate(jac, res, w_pos[m], columns, c0, c1, hess_t, grad_t, with_hess)
            if rooted:
                _accumulate_root(jac, res, rot_res, w_pos[m], w_rot[m], w_rot[m] > 0.0, x, root_pos, columns,
                                 c0, c1, hess_t, grad_t, with_hess)
    for f in range(foot_ids.shape[0]):
        b = foot_ids[f]
        for i in range(3):
            x[i] = bpos[b, i] + brot[b, i, 0] * foot_points[f, 0] + brot[b, i, 1] * foot_points[f, 1] \
                + brot[b, i, 2] * foot_points[f, 2]
        foot_pos_t[f, 0], foot_pos_t[f, 1], foot_pos_t[f, 2] = x[0], x[1], x[2]
        z = x[2]
        wz = (ground_w if z < 0.0 else 0.0) + (contact_w if planted[t, f] else 0.0)
        total += wz * z * z
        # The ground penalty switches on at z = 0: a Gauss-Newton model that leaves it out for
        # points just above the ground lets a step push them through, and LM rejects it. So
        # the model (not the cost) already holds points within ground_margin (metres) of it.
        wz_model = (ground_w if z < ground_margin else 0.0) + (contact_w if planted[t, f] else 0.0)
        if build:
            c0, c1 = column_ptr[num_mapped + f], column_ptr[num_mapped + f + 1]
            _point_jacobian(x, root_pos, columns, c0, c1, joint_hinge, axis_w, anchor_w, jac)
            for c in range(n):
                foot_jxy_t[f, 0, c] = 0.0
                foot_jxy_t[f, 1, c] = 0.0
            for c in range(c0, c1):
                col = columns[c]
                foot_jxy_t[f, 0, col] = jac[0, c - c0]
                foot_jxy_t[f, 1, col] = jac[1, c - c0]
            if wz_model > 0.0:
                for a in range(c0, c1):
                    ca = columns[a]
                    grad_t[ca] += wz * jac[2, a - c0] * z
                    if not with_hess:
                        continue
                    for bb in range(a, c1):
                        hess_t[ca, columns[bb]] += wz_model * jac[2, a - c0] * jac[2, bb - c0]
    for k in range(ndof):
        d = dof_t[k] - posture[k]
        total += posture_w * d * d
        if build:
            grad_t[6 + k] += posture_w * d
            if with_hess:
                hess_t[6 + k, 6 + k] += posture_w
    return total, kp / max(num_mapped, 1)


@numba.njit(cache=True, nogil=True)
def evaluate_frames(build, parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge,
                    joint_axis, joint_anchor, joint_ref, root_body, column_ptr, columns, root_p, root_r, dof,
                    map_ids, points, w_pos, w_rot, target_pos, target_rot, foot_ids, foot_points, planted,
                    ground_w, ground_margin, contact_w, posture_w, posture, cost, hess, grad, foot_pos,
                    foot_jxy, keypoint_error):
    """Per-frame cost terms (tracking, ground, contact height, posture); build = 1 adds the
    gradient and the feet's xy Jacobians, build = 2 also the frame's normal-matrix block (upper
    triangle). cost (T,), foot_pos (T,4,3: world toe/heel points) and keypoint_error (T,) are
    overwritten; hess (T,n,n), grad (T,n), foot_jxy (T,4,2,n) are zeroed here when they are built.
    """
    scratch = _frame_scratch(parent.shape[0], joint_ref.shape[0])
    for t in range(root_p.shape[0]):
        cost[t], keypoint_error[t] = _evaluate_frame(
            build, t, parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge, joint_axis,
            joint_anchor, joint_ref, root_body, column_ptr, columns, root_p[t], root_r[t], dof[t], map_ids,
            points, w_pos, w_rot, target_pos, target_rot, foot_ids, foot_points, planted, ground_w,
            ground_margin, contact_w, posture_w, posture, scratch, hess[t], grad[t], foot_pos[t], foot_jxy[t])


@numba.njit(cache=True, nogil=True)
def summed_rotation_offsets(parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge,
                            joint_axis, joint_anchor, joint_ref, root_body, root_p, root_r, dof, map_ids,
                            target_rot, out):
    """out (M, 3, 3) = sum over frames of R*_m(t)^T R_m(t): each mapped body's rotation relative
    to its target, in the target's frame, summed (``geometry.chordal_mean`` of it is the mean).
    The FK of all frames in NumPy (``Robot.fk``) took 3 ms of a 60 ms solve."""
    bpos, brot, axis_w, anchor_w, qrel, _, _, _, tmp, _ = _frame_scratch(parent.shape[0], joint_ref.shape[0])
    out[:] = 0.0
    for t in range(root_p.shape[0]):
        for k in range(joint_ref.shape[0]):
            qrel[k] = dof[t, k] - joint_ref[k]
        _frame_fk(parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge, joint_axis,
                  joint_anchor, root_body, root_p[t], root_r[t], qrel, bpos, brot, axis_w, anchor_w, tmp)
        for m in range(map_ids.shape[0]):
            b = map_ids[m]
            for i in range(3):
                for j in range(3):
                    out[m, i, j] += target_rot[t, m, 0, i] * brot[b, 0, j] + target_rot[t, m, 1, i] * brot[b, 1, j] \
                        + target_rot[t, m, 2, i] * brot[b, 2, j]


@numba.njit(cache=True, nogil=True)
def add_sliding(pairs, planted, weight, foot_pos, foot_jxy, column_ptr, columns, first_foot, hess, grad, with_hess):
    """Planted-foot sliding xy_c(t+1) - xy_c(t) for each frame pair k in ``pairs`` (both frames
    planted): adds to grad and (with_hess) to the per-frame blocks hess (upper triangles) of both
    frames; the coupling between them is ``add_sliding_coupling``'s. Returns the sliding cost.

    Points 2k and 2k+1 (toe and heel of foot k, the solver's layout) lie on one body, so they
    share their Jacobian columns (CSR entry first_foot + point): the up to four residual rows of
    a foot (two points x two axes, ``_foot_rows``) are summed per matrix entry, so each entry is
    read and written once per foot, not once per row (those scattered updates are the cost)."""
    total = 0.0
    rows = _foot_row_buffers(column_ptr, first_foot, foot_pos.shape[1])
    weighted_next, weighted_this, plain_next, plain_this, residual = rows
    for idx in range(pairs.shape[0]):
        t = pairs[idx]
        for foot in range(foot_pos.shape[1] // 2):
            c0, c1 = column_ptr[first_foot + 2 * foot], column_ptr[first_foot + 2 * foot + 1]
            count = _foot_rows(t, foot, planted, weight, foot_pos, foot_jxy, columns, c0, c1, rows)
            for row in range(count):
                r = residual[row]
                total += weight * r * r
                for ia in range(c0, c1):
                    i = columns[ia]
                    grad[t + 1, i] += weighted_next[row, ia - c0] * r
                    grad[t, i] -= weighted_this[row, ia - c0] * r
            if count == 0 or not with_hess:
                continue
            for ia in range(c0, c1):
                i, u = columns[ia], ia - c0
                upper_next, upper_this = hess[t + 1, i], hess[t, i]
                for ja in range(ia, c1):  # columns are sorted: (i, j) in the upper triangle
                    j, v = columns[ja], ja - c0
                    s_next = s_this = 0.0
                    for row in range(count):
                        s_next += weighted_next[row, u] * plain_next[row, v]
                        s_this += weighted_this[row, u] * plain_this[row, v]
                    upper_next[j] += s_next
                    upper_this[j] += s_this
    return total


@numba.njit(cache=True, nogil=True)
def _foot_row_buffers(column_ptr, first_foot, points):
    """Work arrays of ``_foot_rows``: four (4, most columns of a foot point) and one (4,)."""
    most = 0
    for f in range(points):
        most = max(most, column_ptr[first_foot + f + 1] - column_ptr[first_foot + f])
    return np.empty((4, most)), np.empty((4, most)), np.empty((4, most)), np.empty((4, most)), np.empty(4)


@numba.njit(cache=True, nogil=True)
def _foot_rows(t, foot, planted, weight, foot_pos, foot_jxy, columns, c0, c1, rows):
    """The sliding residual rows of foot ``foot`` between frames t and t+1, on its columns
    columns[c0:c1]: for each of its points planted in both frames and each horizontal axis,
    weight * J(t+1), weight * J(t), J(t+1), J(t) and the residual, into ``rows``
    (``_foot_row_buffers``). Returns how many rows (0-4)."""
    weighted_next, weighted_this, plain_next, plain_this, residual = rows
    count = 0
    for f in range(2 * foot, 2 * foot + 2):
        if not (planted[t, f] and planted[t + 1, f]):
            continue
        for ax in range(2):
            residual[count] = foot_pos[t + 1, f, ax] - foot_pos[t, f, ax]
            a, b = foot_jxy[t + 1, f, ax], foot_jxy[t, f, ax]
            for ia in range(c0, c1):
                col = columns[ia]
                plain_next[count, ia - c0], plain_this[count, ia - c0] = a[col], b[col]
                weighted_next[count, ia - c0], weighted_this[count, ia - c0] = weight * a[col], weight * b[col]
            count += 1
    return count


@numba.njit(cache=True, nogil=True)
def add_sliding_coupling(pairs, planted, weight, foot_pos, foot_jxy, column_ptr, columns, first_foot, position,
                         near):
    """The sliding terms' coupling A[t, t+1] -= w J(t)^T J(t+1) of each pair k in ``pairs``
    (both frames planted), added straight into the frame blocks near (T-1, m, m) of
    ``fill_blocks``; position (n,): each unknown's index among the solved ones, -1 if not
    solved. Written here rather than kept as (T-1, n, n) blocks per evaluation: that was 2.8 MB
    of zeroing, writing and reading per G1 walk factorisation, for blocks that are nonzero only
    on a foot's columns. Toe and heel rows are summed per foot, as in ``add_sliding``."""
    rows = _foot_row_buffers(column_ptr, first_foot, foot_jxy.shape[1])
    weighted_this, plain_next = rows[1], rows[2]
    for idx in range(pairs.shape[0]):
        t = pairs[idx]
        coupling = near[t]
        for foot in range(foot_jxy.shape[1] // 2):
            c0, c1 = column_ptr[first_foot + 2 * foot], column_ptr[first_foot + 2 * foot + 1]
            count = _foot_rows(t, foot, planted, weight, foot_pos, foot_jxy, columns, c0, c1, rows)
            for ia in range(c0, c1):
                i, u = position[columns[ia]], ia - c0
                if count == 0 or i < 0:
                    continue
                row = coupling[i]
                for ja in range(c0, c1):
                    j, v = position[columns[ja]], ja - c0
                    if j < 0:
                        continue
                    s_cross = 0.0
                    for r in range(count):
                        s_cross += weighted_this[r, u] * plain_next[r, v]
                    row[j] -= s_cross


@numba.njit(cache=True, nogil=True)
def sliding_cost(planted, weight, foot_pos):
    total = 0.0
    for t in range(foot_pos.shape[0] - 1):
        for f in range(foot_pos.shape[1]):
            if planted[t, f] and planted[t + 1, f]:
                for ax in range(2):
                    r = foot_pos[t + 1, f, ax] - foot_pos[t, f, ax]
                    total += weight * r * r
    return total


@numba.njit(cache=True, nogil=True)
def fill_blocks(hess, solved, w_v, w_a, diag, near, far):
    """The Gauss-Newton matrix as frame blocks (every entry written once, no zeroing pass).

    The matrix is block-pentadiagonal with block size m = len(solved) (indices into a frame's n
    unknowns): diag[t] (m, m) = A[t, t], the per-frame block (hess[t] holds its upper
    triangle) plus the smoothness diagonal, stored full; near[t] (m, m) = A[t, t+1], here the
    velocity/acceleration diagonal (``add_sliding_coupling`` then adds the sliding terms');
    far[t] (m,) = the diagonal of A[t, t+2] (acceleration only, so it is all that block
    holds). w_v, w_a: (m,) velocity and acceleration weights of the solved unknowns."""
    frames, m = hess.shape[0], solved.shape[0]
    prefix = m == 0 or solved[m - 1] == m - 1  # sorted and unique: solved == 0..m-1
    accel = 1.0 if frames >= 3 else 0.0
    for t in range(frames):
        # Smoothness per unknown (rows of w_v D1^T D1 + w_a D2^T D2): how many velocity and
        # acceleration terms touch frame t, and the couplings to t+1 and t+2.
        n_vel = (1.0 if t >= 1 else 0.0) + (1.0 if t <= frames - 2 else 0.0)
        acc_diag = accel * ((1.0 if t <= frames - 3 else 0.0) + (4.0 if 1 <= t <= frames - 2 else 0.0)
                            + (1.0 if t >= 2 else 0.0))
        acc_near = accel * ((2.0 if t <= frames - 3 else 0.0) + (2.0 if t >= 1 else 0.0))
        block = diag[t]
        # Row-wise copies, then the mirror from the block itself (in cache): contiguous
        # loops where the solved unknowns are a prefix of the frame's (all robots but those
        # with joints that move no tracked point), 2x faster than one loop writing both halves.
        for i in range(m):
            source, row = hess[t, solved[i]], block[i]
            if prefix:
                for j in range(i, m):
                    row[j] = source[j]
            else:
                for j in range(i, m):
                    row[j] = source[solved[j]]
        for i in range(m):
            row = block[i]
            for j in range(i):
                row[j] = block[j, i]
            row[i] += n_vel * w_v[i] + acc_diag * w_a[i]
        if t + 1 < frames:
            coupling = near[t]
            for i in range(m):
                row = coupling[i]
                row[:] = 0.0
                row[i] = -w_v[i] - acc_near * w_a[i]
        if t + 2 < frames:
            for i in range(m):
                far[t, i] = accel * w_a[i]


@numba.njit(cache=True, nogil=True)
def freeze_variables(diag, near, far, variables):
    """Decouple the given unknowns (flat indices t * m + j: their rows and columns become
    identity) so that, with a zero gradient entry, the Newton step leaves them where they are:
    joints held at a limit."""
    frames, m = diag.shape[0], diag.shape[1]
    for v in variables:
        t, j = v // m, v % m
        for i in range(m):
            diag[t, i, j] = 0.0
            diag[t, j, i] = 0.0
            if t + 1 < frames:
                near[t, j, i] = 0.0
            if t >= 1:
                near[t - 1, i, j] = 0.0
        diag[t, j, j] = 1.0
        if t + 2 < frames:
            far[t, j] = 0.0
        if t >= 2:
            far[t - 2, j] = 0.0


@numba.njit(cache=True, nogil=True, fastmath=REASSOCIATE)
def factor_blocks(diag, near, far):
    """Block LDL^T (block Gaussian elimination) of the symmetric block-pentadiagonal matrix of
    ``fill_blocks``, in place: diag[t] becomes S_t^-1 (S_t = the block after the Schur updates
    of the frames before it) and near[t] the gain G_t = S_t^-1 A[t, t+1]; far is unchanged (no
    update reaches A[t, t+2]). Returns 0, or t + 1 where S_t is not positive definite.

    Why not LAPACK's banded Cholesky (dpbtrf, half-band 2m): it treats the whole band as dense
    and runs its small blocks at ~1.8 GFLOP/s here (31 ms for G1's 290-frame walk). A[t, t+2]
    is diagonal, so per frame this needs one m x m Cholesky and inverse plus two m x m
    products (BLAS): 2.5-3x faster, measured on the same matrices (docs/teacher.md)."""
    frames, m = diag.shape[0], diag.shape[1]
    low = np.zeros((m, m), dtype=diag.dtype)
    low_inv = np.zeros((m, m), dtype=diag.dtype)
    gain = np.empty((m, m), dtype=diag.dtype)
    update = np.empty((m, m), dtype=diag.dtype)
    for t in range(frames):
        block = diag[t]
        for j in range(m):  # S_t = L L^T, row by row (contiguous dot products)
            for i in range(j, m):
                s = block[i, j]
                for k in range(j):
                    s -= low[i, k] * low[j, k]
                if i == j:
                    if not s > 0.0:
                        return t + 1
                    low[j, j] = np.sqrt(s)
                else:
                    low[i, j] = s / low[j, j]
        for i in range(m):  # L^-1, lower, row by row
            for c in range(i + 1):
                low_inv[i, c] = 0.0
            for k in range(i):
                f = low[i, k]
                for c in range(k + 1):
                    low_inv[i, c] += f * low_inv[k, c]
            scale = 1.0 / low[i, i]
            for c in range(i):
                low_inv[i, c] *= -scale
            low_inv[i, i] = scale
        np.dot(low_inv.T, low_inv, block)  # S_t^-1 = L^-T L^-1
        if t + 1 < frames:
            coupling = near[t]
            np.dot(block, coupling, gain)
            np.dot(coupling.T, gain, update)
            following = diag[t + 1]
            for i in range(m):
                for j in range(m):
                    following[i, j] -= update[i, j]
            coupling[:, :] = gain
            if t + 2 < frames:
                weights = far[t]
                after = near[t + 1]  # A[t+1, t+2] -= G_t^T diag(far_t)
                for i in range(m):
                    for j in range(m):
                        after[i, j] -= gain[j, i] * weights[j]
                second = diag[t + 2]  # A[t+2, t+2] -= diag(far_t) S_t^-1 diag(far_t)
                for i in range(m):
                    for j in range(m):
                        second[i, j] -= weights[i] * block[i, j] * weights[j]
    return 0


@numba.njit(cache=True, nogil=True, fastmath=REASSOCIATE)
def solve_blocks(diag, near, far, rhs):
    """Solve A x = rhs (rhs (T, m), overwritten by x) with the factor of ``factor_blocks``."""
    frames, m = diag.shape[0], diag.shape[1]
    scratch = np.empty(m)
    for t in range(frames):  # forward elimination
        b = rhs[t]
        if t + 1 < frames:
            gain, nxt = near[t], rhs[t + 1]
            for i in range(m):
                f = b[i]
                for j in range(m):
                    nxt[j] -= gain[i, j] * f  # G_t^T b_t
        if t + 2 < frames:
            inverse, weights, after = diag[t], far[t], rhs[t + 2]
            for i in range(m):
                s = 0.0
                for j in range(m):
                    s += inverse[i, j] * b[j]
                after[i] -= weights[i] * s
    for t in range(frames - 1, -1, -1):  # back substitution: x_t = S^-1 (b - far x_{t+2}) - G x_{t+1}
        b = rhs[t]
        for i in range(m):
            scratch[i] = b[i] - (far[t, i] * rhs[t + 2, i] if t + 2 < frames else 0.0)
        inverse = diag[t]
        for i in range(m):
            s = 0.0
            for j in range(m):
                s += inverse[i, j] * scratch[j]
            if t + 1 < frames:
                for j in range(m):
                    s -= near[t, i, j] * rhs[t + 1, j]
            b[i] = s


FRAME_CHUNK = 32  # frames per batch of the per-frame solves: its (m, m, chunk) buffer stays in L2


@numba.njit(cache=True, nogil=True, fastmath=REASSOCIATE)
def _solve_chunk(hess, grad, damping, floor, frozen, solved, delta, a, b, ok):
    """Per-frame damped Gauss-Newton steps of a chunk of frames, every frame on its own (no
    temporal coupling): (H_t + damping_t diag(H_t) + diag(floor)) delta_t = -g_t over the
    ``solved`` unknowns (sorted indices; the others get a zero step), with ``frozen`` (chunk, n)
    unknowns held. hess holds upper triangles. A frame whose matrix is not positive definite gets
    a zero step. Work arrays: a (m, m, >= chunk) for the lower triangles a[i, j, f], i >= j,
    b (m, >= chunk) for the steps, ok (>= chunk,).

    Why batched: one m x m Cholesky (m <= ~50) is a chain of short loops that ran at ~0.3
    GFLOP/s frame by frame; the same operations on FRAME_CHUNK frames at once (frame index
    innermost) are long, independent vector loops."""
    count, m = hess.shape[0], solved.shape[0]
    for f in range(count):
        h, held = hess[f], frozen[f]
        ok[f] = True
        for j in range(m):  # column j of the lower triangle = row sj of hess's upper one
            sj = solved[j]
            source = h[sj]
            if held[sj]:  # decoupled: identity row and column, zero right-hand side
                for i in range(j + 1, m):
                    a[i, j, f] = 0.0
                a[j, j, f] = 1.0
                b[j, f] = 0.0
                continue
            for i in range(j + 1, m):
                si = solved[i]
                a[i, j, f] = 0.0 if held[si] else source[si]
            a[j, j, f] = source[sj] * (1.0 + damping[f]) + floor[sj]
            b[j, f] = -grad[f, sj]
    for j in range(m):  # Cholesky, lower, in place
        for i in range(j, m):
            for k in range(j):
                for f in range(count):
                    a[i, j, f] -= a[i, k, f] * a[j, k, f]
            if i == j:
                for f in range(count):
                    if not a[j, j, f] > 0.0:
                        ok[f] = False
                        a[j, j, f] = 1.0
                    a[j, j, f] = np.sqrt(a[j, j, f])
            else:
                for f in range(count):
                    a[i, j, f] /= a[j, j, f]
    for i in range(m):  # L z = b
        for k in range(i):
            for f in range(count):
                b[i, f] -= a[i, k, f] * b[k, f]
        for f in range(count):
            b[i, f] /= a[i, i, f]
    for i in range(m - 1, -1, -1):  # L^T x = z
        for k in range(i + 1, m):
            for f in range(count):
                b[i, f] -= a[k, i, f] * b[k, f]
        for f in range(count):
            b[i, f] /= a[i, i, f]
    for f in range(count):
        for c in range(delta.shape[1]):
            delta[f, c] = 0.0
        if ok[f]:
            for i in range(m):
                delta[f, solved[i]] = b[i, f]


@numba.njit(cache=True, nogil=True)
def _exp_so3_left(w, rot, out):
    """out = exp([w]x) rot (Rodrigues). The per-frame steps below run inside one compiled loop;
    geometry.so3_exp (scipy) would mean a return to Python per step."""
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


@numba.njit(cache=True, nogil=True)
def per_frame_steps(steps, rows, parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge,
                    joint_axis, joint_anchor, joint_ref, root_body, column_ptr, columns, root_p, root_r, dof,
                    map_ids, points, w_pos, w_rot, target_pos, target_rot, foot_ids, foot_points, planted,
                    ground_w, ground_margin, contact_w, posture_w, posture, lower, upper, solved, floor,
                    initial_damping, cost):
    """``steps`` Levenberg-Marquardt steps of every state row on its own (per-frame terms only),
    in place: row i (root_p[i], root_r[i], dof[i]) tracks target frame rows[i]. A step is
    accepted where it lowers the frame's cost (damping / 3, else x 10); joints at a limit whose
    descent direction points outward are held; cost[i] ends as the row's final cost.

    Why one kernel: this is the solver's frame-by-frame start and its re-solves of frames that
    jumped IK branch (a few frames at a time, where the calls back and forth through Python cost
    more than the work). FRAME_CHUNK frames advance together: their matrices stay in cache and
    their damped solves run batched (``_solve_chunk``). A trial step's evaluation also builds
    the normal matrix it will need if accepted, so no step evaluates a state twice."""
    frames, ndof = root_p.shape[0], joint_ref.shape[0]
    n = 6 + ndof
    m = solved.shape[0]
    scratch = _frame_scratch(parent.shape[0], ndof)
    chunk = max(1, min(FRAME_CHUNK, frames))  # a re-solve of a few frames allocates (and page-faults) little
    hess = np.empty((chunk, n, n))
    grad = np.empty((chunk, n))
    trial_hess = np.empty((n, n))
    trial_grad = np.empty(n)
    foot_pos = np.empty((foot_ids.shape[0], 3))
    foot_jxy = np.empty((foot_ids.shape[0], 2, n))
    delta = np.empty((chunk, n))
    frozen = np.zeros((chunk, n), dtype=np.bool_)
    damping = np.empty(chunk)
    a = np.empty((m, m, chunk))
    b = np.empty((m, chunk))
    ok = np.empty(chunk, dtype=np.bool_)
    trial_p = np.empty(3)
    trial_r = np.empty((3, 3))
    trial_q = np.empty(max(ndof, 1))
    for start in range(0, frames, FRAME_CHUNK):
        count = min(FRAME_CHUNK, frames - start)
        for f in range(count):
            i = start + f
            cost[i], _ = _evaluate_frame(
                2, rows[i], parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge,
                joint_axis, joint_anchor, joint_ref, root_body, column_ptr, columns, root_p[i], root_r[i],
                dof[i], map_ids, points, w_pos, w_rot, target_pos, target_rot, foot_ids, foot_points, planted,
                ground_w, ground_margin, contact_w, posture_w, posture, scratch, hess[f], grad[f], foot_pos,
                foot_jxy)
            damping[f] = initial_damping
        for step in range(steps):
            for f in range(count):
                i = start + f
                for k in range(ndof):
                    g = grad[f, 6 + k]
                    frozen[f, 6 + k] = ((dof[i, k] <= lower[k] + 1e-9 and g > 0.0)
                                        or (dof[i, k] >= upper[k] - 1e-9 and g < 0.0))
            _solve_chunk(hess[:count], grad[:count], damping[:count], floor, frozen[:count], solved, delta[:count],
                         a, b, ok)
            build = 2 if step + 1 < steps else 0  # the last trial's matrix would not be used
            for f in range(count):
                i = start + f
                for c in range(3):
                    trial_p[c] = root_p[i, c] + delta[f, c]
                _exp_so3_left(delta[f, 3:6], root_r[i], trial_r)
                for k in range(ndof):
                    trial_q[k] = min(max(dof[i, k] + delta[f, 6 + k], lower[k]), upper[k])
                trial_cost, _ = _evaluate_frame(
                    build, rows[i], parent, fk_kind, body_pos, body_rot, joint_start, joint_end, joint_hinge,
                    joint_axis, joint_anchor, joint_ref, root_body, column_ptr, columns, trial_p, trial_r,
                    trial_q, map_ids, points, w_pos, w_rot, target_pos, target_rot, foot_ids, foot_points,
                    planted, ground_w, ground_margin, contact_w, posture_w, posture, scratch, trial_hess,
                    trial_grad, foot_pos, foot_jxy)
                if trial_cost < cost[i]:
                    cost[i] = trial_cost
                    root_p[i, :] = trial_p
                    root_r[i, :, :] = trial_r
                    for k in range(ndof):
                        dof[i, k] = trial_q[k]
                    if build:
                        hess[f, :, :] = trial_hess
                        grad[f, :] = trial_grad
                    damping[f] = max(damping[f] / 3.0, 1e-7)
                else:
                    damping[f] *= 10.0


@numba.njit(cache=True, nogil=True)
def step_states(root_p, root_r, dof, delta, scale, lower, upper, out_p, out_r, out_q):
    """The state after a step scale * delta: p + dp, exp(dw) R, q + dq clipped to [lower, upper]
    (out_* (T, ...) arrays). Compiled for the same reason as ``_exp_so3_left``: the coupled
    solve takes tens of steps, and scipy's rotation objects cost more than the arithmetic."""
    w = np.empty(3)
    for t in range(root_p.shape[0]):
        for c in range(3):
            out_p[t, c] = root_p[t, c] + scale * delta[t, c]
            w[c] = scale * delta[t, 3 + c]
        _exp_so3_left(w, root_r[t], out_r[t])
        for k in range(dof.shape[1]):
            out_q[t, k] = min(max(dof[t, k] + scale * delta[t, 6 + k], lower[k]), upper[k])


@numba.njit(cache=True, nogil=True)
def state_differences(root_p, root_r, dof, pelvis_steps, first, second):
    """first (T-1, n): the state's steps [p(t+1) - p(t) - pelvis_steps(t), log(R(t+1) R(t)^T)
    (world frame), q(t+1) - q(t)]; second (T-2, n): the differences of the plain steps (without
    pelvis_steps, the pelvis target's own steps; zeros for plain steps in both)."""
    rel = np.empty((3, 3))
    w = np.empty(3)
    ndof = dof.shape[1]
    for t in range(root_p.shape[0] - 1):
        for c in range(3):
            first[t, c] = root_p[t + 1, c] - root_p[t, c]
        for i in range(3):
            for j in range(3):
                rel[i, j] = root_r[t + 1, i, 0] * root_r[t, j, 0] + root_r[t + 1, i, 1] * root_r[t, j, 1] \
                    + root_r[t + 1, i, 2] * root_r[t, j, 2]
        _log_so3(rel, w)
        for c in range(3):
            first[t, 3 + c] = w[c]
        for k in range(ndof):
            first[t, 6 + k] = dof[t + 1, k] - dof[t, k]
    for t in range(root_p.shape[0] - 2):
        for c in range(first.shape[1]):
            second[t, c] = first[t + 1, c] - first[t, c]
    for t in range(root_p.shape[0] - 1):
        for c in range(3):
            first[t, c] -= pelvis_steps[t, c]


@numba.njit(cache=True, nogil=True)
def damp_diagonal(diag, scale, floor):
    """diag[t, i, i] <- diag[t, i, i] * scale + floor[i] for every frame block (Levenberg-Marquardt)."""
    for t in range(diag.shape[0]):
        for i in range(diag.shape[1]):
            diag[t, i, i] = diag[t, i, i] * scale + floor[i]


@numba.njit(cache=True, nogil=True)
def smoothness(w_v, w_a, first, second, grad, with_grad):
    """Cost of the velocity / acceleration terms on the state differences first (T-1, n) and
    second (T-2, n) (``state_differences``), per-unknown weights w_v, w_a (n,); with_grad adds
    their gradient to grad (T, n)."""
    total = 0.0
    n = first.shape[1]
    for t in range(first.shape[0]):
        for c in range(n):
            d = w_v[c] * first[t, c]
            total += d * first[t, c]
            if with_grad:
                grad[t + 1, c] += d
                grad[t, c] -= d
    for t in range(second.shape[0]):
        for c in range(n):
            d = w_a[c] * second[t, c]
            total += d * second[t, c]
            if with_grad:
                grad[t, c] += d
                grad[t + 1, c] -= 2.0 * d
                grad[t + 2, c] += d
    return total
