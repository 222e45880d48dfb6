"""The optimisation teacher that labels human clips with robot motion (ground truth for the model)."""

from __future__ import annotations

from adamorph.motion.clip import HumanClip
from adamorph.robots.robot import Robot
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.teacher.solver import TeacherConfig, TeacherSolver
from adamorph.teacher.targets import TeacherTargets, build_targets

__all__ = ["TeacherConfig", "TeacherSolver", "TeacherTargets", "build_targets", "retarget_with_teacher"]


def retarget_with_teacher(clip: HumanClip, robot: Robot, config: TeacherConfig = TeacherConfig()) -> RobotTrajectory:
    """Solve the whole clip for one robot (see ``solver`` for the cost and constraints)."""
    return TeacherSolver(robot, config).solve(build_targets(clip, robot))
