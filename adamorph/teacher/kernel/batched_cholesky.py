"""Damped Gauss-Newton steps of many independent frames: batched m x m Cholesky solves."""

from __future__ import annotations

import numba
import numpy as np

from adamorph.teacher.kernel.blocks import REASSOCIATE


FRAME_CHUNK = 32  # frames per batch of the per-frame solves: its (m, m, chunk) buffer stays in L2


@numba.njit(cache=True, nogil=True, fastmath=REASSOCIATE)
def solve_chunk(hess, grad, damping, floor, frozen, solved, delta, a, b, ok):
    """Per-frame damped Gauss-Newton steps of a chunk of frames, every frame on its own (no
    temporal coupling): (H_t + damping_t diag(H_t) + diag(floor)) delta_t = -g_t over the
    ``solved`` unknowns (sorted indices; the others get a zero step), with ``frozen`` (chunk, n)
    unknowns held. hess holds upper triangles. A frame whose matrix is not positive definite gets
    a zero step. Work arrays: a (m, m, >= chunk) for the lower triangles a[i, j, f], i >= j,
    b (m, >= chunk) for the steps, ok (>= chunk,).

    Why batched: one m x m Cholesky (m <= ~50) is a chain of short loops, slow frame by frame;
    the same operations on FRAME_CHUNK frames at once (frame index innermost) are long,
    independent vector loops (measured: docs/teacher.md)."""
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
