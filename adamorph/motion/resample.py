"""Resampling a HumanClip to another frame rate: SLERP for rotations, linear for positions.

Output frames sit at k / fps_out for every k with k / fps_out <= the clip's last time stamp, so an
integral ratio (120 -> 30 Hz) hits source samples exactly and a non-integral one (50 -> 30 Hz)
interpolates between the two neighbours instead of dropping frames.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from adamorph import geometry as geo
from adamorph.motion.clip import HumanClip


def output_times(num_frames: int, fps_in: float, fps_out: float) -> np.ndarray:
    duration = (num_frames - 1) / fps_in
    count = int(np.floor(duration * fps_out + 1e-6)) + 1
    return np.arange(count) / fps_out


def resample_clip(clip: HumanClip, fps_out: float) -> HumanClip:
    if fps_out <= 0 or not np.isfinite(fps_out):
        raise ValueError(f"output frame rate must be positive, got {fps_out}")
    # BVH frame times carry ~6 digits (0.0333333 s is 30.00003 Hz): treat such rates as equal.
    if abs(clip.fps - fps_out) < 1e-4 * fps_out or clip.num_frames < 2:
        return replace(clip, fps=fps_out)
    src = np.arange(clip.num_frames) / clip.fps
    dst = output_times(clip.num_frames, clip.fps, fps_out)
    position = np.stack([np.interp(dst, src, clip.root_position[:, k]) for k in range(3)], axis=1)
    rotations = np.concatenate([clip.root_rotation[:, None], clip.local_rotations], axis=1)
    rotations = geo.slerp_resample(rotations, src, dst)
    return replace(clip, fps=fps_out, root_position=position, root_rotation=rotations[:, 0],
                   local_rotations=rotations[:, 1:])
