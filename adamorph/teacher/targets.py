"""What the teacher tracks: the human's joints, scaled to the robot, grounded, with contacts.

Scaling goes down the SMPL tree: every bone (parent -> joint) is multiplied by its segment's
factor (legs, torso, arms), and the pelvis trajectory by the leg factor, so strides shrink with
the legs and a planted human foot stays planted after scaling. Each factor is the robot file's
segment ratio (robot / SMPL-neutral) times neutral stature / subject stature (from betas).

Thigh and shank are scaled on their own, to the robot's lengths between the tracked hip, knee
and ankle points (``LENGTH_MATCHED_BONES``). With one leg factor, a robot whose thigh:shank ratio
differs from the subject's could only reach the knee and ankle targets with other joint angles
than the human's, and the point calibration had moved the knee points 2-14 cm off the knee
axis to fit them; a point off the axis circles the knee as it flexes, so the hip swung further
than the human's to keep it on target (Berkeley: hip pitch over 1.11 rad peak to peak where
the human's hip turns through 0.72). The knee points now sit on the knee axis (robot files and
``calibrate``), and the bones take the robot's lengths.

Orientation targets are the joints' global rotations, except at the elbows: SMPL's elbow
rotation carries the forearm's twist (pronation), while every robot here twists the forearm in
a wrist joint *after* its elbow link (or not at all). Tracking the full elbow rotation made the
teacher fake that twist with shoulder yaw, and on robots whose elbow bends both ways (GR1T2)
jump to the mirrored arm (shoulder yaw +-170 deg, elbow bent the other way) once the twist passed
90 deg. The elbow target is the parent's rotation times the swing of the elbow's local rotation;
the twist still reaches the robot through the wrist target, which keeps the full rotation.

Feet: each foot's orientation target is turned about the sole normal so that the robot sole's
heel -> toe axis points, on average while planted, where the human's foot bone (ankle -> foot
joint) points (``head_feet_along_human_feet``). The robot files' rest offsets relate the human
T-pose's ankle frames to the robot's feet at its zero pose, which point straight ahead, but a
rest skeleton's feet need not (Bandai: the left foot bone turns 22 deg out, the right 18), so
every robot foot pointed that much inward of the human's (14-22 deg on the shipped walk, all 12
robots).

Shoulder width: a robot file may give ``scale.shoulder_half_width_m`` (midline to shoulder
joint). Segment scales keep the human's proportions, so on a robot with much broader shoulders
(Atlas: 0.34 m against a scaled human's 0.16 m) the arm targets sat 17 cm inside its shoulders,
and the solver bent and twisted every arm inwards to reach them. With the key set, each arm's
targets (shoulder, elbow, wrist) move sideways in the chest frame by the difference, so the arm
moves relative to the robot's own shoulder.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from adamorph import geometry as geo
from adamorph.motion.clip import HumanClip
from adamorph.motion.skeleton import JOINT_INDEX, NUM_BODY_JOINTS, SMPL_BODY_JOINTS, SMPL_BODY_PARENTS
from adamorph.robots.robot import Robot
from adamorph.teacher.contacts import FOOT_CHAINS, detect_contacts

SEGMENT_OF_JOINT = {
    **{j: "legs" for j in SMPL_BODY_JOINTS if any(k in j for k in ("hip", "knee", "ankle", "foot"))},
    **{j: "arms" for j in SMPL_BODY_JOINTS if any(k in j for k in ("shoulder", "elbow", "wrist"))},
}
# Joints whose bone (parent -> joint) gets the robot's own length between the tracked points.
LENGTH_MATCHED_BONES = ("left_knee", "right_knee", "left_ankle", "right_ankle")
TWIST_FREE_JOINTS = ("left_elbow", "right_elbow")  # orientation target without the twist about the bone
# Foot bones pointing down (the swing of Bandai walks reaches 80 deg below the horizontal) have
# no reliable heading: the heading turn fades out between these horizontal / length fractions.
FOOT_HEADING_FRACTIONS = (0.25, 0.5)
FLAT_FOOT_SIGMA_S = 2.0 / 30.0  # low-pass of the contact mask that blends planted feet to a level roll
NEUTRAL_STATURE_M = 1.721  # embedded SMPL-X neutral body at beta = 0 (skeleton.load_embedded_body_model)


@dataclass
class TeacherTargets:
    positions: np.ndarray  # (T, M, 3) world targets of the mapped robot bodies
    rotations: np.ndarray  # (T, M, 3, 3) world orientation targets of the mapped robot bodies
    contacts: np.ndarray  # (T, 2) bool, human foot planted [left, right]
    human_positions: np.ndarray  # (T, 22, 3) scaled + grounded human joints (for metrics/plots)
    segment_scale: dict[str, float]
    fps: float
    # (T, 4) bool [left toe, left heel, right toe, right heel]: the points the contact terms hold
    # (``contacts.detect_contacts``); None: both points of every planted foot.
    point_contacts: np.ndarray | None = None

    def planted_points(self) -> np.ndarray:
        """(T, 4) bool: the contact points held on the ground (height and sliding terms)."""
        if self.point_contacts is not None:
            return self.point_contacts
        return np.repeat(self.contacts, 2, axis=1)


def segment_scales(clip: HumanClip, robot: Robot) -> dict[str, float]:
    stature = clip.stature_m if np.isfinite(clip.stature_m) and clip.stature_m > 0 else NEUTRAL_STATURE_M
    subject = NEUTRAL_STATURE_M / stature
    return {seg: float(robot.spec.scale[seg]) * subject for seg in ("legs", "torso", "arms")}


def bone_scales(clip: HumanClip, robot: Robot, tracked_points: np.ndarray | None = None) -> dict[int, float]:
    """{joint index: robot bone length / subject bone length} for ``LENGTH_MATCHED_BONES`` whose
    both ends the robot tracks; lengths between the tracked points (the robot file's, or
    ``tracked_points``) at the default posture."""
    points = robot.tracked_points if tracked_points is None else np.asarray(tracked_points, dtype=np.float64)
    pos, rot = robot.fk(np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0, 0.0]]), robot.default_dof_pos[None])
    world = pos[0] + np.einsum("mij,mj->mi", rot[0], points)
    mapped = list(robot.mapped_smpl_joints)
    out = {}
    for joint in LENGTH_MATCHED_BONES:
        parent = SMPL_BODY_JOINTS[SMPL_BODY_PARENTS[JOINT_INDEX[joint]]]
        human = float(np.linalg.norm(clip.rest_offsets[JOINT_INDEX[joint]]))
        if joint in mapped and parent in mapped and human > 1e-6:
            out[JOINT_INDEX[joint]] = float(np.linalg.norm(world[mapped.index(joint)] - world[mapped.index(parent)])) / human
    return out


def scale_down_the_tree(joint_positions: np.ndarray, scales: dict[str, float],
                        bones: dict[int, float] | None = None) -> np.ndarray:
    """Chain scaling: root by the leg factor, every bone by its own factor in ``bones`` or else
    by its segment's."""
    bones = bones or {}
    scaled = np.empty_like(joint_positions)
    scaled[:, 0] = joint_positions[:, 0] * scales["legs"]
    for j in range(1, NUM_BODY_JOINTS):
        parent = SMPL_BODY_PARENTS[j]
        factor = bones.get(j, scales[SEGMENT_OF_JOINT.get(SMPL_BODY_JOINTS[j], "torso")])
        scaled[:, j] = scaled[:, parent] + factor * (joint_positions[:, j] - joint_positions[:, parent])
    return scaled


def robot_ankle_height(robot: Robot) -> float:
    """Height of the foot body origin above the sole when the foot is flat (from its contact points)."""
    return float(-robot.foot_points[..., 2].min())


def orientation_targets(clip: HumanClip, global_rot: np.ndarray) -> np.ndarray:
    """(T, 22, 3, 3) the rotations the mapped robot bodies follow: the global joint rotations,
    with the twist about the forearm removed at ``TWIST_FREE_JOINTS`` (see the module docstring)."""
    targets = global_rot.copy()
    for name in TWIST_FREE_JOINTS:
        joint = JOINT_INDEX[name]
        child = SMPL_BODY_PARENTS.index(joint)  # the wrist: the elbow's only child
        bone = clip.rest_offsets[child]
        norm = np.linalg.norm(bone)
        if norm < 1e-9:
            continue  # no bone direction to twist about
        swing = geo.swing(clip.local_rotations[:, joint - 1], bone / norm)
        targets[:, joint] = global_rot[:, SMPL_BODY_PARENTS[joint]] @ swing
    return targets


ARM_JOINTS = {side: tuple(JOINT_INDEX[f"{side}_{j}"] for j in ("shoulder", "elbow", "wrist")) for side in ("left", "right")}


def widen_shoulders(clip: HumanClip, scaled: np.ndarray, global_rot: np.ndarray, scales: dict[str, float],
                    robot_half_width: float) -> None:
    """Shift each scaled arm chain sideways (in place) so the human shoulder lands at the robot's
    shoulder half-width; the shift turns with the chest (SMPL x = left)."""
    rest = np.zeros((NUM_BODY_JOINTS, 3))
    for j in range(1, NUM_BODY_JOINTS):
        rest[j] = rest[SMPL_BODY_PARENTS[j]] + clip.rest_offsets[j]
    rest = scale_down_the_tree(rest[None], scales)[0]
    chest = global_rot[:, JOINT_INDEX["spine3"]]
    for side, outward in (("left", 1.0), ("right", -1.0)):
        human_half_width = outward * (rest[ARM_JOINTS[side][0], 0] - rest[0, 0])
        shift = chest @ np.array([outward * (robot_half_width - human_half_width), 0.0, 0.0])
        scaled[:, list(ARM_JOINTS[side])] += shift[:, None]


def head_feet_along_human_feet(rotations: np.ndarray, robot: Robot, joint_positions: np.ndarray,
                               contacts: np.ndarray) -> None:
    """Turn the orientation targets of the robot's foot bodies (in place) about the sole normal,
    by one angle per foot and clip, so that while the human foot is planted (``contacts``
    (T, 2)) the sole's heel -> toe axis has on average the heading of the human's foot bone
    (``joint_positions`` (T, 22, 3), z up; circular mean).

    One angle, not a turn per frame: the bone's heading relative to the ankle frame changes with
    the ankle's pitch and roll, and following it frame by frame put that change into the foot
    targets (24 held-out walks/runs x 12 robots: activity PCC median 0.861 -> 0.839, jerk p95
    +10 %). Frames whose bone points down steeply (``FOOT_HEADING_FRACTIONS``) weigh less; a foot
    never planted uses every frame."""
    low, high = FOOT_HEADING_FRACTIONS
    for side, (ankle, foot) in enumerate(FOOT_CHAINS.values()):  # [left, right] (ankle, toe)
        bone = joint_positions[:, JOINT_INDEX[foot]] - joint_positions[:, JOINT_INDEX[ankle]]
        fraction = np.hypot(bone[:, 0], bone[:, 1]) / np.maximum(np.linalg.norm(bone, axis=1), 1e-12)
        weight = np.clip((fraction - low) / (high - low), 0.0, 1.0) * (contacts[:, side] if contacts[:, side].any() else 1.0)
        if not weight.sum() > 0:
            continue
        forward_b, _, normal_b = robot.sole_frames[side].T
        for m in np.flatnonzero(robot.map_body_ids == robot.foot_body_ids[side]):
            forward = rotations[:, m] @ forward_b
            turn = np.arctan2(bone[:, 1], bone[:, 0]) - np.arctan2(forward[:, 1], forward[:, 0])
            mean_turn = np.angle(np.sum(weight * np.exp(1j * turn)))
            rotations[:, m] = rotations[:, m] @ geo.axis_angle_to_matrix(normal_b * mean_turn)


def level_planted_feet(rotations: np.ndarray, robot: Robot, contacts: np.ndarray, fps: float) -> None:
    """Turn the orientation targets of the robot's foot bodies (in place) about the sole's
    heel-toe axis so that the sole's left axis is horizontal while the human foot is planted.

    The human ankle frame rolls with the foot's arch and the capture's marker fit (Bandai: the
    right ankle sits ~7 deg rolled when standing, the left ~3 deg), and nothing else in the
    problem holds the roll: the toe and heel points lie on the sole's centre line. Robots then
    stood on one edge of the sole (median 3.9-6.6 deg while planted on the shipped walk). Only the roll is levelled: the
    toe and heel contact terms already set the pitch. The blend follows the contact mask
    low-passed with FLAT_FOOT_SIGMA_S, so heel strike and toe-off stay smooth."""
    for side in range(2):
        blend = gaussian_filter1d(contacts[:, side].astype(float), FLAT_FOOT_SIGMA_S * fps, mode="nearest")  # in [0, 1]
        forward_b, left_b, normal_b = robot.sole_frames[side].T
        for m in np.flatnonzero(robot.map_body_ids == robot.foot_body_ids[side]):
            forward, left, normal = rotations[:, m] @ forward_b, rotations[:, m] @ left_b, rotations[:, m] @ normal_b
            roll = np.arctan2(-left[:, 2], normal[:, 2])  # about forward: left' = cos(a) left + sin(a) normal
            rotations[:, m] = geo.axis_angle_to_matrix(forward * (roll * blend)[:, None]) @ rotations[:, m]


def build_targets(clip: HumanClip, robot: Robot, tracked_points: np.ndarray | None = None) -> TeacherTargets:
    """The teacher's targets for ``robot``; ``tracked_points`` (M, 3) stands in for the robot
    file's points where the bone lengths are measured (a calibration in progress)."""
    global_rot, global_pos = clip.global_joints()
    scales = segment_scales(clip, robot)
    scaled = scale_down_the_tree(global_pos, scales, bone_scales(clip, robot, tracked_points))
    if robot.spec.shoulder_half_width_m is not None:
        widen_shoulders(clip, scaled, global_rot, scales, robot.spec.shoulder_half_width_m)
    contacts, point_contacts = detect_contacts(global_pos, clip.fps)
    # Ground: put the scaled ankles, where planted, at the robot's ankle height above z = 0.
    ankles = scaled[:, [JOINT_INDEX["left_ankle"], JOINT_INDEX["right_ankle"]], 2]
    planted = ankles[contacts] if contacts.any() else ankles.ravel()
    scaled[..., 2] += robot_ankle_height(robot) - np.percentile(planted, 5)
    smpl_ids = [JOINT_INDEX[j] for j in robot.mapped_smpl_joints]
    offsets = geo.quat_wxyz_to_matrix(robot.rest_offsets_wxyz)  # (M, 3, 3)
    rotations = orientation_targets(clip, global_rot)[:, smpl_ids] @ offsets
    head_feet_along_human_feet(rotations, robot, global_pos, contacts)
    level_planted_feet(rotations, robot, contacts, clip.fps)
    return TeacherTargets(
        positions=scaled[:, smpl_ids],
        rotations=rotations,
        contacts=contacts,
        human_positions=scaled,
        segment_scale=scales,
        fps=clip.fps,
        point_contacts=point_contacts,
    )
