"""What the viewer and the renderer show, read from any adamorph output file.

* ``.mcap``: the human clip (``convert``) plus any robot trajectories (``ik``'s MCAP, read by
  ``adamorph.io.mcap_robots.read_retarget_mcap``); per-robot metrics from the ``metrics_json``
  key of the provenance record (what `adamorph ik` writes) or a metadata record named ``metrics``.
* ``.h5`` / ``.hdf5``: robot trajectories plus the human (``read_robot_h5``); per-robot metrics
  from the root attribute ``metrics_json``. Files from `adamorph ik` carry the full pose (local
  joint rotations, rest offsets), so the human gets its surface and activity curve; files with
  joint positions only are drawn as a skeleton.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adamorph import geometry as geo

from adamorph.errors import InputError
from adamorph.motion.clip import HumanClip
from adamorph.motion.skeleton import SMPL_BODY_JOINTS, SMPL_BODY_PARENTS
from adamorph.robots.trajectory import RobotTrajectory

METRICS_RECORD = "metrics"
METRICS_ATTR = "metrics_json"


class ViewInputError(InputError):
    """A file given to ``view`` / ``render`` cannot be shown."""


@dataclass
class Scene:
    source: Path
    name: str  # clip name
    subject: str
    fps: float
    joint_positions: np.ndarray | None  # (T, 22, 3) human joints, world (None: no human in the file)
    joint_rotations: np.ndarray | None  # (T, 22, 3, 3) global joint frames (None: not stored)
    clip: HumanClip | None  # full clip when the file has one (MCAP)
    parents: tuple[int, ...] = SMPL_BODY_PARENTS
    joint_names: tuple[str, ...] = SMPL_BODY_JOINTS
    trajectories: dict[str, RobotTrajectory] = field(default_factory=dict)
    metrics: dict[str, dict] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        if self.joint_positions is not None:
            return int(self.joint_positions.shape[0])
        return max((t.num_frames for t in self.trajectories.values()), default=0)

    @property
    def human_root(self) -> np.ndarray | None:
        return None if self.joint_positions is None else self.joint_positions[:, 0]


def _parse_metrics(values: dict[str, str], where: str) -> dict[str, dict]:
    """Per-robot metric dicts from JSON strings: either one dict of dicts, or one dict per robot."""
    metrics: dict[str, dict] = {}
    for key, text in values.items():
        try:
            value = json.loads(text) if isinstance(text, (str, bytes)) else text
        except (TypeError, ValueError):
            raise ViewInputError(f"{where}: metrics {key!r} is not valid JSON") from None
        if isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values()):
            metrics.update(value)
        elif isinstance(value, dict):
            metrics[key] = value
    return metrics


def _mcap_metrics(path: Path) -> dict[str, dict]:
    from mcap.reader import make_reader  # noqa: PLC0415

    try:
        with open(path, "rb") as handle:
            records = {}
            for record in make_reader(handle).iter_metadata():
                if record.name == METRICS_RECORD:
                    records.update(record.metadata)
    except Exception:  # noqa: BLE001 - metrics are optional; the reader above already validated the file
        return {}
    return _parse_metrics(records, str(path))


def _scene_from_clip(path: Path, clip: HumanClip, joints: np.ndarray, trajectories: dict) -> Scene:
    rotations, _ = clip.global_joints()
    return Scene(source=path, name=clip.name, subject=clip.subject, fps=clip.fps, joint_positions=joints,
                 joint_rotations=rotations, clip=clip, parents=tuple(clip.parents),
                 joint_names=tuple(clip.joint_names), trajectories=dict(trajectories))


def load_mcap(path: Path) -> Scene:
    from adamorph.io.mcap_robots import read_retarget_mcap  # noqa: PLC0415 - mujoco-heavy import

    clip, _, joints, trajectories, metadata = read_retarget_mcap(path)
    scene = _scene_from_clip(path, clip, joints, trajectories)
    # `adamorph ik` stores the table in its provenance record; a "metrics" record is also read.
    scene.metrics = _mcap_metrics(path)
    if METRICS_ATTR in metadata:
        scene.metrics.update(_parse_metrics({METRICS_ATTR: metadata[METRICS_ATTR]}, str(path)))
    return scene


def _clip_from_h5(human: dict, fps: float, name: str) -> HumanClip | None:
    needed = ("root_pos", "root_quat_wxyz", "local_quat_wxyz", "rest_offsets_m")
    if not all(k in human for k in needed):
        return None
    root_pos = np.asarray(human["root_pos"], dtype=np.float64)
    local = np.asarray(human["local_quat_wxyz"], dtype=np.float64)
    if root_pos.ndim != 2 or local.shape != (len(root_pos), len(SMPL_BODY_JOINTS) - 1, 4) \
            or not np.isfinite(local).all():
        return None
    return HumanClip(name=name, fps=fps, root_position=root_pos,
                     root_rotation=geo.quat_wxyz_to_matrix(np.asarray(human["root_quat_wxyz"], dtype=np.float64)),
                     local_rotations=geo.quat_wxyz_to_matrix(local),
                     betas=np.asarray(human.get("betas", np.zeros(10)), dtype=np.float64),
                     rest_offsets=np.asarray(human["rest_offsets_m"], dtype=np.float64), body_model="",
                     missing_joints=list(human.get("missing_joints", [])),
                     stature_m=float(human.get("stature_m", float("nan"))))


def load_h5(path: Path) -> Scene:
    from adamorph.io.hdf5 import read_robot_h5  # noqa: PLC0415

    trajectories, human, attrs = read_robot_h5(path)
    joints = human.get("joint_positions_m")
    if joints is not None:
        joints = np.asarray(joints, dtype=np.float64)
        if joints.ndim != 3 or joints.shape[1:] != (len(SMPL_BODY_JOINTS), 3):
            raise ViewInputError(f"{path}: /human/joint_positions_m has shape {joints.shape}, expected (T, 22, 3)")
    fps = float(attrs.get("fps", 0.0) or next((t.fps for t in trajectories.values()), 0.0))
    if not trajectories and joints is None:
        raise ViewInputError(f"{path}: no robots and no human in the file; nothing to show")
    if not fps > 0:
        raise ViewInputError(f"{path}: no frame rate stored (fps attribute missing)")
    metrics_text = attrs.get(METRICS_ATTR)
    metrics = _parse_metrics({METRICS_ATTR: metrics_text}, str(path)) if metrics_text else {}
    name = Path(str(attrs.get("source_file", "") or path.stem)).stem
    clip = _clip_from_h5(human, fps, name)
    if clip is not None:  # full pose stored (files from `adamorph ik`): surface and activity too
        scene = _scene_from_clip(path, clip, joints, trajectories)
        scene.metrics = metrics
        return scene
    return Scene(source=path, name=name, subject=str(attrs.get("subject", "")), fps=fps, joint_positions=joints,
                 joint_rotations=None, clip=None, trajectories=trajectories, metrics=metrics)


def load_scene(path: str | Path) -> Scene:
    """Read any file ``view`` and ``render`` accept; bad files raise ``InputError`` naming the file."""
    path = Path(path)
    if not path.exists():
        raise ViewInputError(f"{path}: no such file")
    if path.is_dir():
        raise ViewInputError(f"{path}: is a directory; give an .mcap or .h5 file")
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        scene = load_mcap(path)
    elif suffix in (".h5", ".hdf5"):
        scene = load_h5(path)
    else:
        raise ViewInputError(f"{path}: unsupported file type {suffix or '(none)'}; expected .mcap or .h5")
    for name, traj in scene.trajectories.items():
        if scene.joint_positions is not None and traj.num_frames != scene.num_frames:
            raise ViewInputError(f"{path}: robot {name} has {traj.num_frames} frames, the human {scene.num_frames}")
    return scene


def select_robots(scene: Scene, robots: tuple[str, ...] | list[str] | None) -> list[str]:
    """Robot names to show: all in the file (``None``/``all``), else the named ones, which must exist."""
    available = list(scene.trajectories)
    wanted = [r for item in (robots or ()) for r in str(item).split(",") if r]
    if not wanted or wanted == ["all"]:
        return available
    missing = [r for r in wanted if r not in scene.trajectories]
    if missing:
        raise ViewInputError(f"{scene.source}: no trajectory for robot(s) {', '.join(missing)} "
                             f"(in file: {', '.join(available) or 'none'})")
    return wanted
