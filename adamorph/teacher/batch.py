"""Run the teacher for many robots, in parallel over processes (one robot per task)."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from adamorph.motion.clip import HumanClip
from adamorph.robots.registry import get_robot, load_registry
from adamorph.robots.spec import RobotSpecError
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.teacher.solver import TeacherConfig, TeacherSolver, warm_up
from adamorph.teacher.targets import TeacherTargets, build_targets
from adamorph.worker_pool import WorkerPool


def resolve_robot_names(requested: Iterable[str]) -> list[str]:
    """'all' or names (comma lists allowed) -> registered names, in registry order."""
    known = sorted(load_registry())
    names: list[str] = []
    for item in requested:
        for name in filter(None, (part.strip() for part in item.split(","))):
            if name == "all":
                names.extend(known)
            elif name in known:
                names.append(name)
            else:
                raise RobotSpecError(f"--robots: unknown robot {name!r} (registered: {', '.join(known)})")
    if not names:
        raise RobotSpecError("--robots: no robot names given (use 'all' or names from `adamorph robots`)")
    return list(dict.fromkeys(names))


@dataclass
class TeacherResult:
    trajectory: RobotTrajectory
    targets: TeacherTargets
    seconds: float


def _solve_one(args: tuple[HumanClip, str, TeacherConfig]) -> TeacherResult:
    import time  # noqa: PLC0415

    clip, name, config = args
    robot = get_robot(name)
    start = time.perf_counter()
    targets = build_targets(clip, robot)
    trajectory = TeacherSolver(robot, config).solve(targets)
    return TeacherResult(trajectory, targets, time.perf_counter() - start)


def run_teacher(clip: HumanClip, robot_names: list[str], config: TeacherConfig = TeacherConfig(),
                workers: int | None = None, progress: Callable[[str], None] | None = None) -> dict[str, TeacherResult]:
    """Teacher trajectories for every robot. ``workers`` defaults to the CPU count (fork start).

    Robots are compiled in the parent first, so forked workers inherit the compiled models
    instead of each recompiling them (Apollo's meshes alone take seconds).
    """
    for name in robot_names:
        get_robot(name)
    warm_up(get_robot(robot_names[0]))  # compiled kernels, inherited by the forked workers
    workers = min(workers or os.cpu_count() or 1, len(robot_names))
    tasks = [(clip, name, config) for name in robot_names]
    results: dict[str, TeacherResult] = {}
    if workers <= 1:
        for task in tasks:
            results[task[1]] = _solve_one(task)
            if progress:
                progress(task[1])
        return results
    with WorkerPool(workers) as pool:
        for result in pool.imap_unordered(_solve_one, tasks):
            results[result.trajectory.robot] = result
            if progress:
                progress(result.trajectory.robot)
    return {name: results[name] for name in robot_names}
