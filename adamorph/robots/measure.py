"""Measurements of a robot at its zero pose: size, foot contacts, rest offsets, segment scales.

Used to fill robot files (robot_toml.py) and to report height. The zero pose puts the root at the
origin with identity rotation and every dof at its reference value.
"""

from __future__ import annotations

import mujoco
import numpy as np

from adamorph.robots.kinematics import forward_kinematics_full
from adamorph import geometry as geo
from adamorph.robots.tree import HINGE, KinematicTree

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
    """Top of all geoms (of the body origins in a model without geoms) minus the lowest foot
    contact point, at the zero pose (metres)."""
    pos, rot = zero_pose(tree)
    lowest = min(float((pos[b] + rot[b] @ p)[2]) for b, pts in zip(foot_ids, foot_points) for p in pts)
    corners = geom_corners(model, tree)
    return float((corners if corners.size else pos)[:, 2].max() - lowest)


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


def elbow_flexion_axis(tree: KinematicTree, joint_ranges: np.ndarray, facing: np.ndarray,
                       shoulder: tuple[int, np.ndarray], elbow: tuple[int, np.ndarray],
                       wrist: tuple[int, np.ndarray]) -> np.ndarray | None:
    """World axis (zero pose) about which the elbow flexes, signed so that flexing is a positive
    rotation; None if no joint of the arm flexes it.

    ``shoulder``, ``elbow`` and ``wrist`` are (body id, point in that body's frame). The elbow is
    found by what it does, not by its name: of the hinges from the elbow body down to the wrist
    body (the shoulder joints lie above it), the one that, turned by 0.3 rad, brings the wrist
    point nearest the shoulder point and moves the wrist point by at least half the forearm's
    sweep (wrist joints only turn the hand about it, twist joints the forearm about itself).
    ``facing`` is the robot's (3,3) [forward, left, up] frame.
    """
    reference = tree.joint_ref.astype(np.float64)
    turn = 0.3

    def points(q: np.ndarray) -> list[np.ndarray]:
        fk = forward_kinematics_full(tree, np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), q[None])
        return [fk.body_pos[0][b] + fk.body_rot[0][b] @ p for b, p in (shoulder, elbow, wrist)]

    s0, e0, w0 = points(reference)
    upper, fore = e0 - s0, w0 - e0
    reach = np.linalg.norm(w0 - s0)
    best_joint, best_gain = -1, 1e-3 * reach  # under 0.1 % closer is no elbow
    chain, body = [], wrist[0]
    while body not in (elbow[0], -1):
        chain.append(body)
        body = int(tree.parent[body])
    for body in chain + [elbow[0]]:
        for k in tree.body_joints[body]:
            if tree.joint_type[k] != HINGE:
                continue
            gains = {}
            for sign in (1.0, -1.0):
                q = reference.copy()
                q[k] += sign * turn
                s1, _, w1 = points(q)
                if np.linalg.norm(w1 - w0) < 0.5 * turn * np.linalg.norm(fore):
                    break
                gains[sign] = reach - np.linalg.norm(w1 - s1)
            if len(gains) == 2 and max(gains.values()) > best_gain:
                best_gain, best_joint = max(gains.values()), k
    if best_joint < 0:
        return None
    k = best_joint
    _, rot = zero_pose(tree)
    axis = rot[tree.joint_body[k]] @ tree.joint_axis[k]
    axis = axis / np.linalg.norm(axis)
    forward, up = facing[:, 0], facing[:, 2]
    if upper @ up < -0.7 * np.linalg.norm(upper):
        # A hanging upper arm (all robots here but T1): flexing lifts the forearm in front,
        # whether it hangs (Apollo, TALOS: the wrist moves forward) or points forward at zero
        # (G1, H1: it moves up), and extending moves it back or down.
        flexed = reference.copy()
        flexed[k] += turn
        moved = points(flexed)[2] - w0
        rise = moved @ (forward + up) / np.sqrt(2.0)
        if abs(rise) > 0.5 * np.linalg.norm(moved):
            return axis if rise > 0.0 else -axis
    # Otherwise (T1's arms are out at zero; Atlas's elbow swings its hanging forearm sideways)
    # the elbow flexes the way its range allows most.
    lo, hi = joint_ranges[k]
    return axis if hi - reference[k] >= reference[k] - lo else -axis


def flex_forward(flexion: np.ndarray, segment: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """Rotation about ``segment`` (a T-pose arm direction) after which flexing about ``flexion``
    swings the forearm forward, as a human's does in SMPL's T-pose (palms down, elbow crease
    forward, so the elbow flexes about the vertical).

    A robot arm raised to the T-pose by the shortest rotation keeps whatever forearm twist its
    zero pose had: G1's forearms point forward at zero and came up with the hinge horizontal,
    so every arm target asked for a 90 deg twist.
    """
    segment = segment / np.linalg.norm(segment)
    target = np.cross(segment, forward)
    target /= np.linalg.norm(target)
    across = np.cross(segment, target)
    angle = np.arctan2(flexion @ across, flexion @ target)
    return geo.axis_angle_to_matrix(segment * -angle)


ARM_SEGMENTS = {  # mapped arm body -> SMPL segment that gives its T-pose direction
    "shoulder": ("shoulder", "elbow"), "elbow": ("elbow", "wrist"), "wrist": ("elbow", "wrist"),
}  # fmt: skip


def arm_rest_offset(tree: KinematicTree, joint_ranges: np.ndarray, facing: np.ndarray, side: str, part: str,
                    arm: dict[str, tuple[int, np.ndarray]]) -> np.ndarray | None:
    """wxyz rest offset of the ``side`` arm's ``part`` body (shoulder, elbow or wrist), or None
    without the two points of its segment.

    ``arm`` maps the parts the robot has to (body id, point in that body's frame). The segment is
    raised to SMPL's T-pose by the shortest rotation, then turned about itself so the elbow
    flexes forward (``flex_forward``) when the arm has one.
    """
    a, b = ARM_SEGMENTS[part]
    if a not in arm or b not in arm:
        return None
    pos, rot = zero_pose(tree)
    world = {k: pos[body] + rot[body] @ point for k, (body, point) in arm.items()}
    forward, left = facing[:, 0], facing[:, 1]
    target = left if side == "left" else -left
    align = arm_alignment(world[a], world[b], target)
    if all(k in arm for k in ("shoulder", "elbow", "wrist")):
        flexion = elbow_flexion_axis(tree, joint_ranges, facing, arm["shoulder"], arm["elbow"], arm["wrist"])
        if flexion is not None:
            align = flex_forward(align @ flexion, target, forward) @ align
    return rest_offset(rot[arm[part][0]], facing, align)


def onto_hinge_axis(model: mujoco.MjModel, body: int, point: np.ndarray) -> np.ndarray:
    """The point on the axis of ``body``'s own hinge joint nearest ``point`` (both in the body's
    frame); ``point`` itself when the body has no hinge. With several hinges, the axis nearest
    the point."""
    point = np.asarray(point, dtype=np.float64)
    best, best_distance = point, np.inf
    for joint in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]):
        if model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        axis = model.jnt_axis[joint] / np.linalg.norm(model.jnt_axis[joint])
        anchor = model.jnt_pos[joint]
        on_axis = anchor + axis * float((point - anchor) @ axis)
        distance = float(np.linalg.norm(point - on_axis))
        if distance < best_distance:
            best, best_distance = on_axis, distance
    return best
