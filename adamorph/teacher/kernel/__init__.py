r"""Compiled kernels of the teacher's Gauss-Newton system (numba), one module per idea.

    so3               SO(3) exp / log inside the kernels
    kinematics        the tree as flat arrays (``CompiledTree``), one frame's FK, point Jacobians
    frame_terms       per-frame terms (tracking, ground, contact height, posture) and their
                      normal equations (``FrameTerms``: what they track, one kernel argument)
    sliding           contact slide between neighbouring frames
    smoothness        smoothness and root speed (state differences over time)
    state             a step of the state (p, R, q)
    blocks            the coupled matrix as frame blocks, its block-pentadiagonal factorisation
    batched_cholesky  damped steps of many independent frames at once
    per_frame         the frame-by-frame Levenberg-Marquardt driver

Why compiled: per frame the problem is small (tens of bodies, n = 6 + N <= 50 unknowns) and
sparse, and the NumPy version (``kinematics.jacobians`` + a dense batched J^T W J) spent its
time on array temporaries and zero columns (timings: docs/teacher.md).

Conventions (as in ``solver.py``): unknowns per frame ``[dp (3), dw (3, world frame), dq (N)]``;
root update R <- exp(dw) R; rotation residual log(R_b R*_b^T) with the world angular Jacobian
(the Gauss-Newton approximation that ignores the right Jacobian of log).
"""

from __future__ import annotations

import hashlib
from pathlib import Path


def _drop_stale_caches(package: Path) -> None:
    """Delete this package's numba caches when any of its sources changed.

    numba checks a cached function against its own file only (numba issue #1833): a kernel that
    inlined one from a sibling module would keep the sibling's old code after an edit."""
    cache = package / "__pycache__"
    stamp_file = cache / "kernel-sources.sha256"
    digest = hashlib.sha256()
    for source in sorted(package.glob("*.py")):
        digest.update(source.name.encode() + b"\0" + source.read_bytes())
    stamp = digest.hexdigest()
    if stamp_file.is_file() and stamp_file.read_text() == stamp:
        return
    try:
        for stale in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
            stale.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp_file.write_text(stamp)
    except OSError:  # a read-only install: numba then caches elsewhere, and its sources do not change
        pass


_drop_stale_caches(Path(__file__).parent)

from adamorph.teacher.kernel.batched_cholesky import FRAME_CHUNK, solve_chunk  # noqa: E402
from adamorph.teacher.kernel.blocks import (  # noqa: E402
    damp_diagonal, factor_blocks, fill_blocks, freeze_variables, solve_blocks)
from adamorph.teacher.kernel.frame_terms import COST, GRADIENT, HESSIAN, FrameTerms, evaluate_frames  # noqa: E402
from adamorph.teacher.kernel.kinematics import (  # noqa: E402
    FK_GENERAL, FK_IDENTITY, FK_SKIP, CompiledTree, compile_tree, summed_rotation_offsets)
from adamorph.teacher.kernel.per_frame import per_frame_steps  # noqa: E402
from adamorph.teacher.kernel.sliding import add_sliding, add_sliding_coupling, sliding_cost  # noqa: E402
from adamorph.teacher.kernel.smoothness import smoothness, state_differences  # noqa: E402
from adamorph.teacher.kernel.state import AT_LIMIT, step_states  # noqa: E402

__all__ = [
    "AT_LIMIT", "COST", "FK_GENERAL", "FK_IDENTITY", "FK_SKIP", "FRAME_CHUNK", "GRADIENT", "HESSIAN", "CompiledTree",
    "FrameTerms", "add_sliding", "add_sliding_coupling", "compile_tree", "damp_diagonal", "evaluate_frames",
    "factor_blocks", "fill_blocks", "freeze_variables", "per_frame_steps", "sliding_cost", "smoothness",
    "solve_blocks", "solve_chunk", "state_differences", "step_states", "summed_rotation_offsets",
]
