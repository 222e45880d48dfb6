"""Contact slide: w_s |xy_c(t+1) - xy_c(t)|^2 of every toe/heel point c planted in both frames.

The only per-point term that couples neighbouring frames: it adds to both frames' blocks
(``add_sliding``) and to the block between them (``add_sliding_coupling``), from the world points
and xy Jacobians the per-frame evaluation leaves (``frame_terms.add_foot_heights``).
"""

from __future__ import annotations

import numba
import numpy as np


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
    """The sliding cost alone (an evaluation that builds no gradient)."""
    total = 0.0
    for t in range(foot_pos.shape[0] - 1):
        for f in range(foot_pos.shape[1]):
            if planted[t, f] and planted[t + 1, f]:
                for ax in range(2):
                    r = foot_pos[t + 1, f, ax] - foot_pos[t, f, ax]
                    total += weight * r * r
    return total

