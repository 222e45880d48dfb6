"""The per-frame cost terms and their Gauss-Newton normal equations, one frame at a time.

Terms (names as in the table of ``solver.py``): tracking (``add_tracking``), ground and contact
height (``add_foot_heights``: one weight per toe/heel point, the two summed), posture
(``add_posture``). Each adds w r^2 to the frame's cost, w J^T r to its gradient and w J^T J to
the upper triangle of its normal-matrix block, over the point's non-zero Jacobian columns only
(``CompiledTree.columns``): a foot's Jacobian touches the root and its own leg, about a third of
the columns, which is why this is compiled rather than a dense NumPy J^T W J.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from adamorph.teacher.kernel.kinematics import frame_fk, point_jacobian, rotation_jacobian
from adamorph.teacher.kernel.so3 import log_so3


COST, GRADIENT, HESSIAN = 0, 1, 2  # what an evaluation builds (``build``): each adds to the one before


class FrameTerms(NamedTuple):
    """What the per-frame terms track and how hard, as one argument of the compiled kernels
    (built per evaluation by ``TeacherSolver._frame_terms_of``). M mapped bodies, 4 foot points."""

    map_ids: np.ndarray  # (M,) body of each tracked SMPL joint
    points: np.ndarray  # (M, 3) body-frame point that tracks it
    w_pos: np.ndarray  # (M,) tracking weight of its position (per m^2)
    w_rot: np.ndarray  # (M,) tracking weight of its orientation (per rad^2)
    target_pos: np.ndarray  # (T, M, 3) world targets, metres
    target_rot: np.ndarray  # (T, M, 3, 3)
    foot_ids: np.ndarray  # (4,) body of each foot point: left toe, left heel, right toe, right heel
    foot_points: np.ndarray  # (4, 3) body-frame foot points
    planted: np.ndarray  # (T, 4) bool: the human's toe / heel is planted
    ground_weight: float  # per m^2 below the ground
    ground_margin: float  # metres above the ground where the model already holds points
    contact_weight: float  # per m^2 of planted-point height
    posture_weight: float  # per rad^2 from the default posture
    posture: np.ndarray  # (N,) default joint positions


@numba.njit(cache=True, nogil=True)
def accumulate(jac, res, w, cols, c0, c1, hess, grad, with_hess):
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
def accumulate_pose(jac, res, rot_res, w_p, w_r, cols, c0, c1, hess, grad, with_hess):
    """``accumulate`` of a position (jac rows 0-2, res) and a rotation residual (rows 3-5,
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
def accumulate_root(jac, res, rot_res, w_p, w_r, with_rot, x, root_pos, cols, c0, c1, hess, grad, with_hess):
    """The root's share (columns 0-5) of ``accumulate_pose`` for a point below the root, in
    closed form. The root's Jacobian columns are known: position rows [I, -[r]x] with
    r = x - root, rotation rows [0, I]. So the root-root block is w_p [[I, -[r]x], [[r]x,
    |r|^2 I - r r^T]] + w_r [[0, 0], [0, I]], and each joint column (jac[:, j] for
    cols[c0 + j]) meets the root as [w_p a; r x (w_p a) + w_r omega]: on a typical 11-column
    point about a third of the products of the generic loop."""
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
def frame_scratch(nb, ndof):
    """Work arrays of ``evaluate_frame``, allocated once per kernel call: body positions and
    rotations, joint axes and anchors (world), relative joint positions, a (6, n) Jacobian, a
    point, its residual, a (3, 3) rotation residual and its rotation vector."""
    n = 6 + ndof
    return (np.empty((nb, 3)), np.empty((nb, 3, 3)), np.zeros((max(ndof, 1), 3)), np.zeros((max(ndof, 1), 3)),
            np.empty(max(ndof, 1)), np.empty((6, n)), np.empty(3), np.empty(3), np.empty((3, 3)), np.empty(3))


@numba.njit(cache=True, nogil=True)
def add_tracking(build, t, tree, terms, scratch, hess_t, grad_t):
    """Tracking: w_p |x_b - x*_b|^2 + w_o |log(R_b R*_b^T)|^2 of every mapped body against target
    frame t, on the FK in scratch. Returns (cost, summed position error in metres)."""
    bpos, brot, axis_w, anchor_w, _, jac, x, res, err, rot_res = scratch
    columns, column_ptr, joint_hinge = tree.columns, tree.column_ptr, tree.joint_hinge
    points, w_pos, w_rot = terms.points, terms.w_pos, terms.w_rot
    target_pos, target_rot = terms.target_pos, terms.target_rot
    root_pos = bpos[tree.root_body]
    with_hess = build == HESSIAN
    total = 0.0
    kp = 0.0
    for m in range(terms.map_ids.shape[0]):
        b = terms.map_ids[m]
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
        log_so3(err, rot_res)
        total += w_rot[m] * (rot_res[0] ** 2 + rot_res[1] ** 2 + rot_res[2] ** 2)
        if build >= GRADIENT:
            c0, c1 = column_ptr[m], column_ptr[m + 1]
            # A point below the root: its first six columns are the root's (``compile_tree``),
            # handled in closed form; the generic loops below see the joint columns only.
            rooted = c1 - c0 >= 6 and columns[c0] == 0 and columns[c0 + 5] == 5
            if rooted:
                c0 += 6
            point_jacobian(x, root_pos, columns, c0, c1, joint_hinge, axis_w, anchor_w, jac)
            if w_rot[m] > 0.0:
                rotation_jacobian(columns, c0, c1, joint_hinge, axis_w, jac)
                accumulate_pose(jac, res, rot_res, w_pos[m], w_rot[m], columns, c0, c1, hess_t, grad_t,
                                 with_hess)
            else:
                accumulate(jac, res, w_pos[m], columns, c0, c1, hess_t, grad_t, with_hess)
            if rooted:
                accumulate_root(jac, res, rot_res, w_pos[m], w_rot[m], w_rot[m] > 0.0, x, root_pos, columns,
                                 c0, c1, hess_t, grad_t, with_hess)
    return total, kp


@numba.njit(cache=True, nogil=True)
def add_foot_heights(build, t, tree, terms, scratch, total, hess_t, grad_t, foot_pos_t, foot_jxy_t):
    """Ground w_g min(0, z_c)^2 and contact height w_z z_c^2 (while the human's point is planted)
    of the four toe/heel points c, on the FK in scratch; their world points into foot_pos_t and
    (build >= GRADIENT) their xy Jacobians into foot_jxy_t (the sliding terms'). Returns total
    plus these terms' cost."""
    bpos, brot, axis_w, anchor_w, _, jac, x, _, _, _ = scratch
    columns, column_ptr, joint_hinge = tree.columns, tree.column_ptr, tree.joint_hinge
    foot_ids, foot_points, planted = terms.foot_ids, terms.foot_points, terms.planted
    ground_w, ground_margin, contact_w = terms.ground_weight, terms.ground_margin, terms.contact_weight
    root_pos = bpos[tree.root_body]
    with_hess = build == HESSIAN
    num_mapped = terms.map_ids.shape[0]
    n = grad_t.shape[0]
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
        if build >= GRADIENT:
            c0, c1 = column_ptr[num_mapped + f], column_ptr[num_mapped + f + 1]
            point_jacobian(x, root_pos, columns, c0, c1, joint_hinge, axis_w, anchor_w, jac)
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
    return total


@numba.njit(cache=True, nogil=True)
def add_posture(build, terms, dof_t, total, hess_t, grad_t):
    """Posture: w_r |q - q_default|^2. Returns total plus its cost."""
    posture, posture_w = terms.posture, terms.posture_weight
    for k in range(posture.shape[0]):
        d = dof_t[k] - posture[k]
        total += posture_w * d * d
        if build >= GRADIENT:
            grad_t[6 + k] += posture_w * d
            if build == HESSIAN:
                hess_t[6 + k, 6 + k] += posture_w
    return total


@numba.njit(cache=True, nogil=True)
def evaluate_frame(build, t, tree, terms, root_p_t, root_r_t, dof_t, scratch, hess_t, grad_t, foot_pos_t,
                   foot_jxy_t):
    """One frame of ``evaluate_frames``: the state (root_p_t, root_r_t, dof_t) against target
    frame t. Returns (cost, keypoint error); fills foot_pos_t and, as build asks, grad_t,
    foot_jxy_t and hess_t (upper triangle)."""
    bpos, brot, axis_w, anchor_w, qrel, _, _, _, err, _ = scratch
    for k in range(tree.joint_ref.shape[0]):
        qrel[k] = dof_t[k] - tree.joint_ref[k]
    # err (the rotation residual's 3 x 3, used only after the FK) doubles as the FK's work array.
    frame_fk(tree, root_p_t, root_r_t, qrel, bpos, brot, axis_w, anchor_w, err)
    if build >= GRADIENT:
        grad_t[:] = 0.0
        if build == HESSIAN:
            hess_t[:, :] = 0.0
    total, kp = add_tracking(build, t, tree, terms, scratch, hess_t, grad_t)
    total = add_foot_heights(build, t, tree, terms, scratch, total, hess_t, grad_t, foot_pos_t, foot_jxy_t)
    total = add_posture(build, terms, dof_t, total, hess_t, grad_t)
    return total, kp / max(terms.map_ids.shape[0], 1)


@numba.njit(cache=True, nogil=True)
def evaluate_frames(build, tree, terms, root_p, root_r, dof, cost, hess, grad, foot_pos, foot_jxy, keypoint_error):
    """Per-frame cost terms (tracking, ground, contact height, posture); build = GRADIENT adds the
    gradient and the feet's xy Jacobians, HESSIAN also the frame's normal-matrix block (upper
    triangle). cost (T,), foot_pos (T,4,3: world toe/heel points) and keypoint_error (T,) are
    overwritten; hess (T,n,n), grad (T,n), foot_jxy (T,4,2,n) are zeroed here when they are built.
    """
    scratch = frame_scratch(tree.parent.shape[0], tree.joint_ref.shape[0])
    for t in range(root_p.shape[0]):
        cost[t], keypoint_error[t] = evaluate_frame(build, t, tree, terms, root_p[t], root_r[t], dof[t], scratch,
                                                    hess[t], grad[t], foot_pos[t], foot_jxy[t])
