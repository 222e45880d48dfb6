"""The unified model against the teacher on held-out clips, decoded end to end.

For every validation clip of a dataset, the model's trajectory (``model.infer``, started from the
teacher's first root pose so positions are comparable) and the teacher's label are scored the same
way (``scoring.score_trajectories``: root-speed and activity PCCs, keypoint error, limits, skating,
penetration), plus the model's joint RMSE against the teacher. ``compare`` gives per-robot medians
of both side by side; ``ModelValidator`` plugs that into training (``Trainer.run(validate=...)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adamorph import geometry as geo
from adamorph.model.checkpoint import Checkpoint
from adamorph.model.infer import StartPose, retarget_clip
from adamorph.motion.clip import HumanClip
from adamorph.scoring import score_trajectories
from adamorph.robots.trajectory import RobotTrajectory

FIGURES = ("root_speed_pcc", "root_speed_pcc_raw", "activity_pcc", "activity_pcc_raw", "keypoint_error_mm",
           "limit_violations", "foot_skate_mps", "penetration_mm", "jerk_p95_radps3")


@dataclass
class LabelledClip:
    clip_id: str
    clip: HumanClip
    teacher: dict[str, RobotTrajectory]
    teacher_metrics: dict[str, dict[str, float]] = field(default_factory=dict)


def load_labelled_clips(folder: str | Path, clip_ids: list[str], robots: list[str]) -> list[LabelledClip]:
    """The human clip and teacher trajectories of dataset clips, with the teacher's scores."""
    from adamorph.viz.scene import load_scene  # noqa: PLC0415 - mujoco-heavy import

    out = []
    for clip_id in clip_ids:
        scene = load_scene(Path(folder) / "clips" / f"{clip_id}.h5")
        teacher = {r: scene.trajectories[r] for r in robots}
        item = LabelledClip(clip_id, scene.clip, teacher)
        item.teacher_metrics = score_trajectories(scene.clip, teacher, clip_id, self_collision=False)
        out.append(item)
    return out


def teacher_start(traj: RobotTrajectory) -> StartPose:
    return StartPose(traj.root_pos[0].copy(), geo.quat_wxyz_to_matrix(traj.root_quat_wxyz[0]))


def score_model(checkpoint: Checkpoint, clips: list[LabelledClip], robots: list[str]) -> dict[str, dict[str, list]]:
    """robot -> figure -> values over the clips, for the model ("model/...") and the teacher."""
    table: dict[str, dict[str, list]] = {r: {} for r in robots}
    for item in clips:
        starts = {r: teacher_start(item.teacher[r]) for r in robots}
        predicted = retarget_clip(checkpoint, item.clip, robots, starts)
        scores = score_trajectories(item.clip, predicted, item.clip_id, self_collision=False)
        for r in robots:
            row = table[r]
            for key in FIGURES:
                row.setdefault(f"model/{key}", []).append(scores[r].get(key, np.nan))
                row.setdefault(f"teacher/{key}", []).append(item.teacher_metrics[r].get(key, np.nan))
            error = predicted[r].dof_pos - item.teacher[r].dof_pos
            row.setdefault("model/joint_rmse_rad", []).append(float(np.sqrt(np.mean(error ** 2))))
    return table


def medians(table: dict[str, dict[str, list]]) -> dict[str, dict[str, float]]:
    return {r: {k: float(np.nanmedian(v)) if np.isfinite(v).any() else float("nan") for k, v in row.items()}
            for r, row in table.items()}


class ModelValidator:
    """``Trainer.run(validate=ModelValidator(...))``: per-robot medians on held-out clips."""

    def __init__(self, folder: str | Path, clip_ids: list[str], robots: list[str]) -> None:
        self.robots = robots
        self.clips = load_labelled_clips(folder, clip_ids, robots)

    def __call__(self, trainer) -> dict[str, float]:
        checkpoint = Checkpoint(path=trainer.run_dir / "training", model=trainer.model.eval(), stats=trainer.stats,
                                meta=trainer.info.to_json())
        result = medians(score_model(checkpoint, self.clips, self.robots))
        flat = {f"{k}/{r}": v for r, row in result.items() for k, v in row.items()}
        for key in ("model/root_speed_pcc", "model/activity_pcc", "model/joint_rmse_rad"):
            flat[key] = float(np.nanmedian([result[r][key] for r in self.robots]))
        return flat
