"""Smoothness and root speed: the squared first and second differences of the state over time.

smoothness   w_v |s_t - s_{t-1}|^2 + w_a |s_{t+1} - 2 s_t + s_{t-1}|^2, s = (p, R, q)
root speed   w_rv |(p_t - p_{t-1}) - (x*_t - x*_{t-1})|^2, the velocity rows of p against the
             pelvis target's steps (``state_differences``' pelvis_steps)
"""

from __future__ import annotations

import numba
import numpy as np

from adamorph.teacher.kernel.so3 import log_so3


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
        log_so3(rel, w)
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
