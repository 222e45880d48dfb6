"""A human clip through a checkpoint: per robot a ``RobotTrajectory`` in the teacher's layout.

    features x (T, 135) --standardise--> network --(chunks of frames, one pass for all robots)-->
    y (T, 9 + N_k) --physical units--> root path by dead reckoning from a start pose (w and v
    integrated, the tilt pulled towards the predicted gravity: ``motion.features``) + joints clamped to their ranges

A causal model decodes the clip in chunks that carry the attention cache across them, so the
result equals frame-by-frame streaming and no window seams exist. A full-window model decodes
overlapping windows and cross-fades them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from adamorph import geometry as geo
from adamorph.model.checkpoint import Checkpoint
from adamorph.motion.clip import HumanClip
from adamorph.motion.features import compute_features, dead_reckon_with_gravity
from adamorph.robots.trajectory import RobotTrajectory

CHUNK_FRAMES = 128  # attention cost grows with chunk x (chunk + context); per-call overhead below ~64 (docs/model.md)


def human_features(clip: HumanClip) -> np.ndarray:
    """(T, 135) model input of a clip (``motion.features``)."""
    return compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps).as_array()


@torch.no_grad()
def decode(checkpoint: Checkpoint, features: np.ndarray, betas: np.ndarray, robots: list[str],
           chunk: int = CHUNK_FRAMES) -> dict[str, np.ndarray]:
    """Physical-unit outputs (T, 9 + N_k) = [v, w, g, q] per robot for one clip."""
    model, stats = checkpoint.model, checkpoint.stats
    x = torch.from_numpy(((features - stats.x_mean) / stats.x_std).astype(np.float32))[None]
    b = torch.zeros(1, model.cfg.betas_dim)  # SMPL's 10 betas or SMPL-X's 16: zeros beyond the source's
    given = np.asarray(betas, dtype=np.float32)[: model.cfg.betas_dim]
    b[0, : len(given)] = torch.from_numpy(given)
    frames = x.shape[1]
    if model.cfg.causal:
        state = model.new_state(b, robots)
        parts = [model.step(x[:, s:s + chunk], state) for s in range(0, frames, chunk)]
        outputs = [torch.cat([p[k] for p in parts], dim=1)[0].numpy() for k in range(len(robots))]
    else:
        outputs = _blended_windows(model, x, b, robots, window=model.cfg.context)
    return {r: out * stats.y_std[r] + stats.y_mean[r] for r, out in zip(robots, outputs)}


def _blended_windows(model, x: torch.Tensor, betas: torch.Tensor, robots: list[str], window: int) -> list[np.ndarray]:
    """Windows of ``window`` frames, half a window apart, cross-faded with triangular weights."""
    frames = x.shape[1]
    if frames <= window:
        return [o[0].numpy() for o in model(x, betas, robots)]
    hop = window // 2
    starts = list(range(0, frames - window + 1, hop))
    if starts[-1] != frames - window:
        starts.append(frames - window)
    ramp = np.minimum(np.arange(1, window + 1), np.arange(window, 0, -1)).astype(np.float64)
    total = [None] * len(robots)
    weight = np.zeros(frames)
    for s in starts:
        w = ramp.copy()
        if s == 0:
            w[:hop] = w.max()
        if s == starts[-1]:
            w[-hop:] = w.max()
        outs = model(x[:, s:s + window], betas, robots)
        for k, out in enumerate(outs):
            block = out[0].numpy() * w[:, None]
            if total[k] is None:
                total[k] = np.zeros((frames, block.shape[1]))
            total[k][s:s + window] += block
        weight[s:s + window] += w
    return [t / weight[:, None] for t in total]


@dataclass(frozen=True)
class StartPose:
    position: np.ndarray  # (3,) world
    rotation: np.ndarray  # (3, 3)


def prior_start_pose(checkpoint: Checkpoint, robot: str, clip: HumanClip) -> StartPose:
    """Where a robot starts when nothing better is known: the human's first pelvis pose mapped by
    the checkpoint's per-robot prior (horizontal scale of the path, root height, the rotation
    from the human pelvis frame to the robot's root frame), all learned from the teacher's labels."""
    prior = checkpoint.robot_info(robot)["start_prior"]
    xy = clip.root_position[0, :2] * prior["path_scale"]
    position = np.array([xy[0], xy[1], prior["root_height_m"]])
    return StartPose(position, clip.root_rotation[0] @ np.asarray(prior["root_offset"]))


def to_trajectory(checkpoint: Checkpoint, robot: str, outputs: np.ndarray, fps: float, start: StartPose,
                  source: str = "") -> RobotTrajectory:
    """Dead-reckon the root from the predicted base-frame velocities (the tilt pulled towards the
    predicted gravity) and clamp the joints to their ranges."""
    info = checkpoint.robot_info(robot)
    ranges = np.asarray(info["joint_range"], dtype=np.float64)
    position, rotation = dead_reckon_with_gravity(outputs[:, 0:3], outputs[:, 3:6], outputs[:, 6:9], fps,
                                                  start.position, start.rotation)
    dof = np.clip(outputs[:, 9:].astype(np.float64), ranges[:, 0], ranges[:, 1])
    return RobotTrajectory(robot=robot, fps=fps, root_pos=position, root_quat_wxyz=geo.matrix_to_quat_wxyz(rotation),
                           dof_pos=dof, joint_names=tuple(info["joint_names"]), joint_range=ranges,
                           source=source or checkpoint.producer)


def retarget_clip(checkpoint: Checkpoint, clip: HumanClip, robots: list[str] | None = None,
                  starts: dict[str, StartPose] | None = None) -> dict[str, RobotTrajectory]:
    """Every robot's trajectory for ``clip`` in one decoding pass (default: all the checkpoint's
    robots; start poses from ``starts`` or the checkpoint's prior)."""
    robots = list(robots or checkpoint.robots)
    outputs = decode(checkpoint, human_features(clip), clip.betas, robots)
    starts = starts or {}
    return {r: to_trajectory(checkpoint, r, outputs[r], clip.fps, starts.get(r) or prior_start_pose(checkpoint, r, clip))
            for r in robots}
