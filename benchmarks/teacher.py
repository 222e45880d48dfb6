"""Teacher speed and accuracy vs a GMR-style per-frame baseline, measured in one run.

The baseline is ours, written the way GMR solves (Araujo et al. 2025): for every frame, warm-started
from the previous one, mink differential IK with one FrameTask per mapped body, two stages
(stage 1: orientations + root position; stage 2: positions + orientations), the daqp QP solver
and configuration limits, iterated until the step is small. Both methods track the *same*
TeacherTargets (same human scaling and grounding) at the same calibrated body points
(``point_m`` in the robot files), so keypoint errors compare like for like.

    python benchmarks/teacher.py                       # shipped clips, all robots
    python benchmarks/teacher.py --robots unitree_g1 --baseline-frames 60

Prints robot-frames/s for both, their ratio, keypoint error for both, the whole-registry
throughput with one process per core, and the minutes to label the shared Bandai Namco corpus.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import mink
import mujoco
import numpy as np

from adamorph.motion.load import load_motion
from adamorph.robots.registry import get_robot, load_registry
from adamorph.teacher import TeacherSolver, build_targets
from adamorph.teacher.batch import run_teacher

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIPS = [REPO / "examples/data/bandai_walk_normal.bvh", REPO / "examples/data/bandai_run_normal.bvh",
                 REPO / "examples/data/bandai_wave_right_hand.bvh"]
CORPUS_FRAMES = 408_176  # Bandai Namco dataset-1 + dataset-2 at 30 fps (shared/data README)


def gmr_style_baseline(robot, targets, frames: int, max_iterations: int = 10, dt: float = 0.1):
    """Per-frame two-stage mink IK; returns (seconds, (frames,) keypoint error in metres)."""
    model = robot.model
    configuration = mink.Configuration(model)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(b)) for b in robot.map_body_ids]
    root_name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, robot.tree.root_body)
    stage1 = [mink.FrameTask(n, "body", position_cost=(1.0 if n == root_name else 0.0),
                             orientation_cost=max(w, 0.05), lm_damping=1.0)
              for n, w in zip(names, robot.orientation_weights)]
    stage2 = [mink.FrameTask(n, "body", position_cost=max(w, 0.05), orientation_cost=max(0.2 * o, 0.01),
                             lm_damping=1.0) for n, w, o in zip(names, robot.position_weights, robot.orientation_weights)]
    limits = [mink.ConfigurationLimit(model)]
    points = robot.tracked_points  # the same calibrated body-frame points the teacher tracks
    # A FrameTask drives the body origin: aim it so that the tracked point lands on the target
    # when the body has its target orientation.
    origin_targets = targets.positions - np.einsum("tmij,mj->tmi", targets.rotations, points)
    q = robot.qpos(targets.positions[0, 0], np.array([1.0, 0, 0, 0]), robot.default_dof_pos)
    configuration.update(q)
    errors = np.zeros(frames)
    start = time.perf_counter()
    for t in range(frames):
        for k, name in enumerate(names):
            pose = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(targets.rotations[t, k]),
                                                          origin_targets[t, k])
            stage1[k].set_target(pose)
            stage2[k].set_target(pose)
        for tasks in (stage1, stage2):
            for _ in range(max_iterations):
                velocity = mink.solve_ik(configuration, tasks, dt, solver="daqp", damping=1e-3, limits=limits)
                configuration.integrate_inplace(velocity, dt)
                if np.linalg.norm(velocity) * dt < 1e-3:
                    break
        body = np.array([configuration.data.xpos[b] + configuration.data.xmat[b].reshape(3, 3) @ p
                         for b, p in zip(robot.map_body_ids, points)])
        errors[t] = np.linalg.norm(body - targets.positions[t], axis=1).mean()
    return time.perf_counter() - start, errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clips", nargs="*", type=Path, default=DEFAULT_CLIPS)
    parser.add_argument("--robots", nargs="*", default=None)
    parser.add_argument("--baseline-frames", type=int, default=90, help="frames per clip for the slow baseline")
    args = parser.parse_args()
    names = args.robots or sorted(load_registry())
    clips = [load_motion(c) for c in args.clips]
    print(f"{'robot':24s} {'teacher f/s':>11s} {'baseline f/s':>12s} {'ratio':>7s} {'teacher kp mm':>13s} "
          f"{'baseline kp mm':>14s}")
    ratios, teacher_err, base_err = [], [], []
    for name in names:
        robot = get_robot(name)
        t_frames = t_secs = b_frames = b_secs = 0.0
        t_errs, b_errs = [], []
        for clip in clips:
            targets = build_targets(clip, robot)
            start = time.perf_counter()
            traj = TeacherSolver(robot).solve(targets)
            t_secs += time.perf_counter() - start
            t_frames += clip.num_frames
            count = min(args.baseline_frames, clip.num_frames)
            secs, errs = gmr_style_baseline(robot, targets, count)
            b_secs += secs
            b_frames += count
            b_errs.append(errs)
            t_errs.append(traj.keypoint_error_m[:count])
        t_rate, b_rate = t_frames / t_secs, b_frames / b_secs
        te, be = np.concatenate(t_errs).mean() * 1000, np.concatenate(b_errs).mean() * 1000
        ratios.append(t_rate / b_rate)
        teacher_err.append(te)
        base_err.append(be)
        print(f"{name:24s} {t_rate:11.0f} {b_rate:12.1f} {t_rate / b_rate:7.1f} {te:13.1f} {be:14.1f}")
    print(f"{'median':24s} {'':11s} {'':12s} {np.median(ratios):7.1f} {np.median(teacher_err):13.1f} "
          f"{np.median(base_err):14.1f}")
    # Whole registry, one process per core (what `adamorph ik --robots all` does).
    workers = os.cpu_count() or 1
    total = 0
    start = time.perf_counter()
    for clip in clips:
        run_teacher(clip, names, workers=workers)
        total += clip.num_frames * len(names)
    rate = total / (time.perf_counter() - start)
    print(f"\nall {len(names)} robots, {workers} processes: {rate:.0f} robot-frames/s")
    print(f"labelling the shared corpus ({CORPUS_FRAMES:,} frames x {len(names)} robots): "
          f"{CORPUS_FRAMES * len(names) / rate / 60:.0f} min")


if __name__ == "__main__":
    main()
