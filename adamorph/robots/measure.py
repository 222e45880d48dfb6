"""Measurements of a robot at its zero pose: size, foot contacts, rest offsets, segment scales.

Used to fill robot files (starter writer) and to report height. The zero pose puts the root at the
origin with identity rotation and every dof at its reference value.
"""

from __future__ import annotations

import mujoco
import numpy as np

from adamorph.robots.kinematics import forward_kinematics_full
from adamorph import geometry as geo
from adamorph.robots.tree import KinematicTree

_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)


def zero_pose(tree: KinematicTree) -> tuple[np.ndarray, np.ndarray]:
    """World body positions (nbody,3) and rotations (nbody,3,3) at the zero pose."""
    fk = forward_kinematics_full(tree, np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), tree.joint_ref[None])
    return fk.body_pos[0], fk.body_rot[0]


def geom_corners(model: mujoco.MjModel, tree: KinematicTree, body_ids: np.ndarray | None = None) -> np.ndarray:
    """(K,3) world corners of the geoms' bounding boxes at the zero pose (optionally some bodies)."""
    pos, rot = zero_pose(tree)
    geoms = np.arange(model.ngeom)
    if body_ids is not None:
        geoms = geoms[np.isin(model.geom_bodyid[geoms], body_ids)]
    geoms = geoms[model.geom_type[geoms] != mujoco.mjtGeom.mjGEOM_PLANE]
    if geoms.size == 0:
        return np.zeros((0, 3))
    body = model.geom_bodyid[geoms]
    geom_rot = rot[body] @ geo.quat_wxyz_to_matrix(model.geom_quat[geoms])
    geom_pos = pos[body] + np.einsum("gij,gj->gi", rot[body], model.geom_pos[geoms])
    aabb = model.geom_aabb[geoms]  # centre (3) + half sizes (3), geom frame
    local = aabb[:, None, :3] + _CORNERS[None] * aabb[:, None, 3:]
    return (np.einsum("gij,gkj->gki", geom_rot, local) + geom_pos[:, None]).reshape(-1, 3)


def standing_height(model: mujoco.MjModel, tree: KinematicTree, foot_ids: np.ndarray, foot_points: np.ndarray) -> float:
    """Top of all geoms minus the lowest foot contact point, at the zero pose (metres)."""
    pos, rot = zero_pose(tree)
    lowest = min(float((pos[b] + rot[b] @ p)[2]) for b, pts in zip(foot_ids, foot_points) for p in pts)
    return float(geom_corners(model, tree)[:, 2].max() - lowest)


def subtree(tree: KinematicTree, body: int) -> np.ndarray:
    """Ids of ``body`` and its descendants."""
    inside = np.zeros(tree.nbody, dtype=bool)
    inside[body] = True
    for b in range(body + 1, tree.nbody):
        inside[b] = tree.parent[b] >= 0 and inside[tree.parent[b]]
    return np.flatnonzero(inside)


def facing_frame(left_hip: np.ndarray, right_hip: np.ndarray) -> np.ndarray:
    """(3,3) world columns [forward, left, up] of the robot, from its hips and world up (+z)."""
    left = left_hip - right_hip
    left[2] = 0.0
    left /= np.linalg.norm(left)
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([np.cross(left, up), left, up], axis=1)


def foot_contacts(model: mujoco.MjModel, tree: KinematicTree, foot: int, forward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Toe and heel points (body frame) of the foot's geoms: front/back of the sole, at its bottom."""
    pos, rot = zero_pose(tree)
    pts = geom_corners(model, tree, subtree(tree, foot))
    if pts.shape[0] == 0:
        pts = pos[foot][None]
    along = pts @ forward
    sole_z = pts[:, 2].min()
    centre = pts.mean(axis=0)
    toe = centre + (along.max() - centre @ forward) * forward
    heel = centre + (along.min() - centre @ forward) * forward
    toe[2] = heel[2] = sole_z
    to_body = lambda p: rot[foot].T @ (p - pos[foot])  # noqa: E731
    return to_body(toe), to_body(heel)


def rest_offset(body_rot_world: np.ndarray, facing: np.ndarray, align: np.ndarray | None = None) -> np.ndarray:
    """wxyz rotation of the robot body frame relative to the SMPL joint frame at the T-pose.

    The SMPL joint frames at the T-pose are all the canonical frame: x = subject's left, y = up,
    z = forward. ``align`` (3,3 world) first turns the robot segment from its zero pose into the
    T-pose (e.g. a hanging arm up to horizontal).
    """
    forward, left, up = facing.T
    smpl_in_world = np.stack([left, up, forward], axis=1)
    body = body_rot_world if align is None else align @ body_rot_world
    return geo.canonical_quat_wxyz(geo.matrix_to_quat_wxyz(smpl_in_world.T @ body))


def arm_alignment(start: np.ndarray, end: np.ndarray, target_dir: np.ndarray) -> np.ndarray:
    """World rotation turning segment start->end onto ``target_dir`` (identity if degenerate)."""
    seg = end - start
    if np.linalg.norm(seg) < 1e-3:
        return np.eye(3)
    return geo.rotation_between(seg, target_dir)
