"""The teacher's output against a committed reference (``benchmarks/teacher_identity.py fixture``).

Guards refactors of the solver and its kernels: the same clip and robot must give the same
trajectory. The reference was made on one CPU; the reassociated kernels (``REASSOCIATE``) round
differently on another SIMD width, so there only a looser check applies (see below).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adamorph.motion.load import load_motion
from adamorph.robots.registry import get_robot
from adamorph.teacher import retarget_with_teacher
from benchmarks.teacher_identity import numba_target_cpu

REPO = Path(__file__).resolve().parents[2]
REFERENCE = np.load(REPO / "tests/teacher/data/teacher_reference.npz")
SOLVES = sorted({tuple(key.split("/")[:2]) for key in REFERENCE.files if key.count("/") == 2})
SAME_CPU = str(REFERENCE["cpu"]) == numba_target_cpu()
# Same CPU: the same operations in the same order, so equal up to float reassociation.
SAME_CPU_TOLERANCE = 1e-9
# Another CPU rounds the float32 block factor differently, which changes only the descent
# directions tried, and the solve stops within its tolerance of the same optimum. Compiled for
# a generic x86-64 (NUMBA_CPU_NAME=generic) the largest differences were 6e-6 m, 7.5e-5 (quaternion)
# and 1.9e-2 rad (TALOS on the bye clip): these bounds leave a margin of about 5x.
OTHER_CPU_TOLERANCE = {"root_pos": 3e-5, "root_quat_wxyz": 4e-4, "dof_pos": 0.1}


def test_reference_covers_several_robots_and_clips() -> None:
    assert len({clip for clip, _ in SOLVES}) >= 2 and len({robot for _, robot in SOLVES}) >= 3


@pytest.mark.parametrize(("clip_name", "robot_name"), SOLVES)
def test_teacher_matches_reference(clip_name: str, robot_name: str) -> None:
    clip = load_motion(REPO / "examples/data" / f"{clip_name}.bvh")
    trajectory = retarget_with_teacher(clip, get_robot(robot_name))
    for field in ("root_pos", "root_quat_wxyz", "dof_pos"):
        expected = REFERENCE[f"{clip_name}/{robot_name}/{field}"]
        got = getattr(trajectory, field)
        assert got.shape == expected.shape, field
        tolerance = SAME_CPU_TOLERANCE if SAME_CPU else OTHER_CPU_TOLERANCE[field]
        np.testing.assert_allclose(got, expected, rtol=0, atol=tolerance,
                                   err_msg=f"{clip_name} {robot_name} {field}")
