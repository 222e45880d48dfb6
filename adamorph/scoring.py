"""Scoring of robot motion files and datasets: every metric of ``adamorph.metrics``, per robot,
recomputed from the trajectories and the human clip they retarget (``adamorph metrics``).

Nothing stored in the file is trusted: keypoint errors are measured again against the scaled
human targets the teacher tracks (``teacher.targets.build_targets``), and foot contacts are
detected again from the human's feet, so a file from the teacher and one from the model
(``retarget``) are scored the same way.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from adamorph.errors import InputError
from adamorph.metrics import evaluate, keypoint_error
from adamorph.motion.clip import HumanClip
from adamorph.robots.registry import get_robot, robot_files
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.teacher.targets import build_targets

class QualityInputError(InputError):
    """A robot motion file cannot be scored."""


@dataclass
class QualityReport:
    source: Path
    clip: HumanClip
    trajectories: dict[str, RobotTrajectory]
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)  # robot -> metric -> value

    def to_json(self) -> dict:
        return {"source": str(self.source), "clip": self.clip.name, "frames": self.clip.num_frames,
                "fps": self.clip.fps, "robots": self.metrics}


def score_trajectories(clip: HumanClip, trajectories: dict[str, RobotTrajectory], where: str = "",
                       self_collision: bool = True) -> dict[str, dict[str, float]]:
    """Metrics of every trajectory against ``clip``; ``where`` names the file in errors."""
    where = where or "<trajectories>"
    table = {}
    registered = {p.stem for p in robot_files()}
    for name, traj in trajectories.items():
        if name not in registered:
            raise QualityInputError(f"{where}: robot {name!r} is not registered here "
                                    f"(see `adamorph robots`, or add it with `adamorph robots add`)")
        robot = get_robot(name)  # a broken robot file raises its own error, naming that file
        if tuple(traj.joint_names) != tuple(robot.joint_names):
            raise QualityInputError(f"{where}: robot {name}: the file's joints differ from the registered "
                                    f"model's ({len(traj.joint_names)} vs {robot.dof}); was it made with "
                                    f"another robot file?")
        if traj.num_frames != clip.num_frames:
            raise QualityInputError(f"{where}: robot {name} has {traj.num_frames} frames, the human "
                                    f"{clip.num_frames}")
        targets = build_targets(clip, robot)
        fresh = replace(traj, keypoint_error_m=keypoint_error(robot, traj, targets.positions))
        table[name] = evaluate(clip, robot, fresh, targets.planted_points(), check_self_collision=self_collision)
    return table


def score_file(path: str | Path, human: HumanClip | None = None, robots: list[str] | None = None,
               self_collision: bool = True) -> QualityReport:
    """Read an ``ik`` / ``retarget`` output (.mcap or .h5) and score its robots.

    ``human``: the source clip, for files that do not carry the full human pose; ``robots``:
    only these (all in the file when None). Bad files raise ``InputError`` naming the file.
    """
    from adamorph.viz.scene import load_scene, select_robots  # noqa: PLC0415 - mujoco-heavy import

    path = Path(path)
    scene = load_scene(path)
    clip = human if human is not None else scene.clip
    if clip is None:
        raise QualityInputError(f"{path}: the file has no full human pose (local joint rotations); "
                                f"pass the source clip with --human")
    if not scene.trajectories:
        raise QualityInputError(f"{path}: no robot trajectories in the file (a `convert` output? "
                                f"run `adamorph ik` on it first)")
    names = select_robots(scene, robots)
    trajectories = {n: scene.trajectories[n] for n in names}
    report = QualityReport(source=path, clip=clip, trajectories=trajectories)
    report.metrics = score_trajectories(clip, trajectories, str(path), self_collision)
    return report


@dataclass
class DatasetQualityReport:
    """Every clip of a dataset scored (``score_dataset``): clip id -> robot -> metric -> value."""

    folder: Path
    clips: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    frames: int = 0

    @property
    def robots(self) -> list[str]:
        return list(dict.fromkeys(r for table in self.clips.values() for r in table))

    def per_robot(self, key: str) -> dict[str, np.ndarray]:
        """One metric over the clips, per robot (NaNs, e.g. a still clip's PCC, dropped)."""
        values = {r: np.array([t[r][key] for t in self.clips.values() if r in t and key in t[r]], dtype=float)
                  for r in self.robots}
        return {r: v[np.isfinite(v)] for r, v in values.items()}

    def medians(self) -> dict[str, dict[str, float]]:
        """Robot -> metric -> median over the clips."""
        return {r: summary_row({c: t[r] for c, t in self.clips.items() if r in t}) for r in self.robots}

    def to_json(self) -> dict:
        return {"dataset": str(self.folder), "clips": self.clips, "frames": self.frames,
                "median": self.medians()}


def score_dataset(folder: str | Path, robots: list[str] | None = None, self_collision: bool = False,
                  progress=None) -> DatasetQualityReport:
    """Score every clip of a built dataset (``adamorph.dataset``) like ``score_file``;
    ``progress(done, total)`` after each clip."""
    from adamorph.dataset.format import check_registry, read_index  # noqa: PLC0415

    folder = Path(folder)
    # Rescoring reads the robot files (tracked points, ranges): with other files than the labels
    # were made with, the figures would silently mix the two.
    check_registry(folder)
    index = read_index(folder)
    report = DatasetQualityReport(folder=folder)
    for k, entry in enumerate(index["clips"]):
        clip_report = score_file(folder / entry["file"], robots=robots, self_collision=self_collision)
        report.clips[entry["id"]] = clip_report.metrics
        report.frames += clip_report.clip.num_frames
        if progress is not None:
            progress(k + 1, len(index["clips"]))
    return report


def summary_row(metrics: dict[str, dict[str, float]]) -> dict[str, float]:
    """Median of every metric over robots (NaNs ignored)."""
    keys = {k for row in metrics.values() for k in row}
    out = {}
    for key in keys:
        values = np.array([row[key] for row in metrics.values() if key in row], dtype=float)
        if np.isfinite(values).any():
            out[key] = float(np.nanmedian(values))
    return out


def reports_json(reports: list[QualityReport | DatasetQualityReport]) -> str:
    return json.dumps({"files": [r.to_json() for r in reports]}, indent=2, allow_nan=True)
