"""The metrics of one retargeted trajectory: the paper's two consistency figures and physical checks.

Paper (Sec. IV-E): Pearson correlation (PCC) of root speed, human vs robot, and of whole-body
activity: the human's mean joint angular speed vs the robot's mean |dq/dt|. Plus: keypoint error
against the scaled human targets, joint-limit violations, foot skating while planted, ground
penetration, p95 jerk, self-collision frames.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.ndimage import gaussian_filter1d

from adamorph import geometry as geo
from adamorph.motion.clip import HumanClip
from adamorph.motion.skeleton import JOINT_INDEX, SMPL_BODY_PARENTS
from adamorph.robots.robot import Robot
from adamorph.robots.trajectory import RobotTrajectory

SELF_COLLISION_DEPTH_M = 0.01  # ignore grazing contacts (mesh hulls touch at rest on many models)
# The consistency PCCs correlate *envelopes*: finite differences of captured rotations carry
# frame-to-frame noise (visible in every Bandai clip) that no retargeter should reproduce, so both
# signals get the same Gaussian low-pass (sigma 67 ms = 2 frames at 30 fps) before correlating.
# ``*_raw`` keys report the unfiltered figures too.
ENVELOPE_SIGMA_S = 2.0 / 30.0
ACTIVITY_REFERENCE_SIGMA_FRAMES = 1.0  # see ``smoothed_human_activity_pcc``


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 3 or np.std(a) < 1e-12 or np.std(b) < 1e-12:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def envelope_pcc(human: np.ndarray, robot: np.ndarray, fps: float) -> tuple[float, float]:
    """(filtered, raw) Pearson correlation of two per-frame signals."""
    return pearson(envelope(human, fps), envelope(robot, fps)), pearson(human, robot)


def speed(positions: np.ndarray, fps: float) -> np.ndarray:
    return np.linalg.norm(np.diff(positions, axis=0), axis=-1) * fps


def joint_angular_speeds(local_rotations: np.ndarray, fps: float) -> np.ndarray:
    """(T-1, J) angular speed (rad/s) of each joint's local rotation between frames."""
    rel = np.swapaxes(local_rotations[:-1], -1, -2) @ local_rotations[1:]
    return np.linalg.norm(geo.so3_log(rel), axis=-1) * fps


def human_activity(local_rotations: np.ndarray, fps: float, joints: list[int] | None = None) -> np.ndarray:
    """(T-1,) mean angular speed (rad/s) over body joints (indices 1..21; default all 21)."""
    if joints is not None:
        local_rotations = local_rotations[:, [j - 1 for j in joints]]
    return joint_angular_speeds(local_rotations, fps).mean(axis=1)


def smoothed_rotations(rotations: np.ndarray, sigma_frames: float) -> np.ndarray:
    """(T, ..., 3, 3) rotations low-passed in time: a Gaussian on their 6D form, then Gram-Schmidt."""
    six = gaussian_filter1d(geo.matrix_to_rot6d(rotations), sigma_frames, axis=0, mode="nearest")
    return geo.rot6d_to_matrix(six)


def smoothed_human_activity_pcc(clip: HumanClip, robot: Robot, sigma_frames: float = ACTIVITY_REFERENCE_SIGMA_FRAMES) -> float:
    """Activity PCC of the human's own motion, lightly smoothed, against the human: what a
    retarget that copied the human's joint rotations exactly, but without their frame-to-frame
    jitter (sigma = 1 frame), would score. Capture jitter (marker noise, impact spikes at foot
    strike) is part of the human activity signal, and a smooth retarget cannot reproduce it: on
    runs this reference falls well below 1, so it tells how much of a low activity PCC is the
    clip, not the retarget."""
    columns = [j - 1 for j in driving_joints(robot, clip.missing_joints)]
    raw = _clip_joint_speeds(clip.local_rotations, clip.fps)[:, columns].mean(axis=1)
    smoothed = _clip_joint_speeds(clip.local_rotations, clip.fps, sigma_frames)[:, columns].mean(axis=1)
    return envelope_pcc(raw, smoothed, clip.fps)[0]


# Every robot of a clip needs the same per-joint speeds (its activity signal, the reference's);
# scoring 12 robots recomputed them 12 times: `metrics` on the whole corpus took 13.0 min, 7.8
# with this cache. The last few clips' are kept, keyed by the rotation array itself.
_SPEED_CACHE: list[tuple[np.ndarray, float, float, np.ndarray]] = []


def _clip_joint_speeds(local_rotations: np.ndarray, fps: float, sigma_frames: float = 0.0) -> np.ndarray:
    """``joint_angular_speeds`` of all joints, of the rotations smoothed by ``sigma_frames`` (0: as they are)."""
    for rotations, cached_fps, sigma, speeds in _SPEED_CACHE:
        if rotations is local_rotations and cached_fps == fps and sigma == sigma_frames:
            return speeds
    source = smoothed_rotations(local_rotations, sigma_frames) if sigma_frames > 0 else local_rotations
    speeds = joint_angular_speeds(source, fps)
    _SPEED_CACHE.insert(0, (local_rotations, fps, sigma_frames, speeds))
    del _SPEED_CACHE[8:]
    return speeds


def driving_joints(robot: Robot, missing: list[str]) -> list[int]:
    """SMPL joints whose rotations move the robot's mapped bodies: the parent of each mapped
    joint (a mapped knee body moves with the hip rotation) and the joint itself when the robot
    follows its orientation (orientation weight > 0), minus the pelvis and joints the source
    lacks. Human activity is averaged over these, so both sides of the activity PCC measure the
    same body parts: a robot without arms is not compared with arm motion, and one whose forearm
    only carries a wrist *point* (H1, OP3: no hand links) is not compared with hand flapping."""
    chosen = set()
    for name, orientation_weight in zip(robot.mapped_smpl_joints, robot.orientation_weights):
        j = JOINT_INDEX[name]
        chosen.add(SMPL_BODY_PARENTS[j])
        if orientation_weight > 0:
            chosen.add(j)
    chosen -= {0, -1} | {JOINT_INDEX[m] for m in missing}
    return sorted(chosen)


def robot_activity(dof_pos: np.ndarray, fps: float) -> np.ndarray:
    return np.abs(np.diff(dof_pos, axis=0)).mean(axis=1) * fps


def tracked_point_positions(robot: Robot, root_pos: np.ndarray, root_rot: np.ndarray, dof_pos: np.ndarray,
                            points: np.ndarray | None = None) -> np.ndarray:
    """(T, M, 3) world positions of the points that track the SMPL joints (``point_m`` in the
    robot file, or ``points`` (M, 3) in the mapped bodies' frames); root_rot (T, 3, 3)."""
    points = robot.tracked_points if points is None else np.asarray(points)
    body_pos, body_rot = robot.fk(root_pos, geo.matrix_to_quat_wxyz(root_rot), dof_pos)
    return body_pos + np.einsum("tmij,mj->tmi", body_rot, points)


def keypoint_error(robot: Robot, traj: RobotTrajectory, target_positions: np.ndarray) -> np.ndarray:
    """(T,) mean distance (m) of the tracked points to their scaled human targets (T, M, 3)."""
    if traj.num_frames != len(target_positions):
        raise ValueError(f"{traj.robot}: {traj.num_frames} frames, targets have {len(target_positions)}")
    tracked = tracked_point_positions(robot, traj.root_pos, geo.quat_wxyz_to_matrix(traj.root_quat_wxyz),
                                      traj.dof_pos)
    return np.linalg.norm(tracked - target_positions, axis=-1).mean(axis=1)


def foot_points_world(robot: Robot, traj: RobotTrajectory) -> np.ndarray:
    """(T, 4, 3) toe/heel contact points [left toe, left heel, right toe, right heel]."""
    pos, rot = robot.fk(traj.root_pos, traj.root_quat_wxyz, traj.dof_pos, all_bodies=True)
    ids = np.repeat(robot.foot_body_ids, 2)
    return pos[:, ids] + np.einsum("tkij,kj->tki", rot[:, ids], robot.foot_points.reshape(4, 3))


def foot_roll_deg(robot: Robot, traj: RobotTrajectory) -> np.ndarray:
    """(T, 2) roll (deg) of each sole about its heel-toe axis: the elevation of its left axis
    (``Robot.sole_frames``) above the horizontal; 0 when the foot could stand flat on it."""
    _, rot = robot.fk(traj.root_pos, traj.root_quat_wxyz, traj.dof_pos, all_bodies=True)
    left = np.einsum("tkij,kj->tki", rot[:, robot.foot_body_ids], robot.sole_frames[:, :, 1])
    return np.degrees(np.arcsin(np.clip(left[..., 2], -1.0, 1.0)))


def _deep_contact_pairs(robot: Robot, data: mujoco.MjData, qpos: np.ndarray) -> set[tuple[int, int]]:
    model = robot.model
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    pairs = set()
    for contact in data.contact[: data.ncon]:
        b1, b2 = int(model.geom_bodyid[contact.geom1]), int(model.geom_bodyid[contact.geom2])
        if b1 != 0 and b2 != 0 and b1 != b2 and contact.dist < -SELF_COLLISION_DEPTH_M:
            pairs.add((min(b1, b2), max(b1, b2)))
    return pairs


def self_collision_frames(robot: Robot, traj: RobotTrajectory, stride: int = 1) -> int:
    """Frames where two robot bodies interpenetrate by more than 1 cm (MuJoCo contacts).

    Pairs already interpenetrating in the model's own default pose (overlapping collision hulls
    at a joint, common in URDF conversions) are model artefacts, not motion faults: excluded.
    """
    data = mujoco.MjData(robot.model)
    resting = _deep_contact_pairs(robot, data, robot.qpos(np.zeros(3) + [0, 0, 1.0], np.array([1.0, 0, 0, 0]),
                                                          robot.default_dof_pos))
    frames = 0
    for t in range(0, traj.num_frames, stride):
        qpos = robot.qpos(traj.root_pos[t], traj.root_quat_wxyz[t], traj.dof_pos[t])
        if _deep_contact_pairs(robot, data, qpos) - resting:
            frames += 1
    return frames


def consistency_signals(clip: HumanClip, robot: Robot, traj: RobotTrajectory) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The two signal pairs the paper correlates, (human, robot), each (T-1,) unfiltered:
    ``root_speed`` (m/s) and ``activity`` (human mean joint angular speed over the joints that
    drive this robot, rad/s; robot mean |dq/dt|)."""
    if clip.num_frames != traj.num_frames:
        raise ValueError(f"{traj.robot}: {traj.num_frames} frames, the human clip {clip.num_frames}")
    columns = [j - 1 for j in driving_joints(robot, clip.missing_joints)]
    human = _clip_joint_speeds(clip.local_rotations, clip.fps)[:, columns].mean(axis=1)
    return {"root_speed": (speed(clip.root_position, clip.fps), speed(robot_pelvis_positions(robot, traj), traj.fps)),
            "activity": (human, robot_activity(traj.dof_pos, traj.fps))}


def robot_pelvis_positions(robot: Robot, traj: RobotTrajectory) -> np.ndarray:
    """(T, 3) world positions of the robot point that tracks the human pelvis joint (the
    ``map.pelvis`` body's calibrated point). The human side of the root-speed PCC is the pelvis
    joint, so the robot side is the same anatomical point, not the free joint's body origin:
    on Booster T1 the free joint sits on the trunk, whose speed differs from the pelvis' whenever
    the waist turns."""
    index = robot.mapped_smpl_joints.index("pelvis")
    rot = geo.quat_wxyz_to_matrix(traj.root_quat_wxyz)
    return tracked_point_positions(robot, traj.root_pos, rot, traj.dof_pos)[:, index]


def envelope(signal: np.ndarray, fps: float) -> np.ndarray:
    """The low-passed signal the PCCs correlate (see ``ENVELOPE_SIGMA_S``)."""
    return gaussian_filter1d(signal, ENVELOPE_SIGMA_S * fps, mode="nearest")


def evaluate(clip: HumanClip, robot: Robot, traj: RobotTrajectory, contacts: np.ndarray | None = None,
             check_self_collision: bool = True) -> dict[str, float]:
    """All metrics of one robot trajectory against its source clip.

    ``contacts``: the human's planted mask, per foot (T, 2) [left, right] or per contact point
    (T, 4) [left toe, left heel, right toe, right heel] (``TeacherTargets.planted_points``).
    Skating is measured on the planted points only: with per-point contacts a heel rising at
    push-off while the toe is still down is not sliding. Planted height and roll are per foot
    (a foot is planted while either of its points is)."""
    fps = traj.fps
    out: dict[str, float] = {}
    out["keypoint_error_mm"] = float(traj.keypoint_error_m.mean() * 1000) if traj.keypoint_error_m.size else float("nan")
    lo, hi = traj.joint_range[:, 0], traj.joint_range[:, 1]
    out["limit_violations"] = int(((traj.dof_pos < lo - 1e-9) | (traj.dof_pos > hi + 1e-9)).sum())
    signals = consistency_signals(clip, robot, traj)
    out["root_speed_pcc"], out["root_speed_pcc_raw"] = envelope_pcc(*signals["root_speed"], fps)
    out["activity_pcc"], out["activity_pcc_raw"] = envelope_pcc(*signals["activity"], fps)
    out["activity_pcc_smoothed_human"] = smoothed_human_activity_pcc(clip, robot)
    feet = foot_points_world(robot, traj)
    out["penetration_mm"] = float(max(0.0, -feet[..., 2].min()) * 1000)
    if contacts is not None and len(contacts) > 1:
        contacts = np.asarray(contacts, dtype=bool)
        if contacts.shape[1] == 4:
            planted, contacts = contacts, contacts.reshape(-1, 2, 2).any(axis=2)
        else:
            planted = np.repeat(contacts, 2, axis=1)
        both = planted[1:] & planted[:-1]
        slide = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1) * fps
        out["foot_skate_mps"] = float(slide[both].mean()) if both.any() else 0.0
        lowest = feet[..., 2].reshape(-1, 2, 2).min(axis=2)  # per foot
        out["planted_height_mm"] = float(np.abs(lowest[contacts]).mean() * 1000) if contacts.any() else 0.0
        # Toe and heel points lie on the sole's centre line, so a foot rolled onto one edge
        # passes the two figures above: the roll of the planted sole catches it.
        out["planted_roll_deg"] = float(np.median(np.abs(foot_roll_deg(robot, traj))[contacts])) if contacts.any() else 0.0
    if traj.num_frames >= 4:
        jerk = np.diff(traj.dof_pos, n=3, axis=0) * fps**3
        out["jerk_p95_radps3"] = float(np.percentile(np.abs(jerk).mean(axis=1), 95))
    if check_self_collision:
        out["self_collision_frames"] = self_collision_frames(robot, traj)
    return out
