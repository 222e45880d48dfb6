"""The coupled Gauss-Newton matrix as frame blocks, and its block-pentadiagonal factorisation.

Smoothness and sliding couple frames t, t+1 and t+2 only, so the (T m x T m) matrix is
block-pentadiagonal, with diagonal blocks two frames apart: ``fill_blocks`` writes it as
diag / near / far, ``factor_blocks`` eliminates it in O(T m^3), ``solve_blocks`` solves with it.
"""

from __future__ import annotations

import numba
import numpy as np


# Lets LLVM vectorise the dot products (sums in a different order); no finite-math assumptions, so
# the positive-definiteness test still sees a NaN.
REASSOCIATE = {"reassoc", "contract"}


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



@numba.njit(cache=True, nogil=True)
def damp_diagonal(diag, scale, floor):
    """diag[t, i, i] <- diag[t, i, i] * scale + floor[i] for every frame block (Levenberg-Marquardt)."""
    for t in range(diag.shape[0]):
        for i in range(diag.shape[1]):
            diag[t, i, i] = diag[t, i, i] * scale + floor[i]



@numba.njit(cache=True, nogil=True, fastmath=REASSOCIATE)
def factor_blocks(diag, near, far):
    """Block LDL^T (block Gaussian elimination) of the symmetric block-pentadiagonal matrix of
    ``fill_blocks``, in place: diag[t] becomes S_t^-1 (S_t = the block after the Schur updates
    of the frames before it) and near[t] the gain G_t = S_t^-1 A[t, t+1]; far is unchanged (no
    update reaches A[t, t+2]). Returns 0, or t + 1 where S_t is not positive definite.

    Why not LAPACK's banded Cholesky (dpbtrf, half-band 2m): it treats the whole band as dense
    and runs its small blocks slowly. A[t, t+2] is diagonal, so per frame this needs one m x m
    Cholesky and inverse plus two m x m products: measurably faster (docs/teacher.md)."""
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
