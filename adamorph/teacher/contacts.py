"""Human foot contacts from foot height and speed (the signal the teacher keeps feet planted on)."""

from __future__ import annotations

import numpy as np

from adamorph.motion.skeleton import JOINT_INDEX

FOOT_CHAINS = {"left": ("left_ankle", "left_foot"), "right": ("right_ankle", "right_foot")}
HEIGHT_MARGIN_M = (0.06, 0.04)  # ankle, toe: above their lowest height over the clip
MAX_SPEED_MPS = 0.35  # horizontal foot speed of a planted foot (walking heel strike ~0.2)


def detect_foot_contacts(joint_positions: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2) bool, [left, right]: a foot is planted when its ankle or toe is low and slow.

    Heights are relative to the clip's own floor (lowest ankle / toe), so a capture whose floor
    is not at z = 0 still works. One-frame gaps are filled and one-frame blips dropped.
    """
    num_frames = joint_positions.shape[0]
    contacts = np.zeros((num_frames, 2), dtype=bool)
    all_feet = [JOINT_INDEX[j] for chain in FOOT_CHAINS.values() for j in chain]
    floor = {k: joint_positions[:, all_feet[k::2], 2].min() for k in range(2)}  # ankle, toe floors
    for side, (ankle, toe) in enumerate(FOOT_CHAINS.values()):
        planted = np.zeros(num_frames, dtype=bool)
        for kind, joint in enumerate((ankle, toe)):
            pos = joint_positions[:, JOINT_INDEX[joint]]
            speed = np.zeros(num_frames)
            if num_frames > 1:
                step = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1) * fps
                speed[1:], speed[0] = step, step[0]
                speed[:-1] = np.minimum(speed[:-1], speed[1:])  # central-ish: either neighbour slow
            low = pos[:, 2] - floor[kind] < HEIGHT_MARGIN_M[kind]
            planted |= low & (speed < MAX_SPEED_MPS)
        if num_frames >= 3:
            planted[1:-1] |= planted[:-2] & planted[2:]  # fill one-frame gaps
            lone = planted.copy()
            lone[1:-1] &= ~(planted[:-2] | planted[2:])
            lone[0] &= ~planted[1]
            lone[-1] &= ~planted[-2]
            planted &= ~lone  # drop one-frame blips
        contacts[:, side] = planted
    return contacts
