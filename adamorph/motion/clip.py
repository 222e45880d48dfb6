"""``HumanClip``: one human motion in the project's canonical form, whatever file it came from.

World frame: Z-up, metres (the AMASS convention). Root = SMPL pelvis joint. Rotations are
matrices here (quaternion fields appear only at file boundaries, each named by its order).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from adamorph.motion.skeleton import SMPL_BODY_JOINTS, SMPL_BODY_PARENTS, forward_kinematics


@dataclass
class HumanClip:
    name: str
    fps: float
    root_position: np.ndarray  # (T, 3) pelvis joint in the world, metres
    root_rotation: np.ndarray  # (T, 3, 3) pelvis orientation (SMPL body frame -> world)
    local_rotations: np.ndarray  # (T, 21, 3, 3) body joints 1..21 relative to parent, SMPL rest = I
    betas: np.ndarray  # (B,) SMPL shape parameters (B = 10 or 16 as in the source)
    rest_offsets: np.ndarray  # (22, 3) joint offsets from parent at rest for these betas (row 0: pelvis)
    body_model: str  # description of the body model that produced rest_offsets
    gender: str = "neutral"
    source_file: str = ""
    source_format: str = ""  # "bvh", "amass-smplh", "amass-smplx", "amass-smpl"
    source_fps: float = 0.0
    subject: str = ""
    missing_joints: list[str] = field(default_factory=list)  # SMPL joints the source lacks (identity)
    stature_m: float = float("nan")  # subject height estimated from betas

    joint_names: tuple[str, ...] = SMPL_BODY_JOINTS
    parents: tuple[int, ...] = SMPL_BODY_PARENTS

    @property
    def num_frames(self) -> int:
        return int(self.root_position.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps if self.fps > 0 else 0.0

    def global_joints(self) -> tuple[np.ndarray, np.ndarray]:
        """Global joint rotations (T, 22, 3, 3) and positions (T, 22, 3) by body-model FK."""
        return forward_kinematics(self.root_position, self.root_rotation, self.local_rotations,
                                  self.rest_offsets)

