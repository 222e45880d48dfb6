"""The main job: human motion -> every robot with the unified model, whole clips or streaming.

Batch (``retarget_clip``): the clip is decoded once for all robots (``model.infer``), each root
path is dead-reckoned from the predicted base-frame velocities (the tilt pulled towards the
predicted gravity), joints are clamped to their ranges, and the feet are grounded:

  * contacts come from the teacher's own detection on the scaled human (``teacher.targets``);
  * optionally (``pin_feet``) planted points do not slide: while points are planted, the root
    moves by minus their mean horizontal slip, accumulated (a rigid shift: the joints are as
    predicted);
  * planted points sit on the floor: the lowest planted point's height, interpolated between
    contact phases and smoothed, is taken off the root height;
  * no point ends below the floor: what is left is lifted out with the teacher's
    ``lift_out_of_ground`` (Gaussian-blended over neighbouring frames).

Streaming (``Retargeter``): one human frame in, one frame per robot out, with the model's
attention cache (a causal model: the same numbers as the batch path, see ``Retargeter``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d

from adamorph import geometry as geo
from adamorph.errors import InputError
from adamorph.metrics import foot_points_world, keypoint_error
from adamorph.model.checkpoint import Checkpoint, check_robots, load_checkpoint
from adamorph.model.infer import StartPose, decode, human_features, prior_start_pose, to_trajectory
from adamorph.motion.clip import HumanClip
from adamorph.motion.features import GRAVITY_WORLD, dead_reckon_step
from adamorph.robots.registry import get_robot, load_registry
from adamorph.robots.robot import Robot
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.teacher.solver import lift_out_of_ground
from adamorph.teacher.targets import TeacherTargets, build_targets, segment_scales

HEIGHT_SMOOTHING_S = 0.1  # sigma of the planted-height correction


def resolve_model_robots(checkpoint: Checkpoint, requested: str | list[str]) -> list[str]:
    """'all' (the checkpoint's robots) or names; unknown names are a one-line error."""
    items = [requested] if isinstance(requested, str) else list(requested)
    names: list[str] = []
    for item in items:
        for name in filter(None, (p.strip() for p in item.split(","))):
            names.extend(checkpoint.robots if name == "all" else [name])
    if not names:
        raise InputError("--robots: no robot names given (use 'all' or names from `adamorph robots`)")
    registered = load_registry()
    unknown = [n for n in names if n not in registered and n not in checkpoint.robots]
    if unknown:
        raise InputError(f"--robots: unknown robot {unknown[0]!r} (valid: {', '.join(checkpoint.robots)})")
    names = list(dict.fromkeys(names))
    check_robots(checkpoint, names, {n: (get_robot(n).joint_names, get_robot(n).joint_ranges)
                                     for n in names if n in registered})
    return names


def load_model(path: str | None = None, robots: str | list[str] = "all") -> tuple[Checkpoint, list[str]]:
    """The checkpoint (default: the shipped one) and the requested robots, checked against it
    and against the robot files in use."""
    checkpoint = load_checkpoint(path)
    return checkpoint, resolve_model_robots(checkpoint, robots)


def start_pose(checkpoint: Checkpoint, robot: Robot, clip: HumanClip) -> StartPose:
    """The checkpoint's prior start pose, its horizontal position scaled like the teacher's
    targets (the human's pelvis path times the robot's leg scale)."""
    prior = prior_start_pose(checkpoint, robot.name, clip)
    xy = clip.root_position[0, :2] * segment_scales(clip, robot)["legs"]
    return StartPose(np.array([xy[0], xy[1], prior.position[2]]), prior.rotation)


def _shift_root(traj: RobotTrajectory, offset: np.ndarray) -> RobotTrajectory:
    return replace(traj, root_pos=traj.root_pos + offset)


def pin_planted_feet(robot: Robot, traj: RobotTrajectory, planted: np.ndarray) -> RobotTrajectory:
    """Root shifted so that the points planted in two consecutive frames do not slide."""
    feet = foot_points_world(robot, traj)[..., :2]
    held = planted[1:] & planted[:-1]  # (T-1, 4)
    slip = np.diff(feet, axis=0)  # (T-1, 4, 2)
    count = held.sum(axis=1, keepdims=True)
    mean_slip = (slip * held[..., None]).sum(axis=1) / np.maximum(count, 1)
    offset = np.zeros((traj.num_frames, 3))
    offset[1:, :2] = -np.cumsum(mean_slip, axis=0)
    return _shift_root(traj, offset)


def seat_planted_feet(robot: Robot, traj: RobotTrajectory, planted: np.ndarray) -> RobotTrajectory:
    """Root height corrected so that planted points rest on the floor, then lifted so that no
    point is below it (``teacher.solver.lift_out_of_ground``)."""
    heights = foot_points_world(robot, traj)[..., 2]  # (T, 4)
    frames = np.arange(traj.num_frames)
    any_planted = planted.any(axis=1)
    offset = np.zeros((traj.num_frames, 3))
    if any_planted.any():
        lowest_planted = np.where(planted, heights, np.inf).min(axis=1)
        correction = np.interp(frames, frames[any_planted], -lowest_planted[any_planted])
        offset[:, 2] = gaussian_filter1d(correction, HEIGHT_SMOOTHING_S * traj.fps, mode="nearest")
    offset[:, 2] += lift_out_of_ground(heights.min(axis=1) + offset[:, 2], traj.fps)
    return _shift_root(traj, offset)


def ground_feet(robot: Robot, traj: RobotTrajectory, targets: TeacherTargets, pin_feet: bool = False) -> RobotTrajectory:
    """Seat the planted feet on the floor and lift what is below it; with ``pin_feet`` also stop
    planted points from sliding (off by default: it makes the root follow the predicted legs'
    stride instead of the predicted root speed; measured in docs/model.md)."""
    planted = targets.planted_points()
    if pin_feet:
        traj = pin_planted_feet(robot, traj, planted)
    return seat_planted_feet(robot, traj, planted)


@dataclass
class RetargetResult:
    trajectories: dict[str, RobotTrajectory]
    targets: dict[str, TeacherTargets]


def retarget_clip(clip: HumanClip, checkpoint: Checkpoint, robots: list[str], ground: bool = True,
                  pin_feet: bool = False) -> RetargetResult:
    """Every requested robot's trajectory for ``clip`` from one decoding pass, grounded, with its
    per-frame keypoint error against the teacher's targets (the HDF5 layout of ``ik``)."""
    check_clip(clip, clip.source_file or clip.name)
    outputs = decode(checkpoint, human_features(clip), clip.betas, robots)
    trajectories, all_targets = {}, {}
    for name in robots:
        robot = get_robot(name)
        traj = to_trajectory(checkpoint, name, outputs[name], clip.fps, start_pose(checkpoint, robot, clip))
        targets = build_targets(clip, robot)
        if ground:
            traj = ground_feet(robot, traj, targets, pin_feet)
        trajectories[name] = replace(traj, keypoint_error_m=keypoint_error(robot, traj, targets.positions))
        all_targets[name] = targets
    return RetargetResult(trajectories, all_targets)


@dataclass
class RobotFrame:
    """One streamed frame of one robot, in the HDF5 layout's world frame and conventions."""

    root_pos: np.ndarray  # (3,) metres
    root_quat_wxyz: np.ndarray  # (4,)
    dof_pos: np.ndarray  # (N,) joints in the robot file's order, clamped to their ranges


class _FootProbe:
    """Height of a robot's lowest toe/heel point in one pose, by MuJoCo's C forward kinematics:
    for a single frame it is several times faster than ``metrics.foot_points_world``, whose
    batched FK pays its set-up per call (the streaming step runs this once per robot)."""

    def __init__(self, robot: Robot) -> None:
        import mujoco  # noqa: PLC0415

        self._mujoco, self.robot = mujoco, robot
        self.data = mujoco.MjData(robot.model)
        self.body_ids = np.repeat(robot.foot_body_ids, 2)
        self.points = robot.foot_points.reshape(4, 3)

    def lowest(self, root_pos: np.ndarray, root_quat_wxyz: np.ndarray, dof_pos: np.ndarray) -> float:
        self.data.qpos[:] = self.robot.qpos(root_pos, root_quat_wxyz, dof_pos)
        self._mujoco.mj_kinematics(self.robot.model, self.data)
        rot = self.data.xmat[self.body_ids].reshape(4, 3, 3)
        return float((self.data.xpos[self.body_ids, 2] + np.einsum("kj,kj->k", rot[:, 2], self.points)).min())


class Retargeter:
    """Streaming retargeting for teleoperation: ``step`` takes one human frame and returns a
    frame for every robot.

        rt = Retargeter(robots="all", betas=clip.betas, fps=30)
        for t in range(T):
            frames = rt.step(root_position[t], root_rotation[t], local_rotations[t])

    The model is causal and keeps a key/value cache of the last ``context`` frames, so each step
    costs one frame's worth of attention. Frame 0 has no velocity yet: it is answered with zero
    root velocity, and at frame 1 the two frames are decoded again with frame 0 taking frame 1's
    velocities, as the batch features define it; from then on every output equals the batch
    path's (``retarget_clip(..., ground=False)``) to float precision. Grounding, which needs the
    whole clip, is replaced by lifting each frame out of the floor on its own.
    """

    def __init__(self, robots: str | list[str] = "all", betas: np.ndarray | None = None, fps: float = 30.0,
                 checkpoint: str | Checkpoint | None = None, ground: bool = True,
                 stature_m: float | None = None) -> None:
        """``stature_m``: the subject's height (default: from ``betas`` with the embedded body
        model), which scales where each robot starts, as in the teacher's targets."""
        import torch  # noqa: PLC0415

        self._torch = torch
        if isinstance(checkpoint, Checkpoint):
            self.checkpoint = checkpoint
            self.robots = resolve_model_robots(checkpoint, robots)
        else:
            self.checkpoint, self.robots = load_model(checkpoint, robots)
        if not self.checkpoint.model.cfg.causal:
            raise InputError(f"{self.checkpoint.path}: a full-window model cannot stream (train a causal one)")
        self.fps = float(fps)
        self.ground = ground
        self.models = {r: get_robot(r) for r in self.robots}
        self._ranges = {r: np.asarray(self.checkpoint.robot_info(r)["joint_range"], dtype=np.float64)
                        for r in self.robots}
        self._feet = {r: _FootProbe(self.models[r]) for r in self.robots}
        dim = self.checkpoint.model.cfg.betas_dim
        self.betas = np.zeros(dim, dtype=np.float32)
        if betas is not None:
            given = np.asarray(betas, dtype=np.float32)[:dim]
            self.betas[: len(given)] = given
        if stature_m is None:
            from adamorph.motion.skeleton import load_embedded_body_model  # noqa: PLC0415

            stature_m = load_embedded_body_model().stature(self.betas.astype(np.float64))
        self.stature_m = float(stature_m)
        stats = self.checkpoint.stats
        self._x_mean, self._x_std = stats.x_mean, stats.x_std
        self.reset()

    def reset(self) -> None:
        self._frames = 0
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self._first: np.ndarray | None = None  # frame 0's joint features, for its re-decoding
        self._state = None
        # per robot (rows in self.robots' order): root position and rotation of the last frame
        self._position = self._rotation = None
        self._start: dict[str, StartPose] = {}

    def _features(self, position: np.ndarray, rotation: np.ndarray, local: np.ndarray) -> np.ndarray:
        x = np.zeros(9 + 6 * len(local))
        if self._previous is not None:
            prev_pos, prev_rot = self._previous
            x[0:3] = rotation.T @ (position - prev_pos) * self.fps
            x[3:6] = geo.so3_log((prev_rot.T @ rotation)[None])[0] * self.fps
        x[6:9] = rotation.T @ GRAVITY_WORLD
        x[9:] = geo.matrix_to_rot6d(local).reshape(-1)
        return x

    def _decode(self, x: np.ndarray) -> list[np.ndarray]:
        torch = self._torch
        standard = ((x - self._x_mean) / self._x_std).astype(np.float32)
        with torch.no_grad():
            out = self.checkpoint.model.step(torch.from_numpy(standard)[None], self._state)
        stats = self.checkpoint.stats
        return [o[0].numpy() * stats.y_std[r] + stats.y_mean[r] for r, o in zip(self.robots, out)]

    def step(self, root_position: np.ndarray, root_rotation: np.ndarray, local_rotations: np.ndarray
             ) -> dict[str, RobotFrame]:
        """One human frame (pelvis position (3,), rotation (3, 3), 21 local joint rotations
        (21, 3, 3)) -> {robot: RobotFrame}."""
        torch = self._torch
        position = np.asarray(root_position, dtype=np.float64)
        rotation = np.asarray(root_rotation, dtype=np.float64)
        local = np.asarray(local_rotations, dtype=np.float64)
        if position.shape != (3,) or rotation.shape != (3, 3) or local.shape != (21, 3, 3):
            raise ValueError("step expects root_position (3,), root_rotation (3, 3), local_rotations (21, 3, 3)")
        if not (np.isfinite(position).all() and np.isfinite(rotation).all() and np.isfinite(local).all()):
            raise ValueError("step got NaN or infinite values")
        x = self._features(position, rotation, local)
        if self._frames == 0:
            self._state = self.checkpoint.model.new_state(torch.from_numpy(self.betas)[None], self.robots)
            self._first = x
            clip = HumanClip(name="stream", fps=self.fps, root_position=position[None], root_rotation=rotation[None],
                             local_rotations=local[None], betas=self.betas.astype(np.float64),
                             rest_offsets=np.zeros((22, 3)), body_model="stream", stature_m=self.stature_m)
            self._start = {r: start_pose(self.checkpoint, self.models[r], clip) for r in self.robots}
            rows = [out[0] for out in self._decode(x[None])]
        elif self._frames == 1:  # frame 0 gets frame 1's velocities, as in the batch features
            first = self._first.copy()
            first[0:6] = x[0:6]
            self._state = self.checkpoint.model.new_state(torch.from_numpy(self.betas)[None], self.robots)
            both = self._decode(np.stack([first, x]))
            self._advance_roots(np.stack([out[0, :9] for out in both]), first_frame=True)
            rows = [out[1] for out in both]
        else:
            rows = [out[0] for out in self._decode(x[None])]
        self._previous = (position, rotation)
        root_pos, root_rot = self._advance_roots(np.stack([y[:9] for y in rows]), first_frame=self._frames == 0)
        quats = geo.matrix_to_quat_wxyz(root_rot)
        frames = {r: self._frame(r, y, root_pos[k], quats[k]) for k, (r, y) in enumerate(zip(self.robots, rows))}
        self._frames += 1
        return frames

    def _advance_roots(self, roots: np.ndarray, first_frame: bool) -> tuple[np.ndarray, np.ndarray]:
        """The running form of ``motion.features.dead_reckon_with_gravity``, all robots at once:
        ``roots`` (R, 9) = [v, w, g] per robot -> root positions (R, 3), rotations (R, 3, 3)."""
        roots = roots.astype(np.float64)
        if first_frame:
            position = np.stack([self._start[r].position for r in self.robots]).astype(np.float64)
            rotation = np.stack([self._start[r].rotation for r in self.robots]).astype(np.float64)
        else:
            position, rotation = dead_reckon_step(self._position, self._rotation, roots[:, 0:3], roots[:, 3:6],
                                                  roots[:, 6:9], self.fps)
        self._position, self._rotation = position, rotation
        return position, rotation

    def _frame(self, robot: str, y: np.ndarray, root_pos: np.ndarray, quat: np.ndarray) -> RobotFrame:
        ranges = self._ranges[robot]
        dof = np.clip(y[9:].astype(np.float64), ranges[:, 0], ranges[:, 1])
        root = root_pos.copy()
        if self.ground:
            root[2] += max(0.0, -self._feet[robot].lowest(root, quat, dof))
        return RobotFrame(root_pos=root, root_quat_wxyz=quat, dof_pos=dof)


def stream_clip(clip: HumanClip, checkpoint: Checkpoint, robots: list[str]) -> RetargetResult:
    """A whole clip through the streaming ``Retargeter``, frame by frame (``retarget --causal``)."""
    check_clip(clip, clip.source_file or clip.name)
    streamer = Retargeter(robots, clip.betas, clip.fps, checkpoint, stature_m=clip.stature_m)
    frames = [streamer.step(clip.root_position[t], clip.root_rotation[t], clip.local_rotations[t])
              for t in range(clip.num_frames)]
    trajectories, all_targets = {}, {}
    for name in robots:
        robot = get_robot(name)
        info = checkpoint.robot_info(name)
        traj = RobotTrajectory(robot=name, fps=clip.fps, root_pos=np.stack([f[name].root_pos for f in frames]),
                               root_quat_wxyz=np.stack([f[name].root_quat_wxyz for f in frames]),
                               dof_pos=np.stack([f[name].dof_pos for f in frames]),
                               joint_names=tuple(info["joint_names"]),
                               joint_range=np.asarray(info["joint_range"], dtype=np.float64),
                               source=checkpoint.producer)
        targets = build_targets(clip, robot)
        trajectories[name] = replace(traj, keypoint_error_m=keypoint_error(robot, traj, targets.positions))
        all_targets[name] = targets
    return RetargetResult(trajectories, all_targets)


def score(clip: HumanClip, result: RetargetResult) -> dict[str, dict[str, float]]:
    """Per-robot metrics of a retarget result (``metrics.evaluate``, no self-collision pass)."""
    from adamorph.metrics import evaluate  # noqa: PLC0415

    return {name: evaluate(clip, get_robot(name), traj, result.targets[name].planted_points(),
                           check_self_collision=False)
            for name, traj in result.trajectories.items()}


def write_outputs(source: str, clip: HumanClip, result: RetargetResult, checkpoint: Checkpoint,
                  table: dict[str, dict[str, float]], mcap_path=None, h5_path=None) -> None:
    """The ``ik`` layouts (HDF5 and MCAP), the producer being the checkpoint's name and hash."""
    import json  # noqa: PLC0415

    from adamorph.io.hdf5 import write_robot_h5  # noqa: PLC0415
    from adamorph.robots.registry import registry_hash  # noqa: PLC0415

    trajectories = list(result.trajectories.values())
    attrs = {"source_file": str(source), "producer": checkpoint.producer, "registry_hash": registry_hash(result.trajectories),
             "metrics_json": json.dumps(table), "checkpoint": checkpoint.name, "checkpoint_sha256": checkpoint.sha256}
    if h5_path is not None:
        write_robot_h5(h5_path, trajectories, human=clip, attrs=attrs)
    if mcap_path is not None:
        from adamorph.io.mcap_robots import write_retarget_mcap  # noqa: PLC0415
        from adamorph.motion.features import compute_features  # noqa: PLC0415

        features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
        _, joints = clip.global_joints()
        write_retarget_mcap(mcap_path, clip, features, joints, trajectories,
                            {n: get_robot(n) for n in result.trajectories},
                            {**attrs, "fps": f"{clip.fps:g}", "body_model": clip.body_model})


def check_clip(clip: HumanClip, where: str) -> None:
    """Refuse input the model cannot use (too short, NaN) with a one-line error."""
    if clip.num_frames < 2:
        raise InputError(f"{where}: {clip.num_frames} frame(s); retargeting needs at least 2 (one frame of "
                         f"velocity context)")
    for label, values in (("root position", clip.root_position), ("root rotation", clip.root_rotation),
                          ("joint rotations", clip.local_rotations), ("betas", clip.betas)):
        if not np.isfinite(values).all():
            raise InputError(f"{where}: NaN or infinite values in the {label}")


@dataclass(frozen=True)
class RetargetJob:
    source: object  # Path
    mcap_path: object
    h5_path: object
    causal: bool = False
    ground: bool = True
    fps: float = 30.0
    pin_feet: bool = False


_WORKER_MODEL: tuple[Checkpoint, list[str]] | None = None  # inherited by forked workers, or set by Ray's


def _install_model(checkpoint: Checkpoint, robots: list[str]) -> None:
    global _WORKER_MODEL
    _WORKER_MODEL = (checkpoint, robots)
    for name in robots:
        get_robot(name)


def _run_job(job: RetargetJob) -> tuple[object, int, str]:
    from adamorph.errors import describe_os_error  # noqa: PLC0415
    from adamorph.motion.load import LoadOptions, load_human  # noqa: PLC0415

    checkpoint, robots = _WORKER_MODEL
    try:
        clip = load_human(job.source, LoadOptions(fps=job.fps))
        check_clip(clip, str(job.source))
        result = stream_clip(clip, checkpoint, robots) if job.causal else retarget_clip(clip, checkpoint, robots,
                                                                                        job.ground, job.pin_feet)
        write_outputs(str(job.source), clip, result, checkpoint, score(clip, result), job.mcap_path, job.h5_path)
        return job.source, clip.num_frames, ""
    except InputError as exc:
        return job.source, 0, str(exc)
    except OSError as exc:
        return job.source, 0, describe_os_error(exc, job.source)


def retarget_files(jobs: list[RetargetJob], checkpoint: Checkpoint, robots: list[str], workers: int | None = None,
                   ray_address: str | None = None):
    """Yield (source, frames, error) for every job, in a fork pool (one clip per task); the
    model and robots are loaded once here and inherited by the workers. With ``ray_address``
    (``""``: a local Ray, or a cluster address) the jobs are Ray tasks (``workers``: at most
    that many at once) and the model travels once to every worker through Ray's object store."""
    import os  # noqa: PLC0415

    from adamorph.worker_pool import WorkerPool  # noqa: PLC0415

    if ray_address is not None:
        from adamorph.ray_pool import RayPool  # noqa: PLC0415

        with RayPool(ray_address, workers, initializer=_install_model, initargs=(checkpoint, robots)) as pool:
            yield from pool.imap_unordered(_run_job, jobs)
        return
    _install_model(checkpoint, robots)
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:
        for job in jobs:
            yield _run_job(job)
        return
    import torch  # noqa: PLC0415

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one clip per process: processes, not threads, share the cores
    try:
        with WorkerPool(workers) as pool:
            yield from pool.imap_unordered(_run_job, jobs)
    finally:
        torch.set_num_threads(threads)
