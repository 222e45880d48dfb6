"""The frame-by-frame Levenberg-Marquardt driver: every frame solved on its own, in one kernel."""

from __future__ import annotations

import numba
import numpy as np

from adamorph.teacher.kernel.batched_cholesky import FRAME_CHUNK, solve_chunk
from adamorph.teacher.kernel.frame_terms import COST, HESSIAN, evaluate_frame, frame_scratch
from adamorph.teacher.kernel.state import AT_LIMIT, step_state


@numba.njit(cache=True, nogil=True)
def per_frame_steps(steps, rows, tree, terms, root_p, root_r, dof, lower, upper, solved, floor, initial_damping,
                    cost):
    """``steps`` Levenberg-Marquardt steps of every state row on its own (per-frame terms only),
    in place: row i (root_p[i], root_r[i], dof[i]) tracks target frame rows[i]. A step is
    accepted where it lowers the frame's cost (damping / 3, else x 10); joints at a limit whose
    descent direction points outward are held; cost[i] ends as the row's final cost.

    Why one kernel: this is the solver's frame-by-frame start and its re-solves of frames that
    jumped IK branch (a few frames at a time, where the calls back and forth through Python cost
    more than the work). FRAME_CHUNK frames advance together: their matrices stay in cache and
    their damped solves run batched (``solve_chunk``). A trial step's evaluation also builds
    the normal matrix it will need if accepted, so no step evaluates a state twice."""
    frames, ndof = root_p.shape[0], tree.joint_ref.shape[0]
    n = 6 + ndof
    m = solved.shape[0]
    scratch = frame_scratch(tree.parent.shape[0], ndof)
    chunk = max(1, min(FRAME_CHUNK, frames))  # a re-solve of a few frames allocates (and page-faults) little
    hess = np.empty((chunk, n, n))
    grad = np.empty((chunk, n))
    trial_hess = np.empty((n, n))
    trial_grad = np.empty(n)
    foot_pos = np.empty((terms.foot_ids.shape[0], 3))
    foot_jxy = np.empty((terms.foot_ids.shape[0], 2, n))
    delta = np.empty((chunk, n))
    frozen = np.zeros((chunk, n), dtype=np.bool_)
    damping = np.empty(chunk)
    a = np.empty((m, m, chunk))
    b = np.empty((m, chunk))
    ok = np.empty(chunk, dtype=np.bool_)
    trial_p = np.empty(3)
    trial_r = np.empty((3, 3))
    trial_q = np.empty(max(ndof, 1))
    w = np.empty(3)
    for start in range(0, frames, FRAME_CHUNK):
        count = min(FRAME_CHUNK, frames - start)
        for f in range(count):
            i = start + f
            cost[i], _ = evaluate_frame(HESSIAN, rows[i], tree, terms, root_p[i], root_r[i], dof[i], scratch, hess[f],
                                        grad[f], foot_pos, foot_jxy)
            damping[f] = initial_damping
        for step in range(steps):
            for f in range(count):
                i = start + f
                for k in range(ndof):
                    g = grad[f, 6 + k]
                    frozen[f, 6 + k] = ((dof[i, k] <= lower[k] + AT_LIMIT and g > 0.0)
                                        or (dof[i, k] >= upper[k] - AT_LIMIT and g < 0.0))
            solve_chunk(hess[:count], grad[:count], damping[:count], floor, frozen[:count], solved, delta[:count],
                         a, b, ok)
            build = HESSIAN if step + 1 < steps else COST  # the last trial's matrix would not be used
            for f in range(count):
                i = start + f
                step_state(root_p[i], root_r[i], dof[i], delta[f], 1.0, lower, upper, trial_p, trial_r, trial_q, w)
                trial_cost, _ = evaluate_frame(build, rows[i], tree, terms, trial_p, trial_r, trial_q, scratch,
                                               trial_hess, trial_grad, foot_pos, foot_jxy)
                if trial_cost < cost[i]:
                    cost[i] = trial_cost
                    root_p[i, :] = trial_p
                    root_r[i, :, :] = trial_r
                    for k in range(ndof):
                        dof[i, k] = trial_q[k]
                    if build == HESSIAN:
                        hess[f, :, :] = trial_hess
                        grad[f, :] = trial_grad
                    damping[f] = max(damping[f] / 3.0, 1e-7)
                else:
                    damping[f] *= 10.0

