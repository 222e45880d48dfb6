"""Human foot contacts from foot height and speed (the signal the teacher keeps feet planted on).

Two resolutions: per foot (the flat-sole blend, planted height and roll in the metrics) and per
contact point (toe from the SMPL foot joint, heel from the ankle), which the solver's contact
terms use, so a heel that leaves the ground at push-off while the toe is still down is free to
rise (and the toe at heel strike free to come down). Holding both points of a planted foot kept
the sole flat until the toe left and then snapped the leg through: measured on 432 held-out
clip x robot solves (24 walks/runs + 12 other takes x 12 robots), per-point contacts lowered the
median jerk p95 414 -> 324 rad/s^3, the planted points' skating 13.1 -> 6.7 mm/s and keypoint
error 15.33 -> 15.19 mm, and solves with a point deeper than 4 mm fell 13 -> 7; activity PCC
median 0.901 -> 0.905 (walk/run medians: Atlas -0.021, T1 -0.016, GR3 -0.015, GR1T2 +0.010, H1
+0.009, Berkeley +0.008).
"""

from __future__ import annotations

import numpy as np

from adamorph.motion.skeleton import JOINT_INDEX

FOOT_CHAINS = {"left": ("left_ankle", "left_foot"), "right": ("right_ankle", "right_foot")}
HEIGHT_MARGIN_M = (0.06, 0.04)  # ankle, toe: above their lowest height over the clip
MAX_SPEED_MPS = 0.35  # horizontal foot speed of a planted foot (walking heel strike ~0.2)


def _raw_point_contacts(joint_positions: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2, 2) bool [foot, (ankle, toe)]: the joint is low and slow, before gap clean-up."""
    num_frames = joint_positions.shape[0]
    raw = np.zeros((num_frames, 2, 2), dtype=bool)
    all_feet = [JOINT_INDEX[j] for chain in FOOT_CHAINS.values() for j in chain]
    floor = {k: joint_positions[:, all_feet[k::2], 2].min() for k in range(2)}  # ankle, toe floors
    for side, chain in enumerate(FOOT_CHAINS.values()):
        for kind, joint in enumerate(chain):
            pos = joint_positions[:, JOINT_INDEX[joint]]
            speed = np.zeros(num_frames)
            if num_frames > 1:
                step = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1) * fps
                speed[1:], speed[0] = step, step[0]
                speed[:-1] = np.minimum(speed[:-1], speed[1:])  # central-ish: either neighbour slow
            low = pos[:, 2] - floor[kind] < HEIGHT_MARGIN_M[kind]
            raw[:, side, kind] = low & (speed < MAX_SPEED_MPS)
    return raw


def _clean(planted: np.ndarray) -> np.ndarray:
    """Fill one-frame gaps, then drop one-frame blips (a copy)."""
    planted = planted.copy()
    if len(planted) >= 3:
        planted[1:-1] |= planted[:-2] & planted[2:]
        lone = planted.copy()
        lone[1:-1] &= ~(planted[:-2] | planted[2:])
        lone[0] &= ~planted[1]
        lone[-1] &= ~planted[-2]
        planted &= ~lone
    return planted


def detect_contacts(joint_positions: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per foot (T, 2) [left, right] and per point (T, 4) [left toe, left heel, right toe, right
    heel] (the robot files' contact-point order).

    A foot is planted when its ankle or toe is low and slow. Heights are relative to the clip's
    own floor (lowest ankle / toe), so a capture whose floor is not at z = 0 still works.
    One-frame gaps are filled and one-frame blips dropped. The toe point is planted when the
    human's toe (SMPL foot joint) is low and slow, the heel point when the ankle is, each
    cleaned the same way; a point counts only while its foot does, and a planted foot whose
    points both blinked out holds both.
    """
    raw = _raw_point_contacts(joint_positions, fps)
    feet = np.stack([_clean(raw[:, side].any(axis=1)) for side in range(2)], axis=1)
    points = np.zeros((len(joint_positions), 4), dtype=bool)
    for side in range(2):
        ankle, toe = _clean(raw[:, side, 0]) & feet[:, side], _clean(raw[:, side, 1]) & feet[:, side]
        neither = feet[:, side] & ~(ankle | toe)  # the foot is down on alternating points: hold both
        points[:, 2 * side], points[:, 2 * side + 1] = toe | neither, ankle | neither
    return feet, points

