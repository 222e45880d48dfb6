"""Retargeting results as MCAP: the human clip's topics plus, per robot, its motion and link frames.

Topics, per robot ``<name>`` (schemas in ``schemas/``, see its README), on top of everything
``write_human_mcap`` writes (same log times: frame i at round(i / fps * 1e9) ns):

* ``/robots/<name>/info``   adamorph.v1.RobotInfo        one message at t = 0
* ``/robots/<name>/state``  adamorph.v1.RobotState       one per frame
* ``/robots/<name>/tf``     foxglove.FrameTransforms     one per frame: ``world -> <name>/<root body>``
  and ``<name>/<parent body> -> <name>/<body>`` for every other body of the MuJoCo tree

The link frames come from the project's batched FK (``forward_kinematics_full``, all frames of a
batch at once); chaining them reproduces the FK body poses, so Foxglove's 3D panel and Rerun draw
each robot's frames with no plugin, and frame ids prefixed by the robot name keep robots (and the
human's ``/tf`` joint frames) apart.
"""

from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adamorph import geometry as geo
from adamorph.io import encoders, schemas
from adamorph.io.mcap_human import (
    WORLD_FRAME, HumanCollector, HumanStream, MCAPFormatError, channels_by_topic, frame_transforms_schema,
    library_errors, open_mcap, read_metadata, require_human_channels, stack_rows, write_streams_mcap,
    ZSTD_LEVEL,
)  # fmt: skip
from adamorph.io.mcap_writer import FrameBatchMcapWriter
from adamorph.io.wire import FrameTable
from adamorph.motion.clip import HumanClip
from adamorph.motion.features import CanonicalFeatures
from adamorph.robots.kinematics import forward_kinematics_full
from adamorph.robots.robot import Robot
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.robots.tree import KinematicTree

ROBOT_SCHEMAS = {"info": "adamorph.v1.RobotInfo", "state": "adamorph.v1.RobotState",
                 "tf": "foxglove.FrameTransforms"}
REQUIRED_KINDS = ("info", "state")  # /tf is derived from these (FK) and may be dropped by a tool
ROBOT_NAME = re.compile(r"[A-Za-z0-9_.\-]+")
_ROBOT_TOPIC = re.compile(r"/robots/([^/]+)/(info|state|tf)")


def robot_topic(name: str, kind: str) -> str:
    """``/robots/<name>/<kind>`` for kind "info", "state" or "tf"."""
    return f"/robots/{name}/{kind}"


def robot_frame_id(robot_name: str, body_name: str) -> str:
    """The tf frame id of a robot body: ``<robot>/<body>``."""
    return f"{robot_name}/{body_name}"


def robot_frame_names(robot: Robot, name: str | None = None) -> tuple[str, ...]:
    """Frame id of every body of ``robot`` (body 0, MuJoCo's world, is ``world``)."""
    name = robot.name if name is None else name
    return (WORLD_FRAME, *(robot_frame_id(name, body or f"body{b}")
                           for b, body in enumerate(robot.tree.body_names) if b > 0))


def _local_tree(tree: KinematicTree) -> KinematicTree:
    """``tree`` with every body hung directly off the world: its FK gives each body's local pose.

    Only ``parent`` differs (FK reads nothing else of the topology); cheap, the arrays are shared.
    """
    flat = np.zeros_like(tree.parent)
    flat[0] = -1
    return dataclasses.replace(tree, parent=flat)


def robot_link_transforms(robot: Robot, root_pos: np.ndarray, root_quat_wxyz: np.ndarray,
                          dof_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each body's pose in its parent body's frame, (T, nbody - 1, 3) and xyzw (T, nbody - 1, 4).

    Row b - 1 is body b (MuJoCo order; a child of the world, the floating root included, is
    relative to the world). This is the project's batched FK run on the tree with every body hung
    off the world, so a body's transform is its offset and own joints only (exactly constant for
    a fixed body): chaining them is ``forward_kinematics_full`` again, to round-off. The root
    keeps the trajectory's own position and quaternion exactly.
    """
    tree = robot.tree
    local = forward_kinematics_full(_local_tree(tree), root_pos, root_quat_wxyz, dof_pos)
    translation = local.body_pos[:, 1:]
    quat_xyzw = geo.matrix_to_quat_xyzw(local.body_rot[:, 1:])
    root = tree.root_body - 1
    translation[:, root] = root_pos
    quat_xyzw[:, root] = geo.quat_wxyz_to_xyzw(np.asarray(root_quat_wxyz, dtype=np.float64))
    return translation, quat_xyzw


def _constant_as_broadcast(values: np.ndarray) -> np.ndarray:
    """A (T, K) column block that is the same in every row as a stride-0 view (encoded once)."""
    if values.shape[0] > 1 and np.array_equal(values.view(np.uint64), np.broadcast_to(
            values[:1].view(np.uint64), values.shape)):
        return np.broadcast_to(values[:1], values.shape)
    return values


def _check_trajectory(traj: RobotTrajectory, robots: dict[str, Robot], clip: HumanClip) -> Robot:
    name = traj.robot
    if not ROBOT_NAME.fullmatch(name or ""):
        raise ValueError(f"robot name {name!r} cannot be a topic segment (letters, digits, _ . - only)")
    if name not in robots:
        given = ", ".join(robots) or "none"
        raise ValueError(f"trajectory for robot {name!r} but no such robot given ({given})")
    robot = robots[name]
    frames, dof = clip.num_frames, len(traj.joint_names)
    if tuple(traj.joint_names) != tuple(robot.joint_names):
        raise ValueError(f"{name}: trajectory joint_names differ from the robot model's")
    expected = {"root_pos": (traj.root_pos, (frames, 3)),
                "root_quat_wxyz": (traj.root_quat_wxyz, (frames, 4)),
                "dof_pos": (traj.dof_pos, (frames, dof)), "joint_range": (traj.joint_range, (dof, 2))}
    for label, (array, shape) in expected.items():
        if np.shape(array) != shape:
            raise ValueError(f"{name}: trajectory {label} has shape {np.shape(array)}, expected {shape} "
                             f"(the clip has {frames} frames)")
    if np.shape(traj.keypoint_error_m) not in ((frames,), (0,)):
        raise ValueError(f"{name}: keypoint_error_m has shape {np.shape(traj.keypoint_error_m)}, "
                         f"expected ({frames},) or (0,)")
    if float(traj.fps) != float(clip.fps):
        raise ValueError(f"{name}: trajectory fps {traj.fps} differs from the clip's {clip.fps}")
    return robot


def _model_source(robot: Robot) -> str:
    asset = robot.spec.asset
    return asset.describe() if asset.kind != "file" else str(robot.spec.source.parent / asset.path)


class RobotStream:
    """One robot's topics as a ``FrameStream``: info once; state and link frames per frame."""

    def __init__(self, traj: RobotTrajectory, robot: Robot) -> None:
        self.traj, self.robot, self.name = traj, robot, traj.robot
        self.root_pos = np.asarray(traj.root_pos, dtype=np.float64)
        self.root_quat_wxyz = np.asarray(traj.root_quat_wxyz, dtype=np.float64)
        self.root_quat_xyzw = geo.quat_wxyz_to_xyzw(self.root_quat_wxyz)
        self.dof_pos = np.asarray(traj.dof_pos, dtype=np.float64)
        errors = np.asarray(traj.keypoint_error_m, dtype=np.float64)
        frames = self.root_pos.shape[0]
        self.residual = errors if errors.size or not frames else np.full(frames, np.nan)  # NaN: not measured
        frame_names = robot_frame_names(robot, self.name)
        self.links = [(frame_names[p], frame_names[b]) for b, p in enumerate(robot.tree.parent) if b > 0]
        self._channels: dict[str, int] = {}

    def _info(self) -> bytes:
        traj = self.traj
        info = schemas.message_class("RobotInfo")(
            name=self.name, joint_names=list(traj.joint_names),
            joint_range_rad=np.asarray(traj.joint_range, dtype=np.float64).ravel().tolist(),
            fps=float(traj.fps), source=_model_source(self.robot), trajectory_source=traj.source)
        return info.SerializeToString()

    def open(self, writer: FrameBatchMcapWriter) -> list[tuple[int, bytes]]:
        for kind, schema_name in ROBOT_SCHEMAS.items():
            data = frame_transforms_schema() if kind == "tf" else schemas.schema_data(schema_name)
            self._channels[kind] = writer.add_channel(robot_topic(self.name, kind),
                                                      writer.schema_id(schema_name, "protobuf", data))
        return [(self._channels["info"], self._info())]

    def frame_bytes(self) -> int:
        names = sum(len(p) + len(c) for p, c in self.links)
        return 8 * (8 + self.dof_pos.shape[1]) + 32 + names + 110 * len(self.links)

    def frame_tables(self, log_time_ns: np.ndarray, frames: slice) -> list[tuple[int, FrameTable]]:
        state = encoders.robot_state_table(log_time_ns, np.arange(frames.start, frames.stop),
                                           self.root_pos[frames], self.root_quat_xyzw[frames],
                                           self.dof_pos[frames], self.residual[frames])
        translation, rotation = robot_link_transforms(self.robot, self.root_pos[frames],
                                                      self.root_quat_wxyz[frames], self.dof_pos[frames])
        tf = encoders.transforms_table(log_time_ns, [
            (parent, child, _constant_as_broadcast(translation[:, k]), _constant_as_broadcast(rotation[:, k]))
            for k, (parent, child) in enumerate(self.links)])
        return [(self._channels["state"], state), (self._channels["tf"], tf)]


def write_retarget_mcap(path: str | os.PathLike, clip: HumanClip, features: CanonicalFeatures,
                        joint_positions: np.ndarray, trajectories: list[RobotTrajectory],
                        robots: dict[str, Robot], metadata: dict[str, str], *,
                        zstd_level: int = ZSTD_LEVEL) -> None:
    """Write the human clip (as ``write_human_mcap``) plus each robot trajectory, atomically.

    ``robots`` maps robot names to models (for FK and the model source); each trajectory is on the
    clip's frames (same count and fps), joints in the model's order. A trajectory without keypoint
    errors (``keypoint_error_m`` empty) is written with NaN residuals and reads back empty.
    """
    streams: list[Any] = [HumanStream(clip, features, joint_positions)]
    seen: set[str] = set()
    for traj in trajectories:
        robot = _check_trajectory(traj, robots, clip)
        if traj.robot in seen:
            raise ValueError(f"two trajectories for robot {traj.robot!r}")
        seen.add(traj.robot)
        streams.append(RobotStream(traj, robot))
    write_streams_mcap(path, clip, streams, metadata, zstd_level=zstd_level)


# -- reading -------------------------------------------------------------------------------------
def robot_channels(path: str | os.PathLike, summary: Any) -> list[str]:
    """Robot names with channels in the file (channel order), after checking their schemas."""
    kinds: dict[str, dict[str, Any]] = {}
    by_id = sorted(channels_by_topic(summary).items(), key=lambda item: item[1][0].id)
    for topic, (channel, schema) in by_id:
        match = _ROBOT_TOPIC.fullmatch(topic)
        if match is None:
            continue
        name, kind = match.groups()
        expected = ROBOT_SCHEMAS[kind]
        if schema is None or schema.name != expected or schema.encoding != "protobuf":
            got = "no schema" if schema is None else f"{schema.encoding} schema {schema.name!r}"
            raise MCAPFormatError(f"{path}: channel {topic} has {got}, expected protobuf {expected!r}")
        kinds.setdefault(name, {})[kind] = channel
    for name, found in kinds.items():
        for kind in REQUIRED_KINDS:
            if kind not in found:
                raise MCAPFormatError(f"{path}: robot {name!r} has no channel {robot_topic(name, kind)} "
                                      f"(found {', '.join(robot_topic(name, k) for k in found)})")
    return list(kinds)


@dataclass
class _RobotCollector:
    name: str
    infos: list[Any] = field(default_factory=list)
    frames: list[int] = field(default_factory=list)
    root_p: list[Any] = field(default_factory=list)
    root_q: list[Any] = field(default_factory=list)
    dof: list[Any] = field(default_factory=list)
    residual: list[float] = field(default_factory=list)

    def add(self, kind: str, message: Any) -> None:
        if kind == "info":
            self.infos.append(message)
        else:
            self.frames.append(message.frame)
            self.root_p.append(message.root_position_m)
            self.root_q.append(message.root_quat_xyzw)
            self.dof.append(message.dof_pos_rad)
            self.residual.append(message.tracking_residual_m)

    def result(self, path: str | os.PathLike, num_frames: int) -> RobotTrajectory:
        info_topic, state_topic = robot_topic(self.name, "info"), robot_topic(self.name, "state")
        if len(self.infos) != 1:
            raise MCAPFormatError(f"{path}: channel {info_topic} has {len(self.infos)} messages, expected 1")
        info = self.infos[0]
        if self.frames != list(range(num_frames)):
            raise MCAPFormatError(f"{path}: {state_topic} must hold frames 0..{num_frames - 1} once each, "
                                  f"like the human topics ({len(self.frames)} messages)")
        dof = len(info.joint_names)
        if len(info.joint_range_rad) != 2 * dof:
            raise MCAPFormatError(f"{path}: {info_topic} has {len(info.joint_range_rad)} joint range values "
                                  f"for {dof} joints")
        residual = np.asarray(self.residual, dtype=np.float64)
        if residual.size and np.isnan(residual).all():
            residual = np.zeros(0)  # written for a trajectory without keypoint errors
        return RobotTrajectory(
            robot=self.name, fps=info.fps,
            root_pos=stack_rows(self.root_p, num_frames, 3, path, f"{state_topic} root_position_m"),
            root_quat_wxyz=geo.quat_xyzw_to_wxyz(
                stack_rows(self.root_q, num_frames, 4, path, f"{state_topic} root_quat_xyzw")),
            dof_pos=stack_rows(self.dof, num_frames, dof, path, f"{state_topic} dof_pos_rad"),
            joint_names=tuple(info.joint_names),
            joint_range=np.asarray(info.joint_range_rad, dtype=np.float64).reshape(dof, 2),
            keypoint_error_m=residual, source=info.trajectory_source)


def read_retarget_mcap(path: str | os.PathLike) -> tuple[
        HumanClip, CanonicalFeatures, np.ndarray, dict[str, RobotTrajectory], dict[str, str]]:
    """Read back ``write_retarget_mcap``: (clip, features, joint positions, trajectories by robot, metadata).

    Robot arrays come back bit-exact (float64). A file with no robot channels (``convert``'s) gives an
    empty dict. Bad input raises ``MCAPFormatError`` naming the file.
    """
    human = HumanCollector()
    with open_mcap(path) as (reader, _), library_errors(path, "reading"):
        summary = reader.get_summary()
        require_human_channels(path, summary)
        collectors = {name: _RobotCollector(name) for name in robot_channels(path, summary)}
        by_topic = {robot_topic(name, kind): (collector, kind)
                    for name, collector in collectors.items() for kind in REQUIRED_KINDS}
        metadata = read_metadata(reader)
        for _, channel, _, message in reader.iter_decoded_messages(
                topics=[*human.topics, *by_topic], log_time_order=True):
            target = by_topic.get(channel.topic)
            if target is None:
                human.add(channel.topic, message)
            else:
                target[0].add(target[1], message)
    clip, features, joints = human.result(path)
    trajectories = {name: collector.result(path, clip.num_frames) for name, collector in collectors.items()}
    return clip, features, joints, trajectories, metadata
