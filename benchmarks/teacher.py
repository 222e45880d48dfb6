"""Teacher speed and accuracy vs a GMR-style per-frame baseline, measured in one run.

The baseline is ours, written the way GMR solves (Araujo et al. 2025): for every frame, warm-started
from the previous one, mink differential IK with one FrameTask per mapped body, two stages
(stage 1: orientations + root position; stage 2: positions + orientations), the daqp QP solver
and configuration limits. Two settings are timed: GMR's own defaults (damping, step, velocity
limit and stopping rule from its source), and a tuned variant of ours that converges in fewer
steps and tracks more closely. Both methods track the *same*
TeacherTargets (same human scaling and grounding) at the same calibrated body points
(``point_m`` in the robot files), so keypoint errors compare like for like.

    python benchmarks/teacher.py                       # shipped clips, all robots
    python benchmarks/teacher.py --robots unitree_g1 --baseline-frames 60

Prints robot-frames/s for the teacher and both baselines, the ratios, keypoint errors, the
whole-registry throughput with one process per core, and the minutes to label the shared Bandai
Namco corpus. Every time is the best of three runs; the teacher's follow a warm-up solve (compiled kernels).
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


# GMR's published defaults (YanjieZe/GMR, general_motion_retargeting/motion_retarget.py): daqp,
# solve_ik damping 0.5, integration step dt = the model's timestep, joint velocity limits of
# 3 pi rad/s, and per stage one step plus up to 10 more while the task error norm drops by
# more than 0.001.
GMR_DEFAULTS = {"damping": 0.5, "max_extra_iterations": 10, "min_error_drop": 1e-3, "velocity_limit": 3 * np.pi}


def gmr_style_baseline(robot, targets, frames: int, variant: str = "gmr"):
    """Per-frame two-stage mink IK; returns (seconds, (frames,) keypoint error in metres).

    ``variant="gmr"`` runs GMR's loop with its defaults (above). ``variant="tuned"`` is our
    faster-converging variant: light damping (1e-3), dt = 0.1, no velocity limit, iterate until
    the step is below 1 mm-equivalent (at most 10 steps per stage).
    """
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
    if variant == "gmr":
        limits.append(mink.VelocityLimit(model, {n: GMR_DEFAULTS["velocity_limit"] for n in robot.joint_names}))
        damping, dt = GMR_DEFAULTS["damping"], model.opt.timestep
    else:
        damping, dt = 1e-3, 0.1
    points = robot.tracked_points  # the same calibrated body-frame points the teacher tracks
    # A FrameTask drives the body origin: aim it so that the tracked point lands on the target
    # when the body has its target orientation.
    origin_targets = targets.positions - np.einsum("tmij,mj->tmi", targets.rotations, points)
    q = robot.qpos(targets.positions[0, 0], np.array([1.0, 0, 0, 0]), robot.default_dof_pos)
    configuration.update(q)
    errors = np.zeros(frames)

    def task_error(tasks) -> float:
        return float(np.linalg.norm(np.concatenate([task.compute_error(configuration) for task in tasks])))

    def step(tasks) -> np.ndarray:
        velocity = mink.solve_ik(configuration, tasks, dt, solver="daqp", damping=damping, limits=limits)
        configuration.integrate_inplace(velocity, dt)
        return velocity

    start = time.perf_counter()
    for t in range(frames):
        for k in range(len(names)):
            pose = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(targets.rotations[t, k]),
                                                          origin_targets[t, k])
            stage1[k].set_target(pose)
            stage2[k].set_target(pose)
        for tasks in (stage1, stage2):
            if variant == "gmr":
                current = task_error(tasks)
                step(tasks)
                following = task_error(tasks)
                extra = 0
                while current - following > GMR_DEFAULTS["min_error_drop"] and extra < GMR_DEFAULTS["max_extra_iterations"]:
                    current = following
                    step(tasks)
                    following = task_error(tasks)
                    extra += 1
            else:
                for _ in range(10):
                    if np.linalg.norm(step(tasks)) * dt < 1e-3:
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
    print(f"{'robot':24s} {'teacher':>8s} {'GMR':>7s} {'tuned':>7s} {'x GMR':>6s} {'x tuned':>7s} "
          f"{'kp mm':>6s} {'GMR kp':>7s} {'tuned kp':>8s}   (frames/s; keypoint error mm)")
    rows = []
    for name in names:
        robot = get_robot(name)
        t_frames = t_secs = b_frames = 0.0
        b_secs = {"gmr": 0.0, "tuned": 0.0}
        t_errs, b_errs = [], {"gmr": [], "tuned": []}
        for clip in clips:
            targets = build_targets(clip, robot)
            solver = TeacherSolver(robot)
            solver.solve(targets)  # warm-up: compiled kernels, caches
            # Best of 3 for every method: this machine's other load only ever adds time, and
            # one sample of the baseline against the teacher's best would favour the teacher.
            secs = []
            for _ in range(3):
                start = time.perf_counter()
                traj = solver.solve(targets)
                secs.append(time.perf_counter() - start)
            t_secs += min(secs)
            t_frames += clip.num_frames
            count = min(args.baseline_frames, clip.num_frames)
            for variant in b_secs:
                runs = [gmr_style_baseline(robot, targets, count, variant) for _ in range(3)]
                b_secs[variant] += min(secs_b for secs_b, _ in runs)
                b_errs[variant].append(runs[0][1])  # deterministic: the same errors every run
            b_frames += count
            t_errs.append(traj.keypoint_error_m[:count])
        rate = t_frames / t_secs
        gmr, tuned = b_frames / b_secs["gmr"], b_frames / b_secs["tuned"]
        errs = [np.concatenate(e).mean() * 1000 for e in (t_errs, b_errs["gmr"], b_errs["tuned"])]
        rows.append((rate / gmr, rate / tuned, *errs))
        print(f"{name:24s} {rate:8.0f} {gmr:7.1f} {tuned:7.1f} {rate / gmr:6.1f} {rate / tuned:7.1f} "
              f"{errs[0]:6.1f} {errs[1]:7.1f} {errs[2]:8.1f}")
    med = np.median(np.array(rows), axis=0)
    print(f"{'median':24s} {'':8s} {'':7s} {'':7s} {med[0]:6.1f} {med[1]:7.1f} {med[2]:6.1f} {med[3]:7.1f} {med[4]:8.1f}")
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
