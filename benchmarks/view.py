"""Seconds to log a clip to Rerun (``adamorph view --save``): human + every robot, columnar API.

Default: a 10-minute clip at 30 fps (18,000 frames) with all 12 registered robots. The human is the
Bandai run clip looped end to end; each robot follows the human root with a smooth synthetic joint
motion inside its limits (the logging cost does not depend on where the numbers came from).
Robot loading (MuJoCo compile, cached per process) is timed apart from logging.

Usage: python benchmarks/view.py [--minutes 10] [--robots all|a,b] [--out /tmp/bench.rrd] [--no-surface]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from adamorph import geometry as geo
from adamorph.motion.clip import HumanClip
from adamorph.motion.load import load_motion
from adamorph.robots.registry import get_robot, load_registry
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.viz.scene import Scene
from adamorph.viz.viewer import save_rrd

CLIP = Path(__file__).resolve().parents[1] / "examples" / "data" / "bandai_run_normal.bvh"


def looped_clip(minutes: float) -> HumanClip:
    clip = load_motion(CLIP)
    frames = int(minutes * 60 * clip.fps)
    reps = -(-frames // clip.num_frames)
    step = clip.root_position[-1] - clip.root_position[0]
    step[2] = 0.0
    root = np.concatenate([clip.root_position + k * step for k in range(reps)])[:frames]
    return HumanClip(
        name=f"{clip.name}_x{reps}", fps=clip.fps, root_position=root,
        root_rotation=np.tile(clip.root_rotation, (reps, 1, 1))[:frames],
        local_rotations=np.tile(clip.local_rotations, (reps, 1, 1, 1))[:frames], betas=clip.betas,
        rest_offsets=clip.rest_offsets, body_model=clip.body_model, subject="bench")


def synthetic_trajectory(name: str, clip: HumanClip) -> RobotTrajectory:
    robot = get_robot(name)
    t = np.arange(clip.num_frames) / clip.fps
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    mid = np.clip(robot.default_dof_pos, lo, hi)
    amp = np.where(np.isfinite(hi - lo), 0.25 * np.minimum(hi - lo, 2.0), 0.5)
    phase = np.arange(robot.dof) * 0.7
    dof = np.clip(mid + amp * np.sin(2 * np.pi * 1.2 * t[:, None] + phase), lo, hi)
    root = clip.root_position * (robot.height / 1.7)
    root[:, 2] = clip.root_position[:, 2] * robot.height / 1.7
    yaw = np.arctan2(clip.root_rotation[:, 1, 2], clip.root_rotation[:, 0, 2])  # SMPL forward (body z) heading
    quat_wxyz = geo.matrix_to_quat_wxyz(geo.axis_angle_to_matrix(np.c_[np.zeros((len(t), 2)), yaw]))
    return RobotTrajectory(robot=name, fps=clip.fps, root_pos=root, root_quat_wxyz=quat_wxyz, dof_pos=dof,
                           joint_names=robot.joint_names, joint_range=robot.joint_ranges)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--robots", default="all")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--no-surface", action="store_true")
    args = parser.parse_args()
    names = sorted(load_registry()) if args.robots == "all" else args.robots.split(",")
    clip = looped_clip(args.minutes)
    start = time.perf_counter()
    for name in names:
        get_robot(name)
    load_s = time.perf_counter() - start
    trajs = {name: synthetic_trajectory(name, clip) for name in names}
    rotations, joints = clip.global_joints()
    scene = Scene(source=Path("bench.mcap"), name=clip.name, subject="bench", fps=clip.fps, joint_positions=joints,
                  joint_rotations=rotations, clip=clip, trajectories=trajs)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "bench.rrd"
        start = time.perf_counter()
        stats = save_rrd(scene, out, names, "grid", human_surface=not args.no_surface)
        total = time.perf_counter() - start
        size_mb = out.stat().st_size / 1e6
    print(f"clip: {clip.num_frames} frames ({clip.num_frames / clip.fps / 60:.1f} min at {clip.fps:g} fps), "
          f"{len(names)} robots, {len(stats.entities)} animated entities, {stats.static_vertices} static vertices")
    print(f"robot loading (MuJoCo compile, not part of logging): {load_s:.2f} s")
    print(f"log human: {stats.seconds['human']:.2f} s; robots: "
          + ", ".join(f"{n} {stats.seconds[n]:.2f}" for n in names))
    print(f"seconds to log the clip (log + write .rrd, {size_mb:.0f} MB): {total:.2f} s")


if __name__ == "__main__":
    main()
