"""Shared fixtures: the registered robot names (robots are compiled once per process, cached)."""

from __future__ import annotations

import numpy as np
import pytest

from adamorph import geometry as geo
from adamorph.robots.measure import elbow_flexion_axis, facing_frame, zero_pose

from adamorph.robots.registry import get_robot, load_registry

ROBOT_NAMES = sorted(load_registry())


@pytest.fixture(params=ROBOT_NAMES)
def robot(request):
    return get_robot(request.param)


def elbow_flexion_at_tpose(robot, side: str) -> np.ndarray | None:
    """(fwd, left, up) direction in which flexing the elbow swings the forearm in the T-pose that
    the arm's rest offsets describe (elbow body), or None if the arm has no elbow joint."""
    mapped = list(robot.mapped_smpl_joints)
    ids = dict(zip(mapped, robot.map_body_ids))
    pos, rot = zero_pose(robot.tree)
    arm = [(ids[f"{side}_{p}"], robot.tracked_points[mapped.index(f"{side}_{p}")]) for p in ("shoulder", "elbow", "wrist")]
    facing = facing_frame(pos[ids["left_hip"]], pos[ids["right_hip"]])
    flexion = elbow_flexion_axis(robot.tree, robot.joint_ranges, facing, *arm)
    if flexion is None:
        return None
    smpl_in_world = np.stack([facing[:, 1], facing[:, 2], facing[:, 0]], axis=1)
    elbow = arm[1][0]
    offset = geo.quat_wxyz_to_matrix(robot.rest_offsets_wxyz[mapped.index(f"{side}_elbow")])
    tpose_flexion = smpl_in_world @ offset @ rot[elbow].T @ flexion  # body frame raised to the T-pose
    lateral = facing[:, 1] if side == "left" else -facing[:, 1]
    return facing.T @ np.cross(tpose_flexion, lateral)
