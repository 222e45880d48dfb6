"""A robot motion: trajectory arrays kept apart from the static robot model (MuJoCo's split)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class RobotTrajectory:
    robot: str
    fps: float
    root_pos: np.ndarray  # (T, 3) world, metres (Z-up)
    root_quat_wxyz: np.ndarray  # (T, 4) root body orientation, MuJoCo order
    dof_pos: np.ndarray  # (T, N) radians (hinge) / metres (slide), by joint_names
    joint_names: tuple[str, ...]
    joint_range: np.ndarray  # (N, 2)
    keypoint_error_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (T,) mean mapped-body error
    source: str = ""  # what produced it: "teacher" or a checkpoint

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])
