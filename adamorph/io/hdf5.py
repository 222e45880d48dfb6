"""The HDF5 layout for robot trajectories (teacher labels and model outputs alike).

    /                          attrs: format="adamorph-robots", format_version, fps, source_file,
                                      producer ("teacher" / checkpoint), tool, registry_hash
    /human/joint_positions_m   (T, 22, 3) SMPL body joints, world, metres (Z-up)
    /human/root_pos            (T, 3) pelvis
    /human/root_quat_wxyz      (T, 4) pelvis orientation
    /human/local_quat_wxyz     (T, 21, 4) body joints 1..21 relative to their parents (SMPL rest = identity)
    /human/rest_offsets_m      (22, 3) joint offsets from parent at rest; /human/betas (B,)
           attrs: joint_names, parents, fps, body_model, name, stature_m (subject height from
                  betas, drives the human->robot scale), missing_joints (SMPL joints the source lacks)
    /robots/<name>/root_pos        (T, 3)  metres
    /robots/<name>/root_quat_wxyz  (T, 4)  MuJoCo order
    /robots/<name>/dof_pos         (T, N)  radians / metres, columns = attrs["joint_names"]
    /robots/<name>/keypoint_error_m (T,)   mean distance of mapped bodies to their targets
           attrs: joint_names (N,), joint_range (N, 2), fps, producer

Written atomically (temp file + rename); read back with ``read_robot_h5``.
"""

from __future__ import annotations

import io
from pathlib import Path

import h5py
import numpy as np

from adamorph import __version__
from adamorph import geometry as geo
from adamorph.errors import InputError
from adamorph.io.atomic import atomic_output
from adamorph.motion.clip import HumanClip
from adamorph.robots.trajectory import RobotTrajectory

FORMAT = "adamorph-robots"
FORMAT_VERSION = 1


class HDF5FormatError(InputError):
    """An HDF5 file is not an adamorph robot-trajectory file."""


def write_robot_h5(path: str | Path, trajectories: list[RobotTrajectory], human: HumanClip | None = None,
                   attrs: dict[str, str] | None = None) -> None:
    # Built in memory, then written through atomic_output: HDF5 writing straight to a file that
    # hits a full disk leaves a half file and can crash the interpreter when h5py cleans up.
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as h5:
        h5.attrs["format"] = FORMAT
        h5.attrs["format_version"] = FORMAT_VERSION
        h5.attrs["tool"] = f"adamorph {__version__}"
        for key, value in (attrs or {}).items():
            h5.attrs[key] = value
        if trajectories:
            h5.attrs["fps"] = trajectories[0].fps
        if human is not None:
            group = h5.create_group("human")
            _, joints = human.global_joints()
            group.create_dataset("joint_positions_m", data=joints, compression="gzip", compression_opts=1)
            group.create_dataset("root_pos", data=human.root_position)
            group.create_dataset("root_quat_wxyz", data=geo.matrix_to_quat_wxyz(human.root_rotation))
            group.create_dataset("local_quat_wxyz", data=geo.matrix_to_quat_wxyz(human.local_rotations))
            group.create_dataset("rest_offsets_m", data=human.rest_offsets)
            group.create_dataset("betas", data=np.asarray(human.betas, dtype=np.float64))
            group.attrs["body_model"] = human.body_model
            group.attrs["name"] = human.name
            group.attrs["joint_names"] = list(human.joint_names)
            group.attrs["parents"] = list(human.parents)
            group.attrs["fps"] = human.fps
            group.attrs["stature_m"] = float(human.stature_m)
            group.attrs["missing_joints"] = list(human.missing_joints) or [""]  # (h5py: no empty lists)
        robots = h5.create_group("robots")
        for traj in trajectories:
            group = robots.create_group(traj.robot)
            group.create_dataset("root_pos", data=traj.root_pos)
            group.create_dataset("root_quat_wxyz", data=traj.root_quat_wxyz)
            group.create_dataset("dof_pos", data=traj.dof_pos)
            group.create_dataset("keypoint_error_m", data=traj.keypoint_error_m)
            group.attrs["joint_names"] = list(traj.joint_names)
            group.attrs["joint_range"] = traj.joint_range
            group.attrs["fps"] = traj.fps
            group.attrs["producer"] = traj.source
    with atomic_output(path) as stream:
        stream.write(buffer.getbuffer())


def read_robot_h5(path: str | Path) -> tuple[dict[str, RobotTrajectory], dict[str, np.ndarray], dict]:
    """(trajectories by robot, human arrays (may be empty), root attributes)."""
    path = Path(path)
    try:
        h5 = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise HDF5FormatError(f"{path}: not a readable HDF5 file ({exc})") from None
    with h5:
        if h5.attrs.get("format") != FORMAT:
            raise HDF5FormatError(f"{path}: not an adamorph robot file (format attribute missing)")
        if int(h5.attrs.get("format_version", -1)) > FORMAT_VERSION:
            raise HDF5FormatError(f"{path}: format version {h5.attrs['format_version']} is newer than "
                                  f"this adamorph reads ({FORMAT_VERSION}); upgrade adamorph")
        attrs = {k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v) for k, v in h5.attrs.items()}
        trajectories = {}
        try:
            for name, group in h5.get("robots", {}).items():
                trajectories[name] = RobotTrajectory(
                    robot=name, fps=float(group.attrs["fps"]), root_pos=group["root_pos"][()],
                    root_quat_wxyz=group["root_quat_wxyz"][()], dof_pos=group["dof_pos"][()],
                    joint_names=tuple(str(n) for n in group.attrs["joint_names"]),
                    joint_range=np.asarray(group.attrs["joint_range"]),
                    keypoint_error_m=group["keypoint_error_m"][()], source=str(group.attrs.get("producer", "")))
            human = {k: v[()] for k, v in h5["human"].items()} if "human" in h5 else {}
            if "human" in h5:  # scalar/list attributes the clip needs (absent in older files)
                human_attrs = h5["human"].attrs
                if "stature_m" in human_attrs:
                    human["stature_m"] = float(human_attrs["stature_m"])
                if "missing_joints" in human_attrs:
                    human["missing_joints"] = [str(j) for j in human_attrs["missing_joints"] if str(j)]
        except (KeyError, OSError, TypeError, ValueError) as exc:
            raise HDF5FormatError(f"{path}: damaged robot group ({exc})") from None
    for traj in trajectories.values():
        _check_trajectory(path, traj)
    return trajectories, human, attrs


def _check_trajectory(path: Path, traj: RobotTrajectory) -> None:
    """Shapes agree with each other and with the joint names; every value is finite."""
    frames, joints = traj.root_pos.shape[0] if traj.root_pos.ndim else -1, len(traj.joint_names)
    expected = {"root_pos": (frames, 3), "root_quat_wxyz": (frames, 4), "dof_pos": (frames, joints)}
    for field, shape in expected.items():
        value = getattr(traj, field)
        if value.shape != shape or value.dtype.kind not in "fiu":
            raise HDF5FormatError(f"{path}: robots/{traj.robot}/{field} has shape {value.shape} "
                                  f"({value.dtype}), expected {shape} numbers")
        if not np.isfinite(value).all():
            raise HDF5FormatError(f"{path}: robots/{traj.robot}/{field} contains NaN or infinite values")
    if not (np.isfinite(traj.fps) and traj.fps > 0):
        raise HDF5FormatError(f"{path}: robots/{traj.robot} has frame rate {traj.fps}")
