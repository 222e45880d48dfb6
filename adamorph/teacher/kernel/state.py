"""A step of the state (p, R, q): p + dp, exp(dw) R, q + dq clipped to the joint limits."""

from __future__ import annotations

import numba
import numpy as np

from adamorph.teacher.kernel.so3 import exp_so3_left


AT_LIMIT = 1e-9  # radians / metres: a joint this close to a limit counts as at it


@numba.njit(cache=True, nogil=True)
def step_state(p, r, q, delta, scale, lower, upper, out_p, out_r, out_q, w):
    """One frame's state after the step scale * delta into out_p (3,), out_r (3, 3), out_q (N,);
    w: (3,) work array."""
    for c in range(3):
        out_p[c] = p[c] + scale * delta[c]
        w[c] = scale * delta[3 + c]
    exp_so3_left(w, r, out_r)
    for k in range(lower.shape[0]):
        out_q[k] = min(max(q[k] + scale * delta[6 + k], lower[k]), upper[k])


@numba.njit(cache=True, nogil=True)
def step_states(root_p, root_r, dof, delta, scale, lower, upper, out_p, out_r, out_q):
    """``step_state`` of every frame (out_* (T, ...) arrays). Compiled: the coupled solve takes
    tens of steps, and scipy's rotation objects cost more than the arithmetic."""
    w = np.empty(3)
    for t in range(root_p.shape[0]):
        step_state(root_p[t], root_r[t], dof[t], delta[t], scale, lower, upper, out_p[t], out_r[t], out_q[t], w)
