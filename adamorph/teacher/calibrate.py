"""Measure where on each robot link its SMPL joint sits (the ``point_m`` of the robot file).

Link origins are rarely at the anatomical joint: a torso link's origin sits at the waist joint
while SMPL's ``spine3`` is in the chest; some hip links start inside the pelvis. Tracking the
origins makes the teacher trade every other body against that constant gap. The calibration
solves real clips, takes the mean body-frame residual of every mapped body,
``d_b = mean_t R_b(t)^T (x*_b(t) - x_b(t))``, moves the tracked point by it, and repeats: a
fixed-point iteration of a least-squares fit of one constant point per body (clamped to 30 cm so
a bad map cannot drift). Knee points move only along the knee axis (``ON_AXIS_JOINTS``): off
it, a point circles the knee as it flexes and the hip has to swing further than the human's
(see ``targets``). The targets are rebuilt every round, since their thigh and shank lengths
come from the points. Writes the result into the robot file.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from adamorph.motion.clip import HumanClip
from adamorph.robots.measure import onto_hinge_axis
from adamorph.robots.robot import Robot
from adamorph.teacher.solver import TeacherConfig, TeacherSolver
from adamorph.teacher.targets import build_targets

MAX_POINT_M = 0.30
ON_AXIS_JOINTS = ("left_knee", "right_knee")


def onto_knee_axes(robot: Robot, points: np.ndarray) -> np.ndarray:
    """``points`` with those of ``ON_AXIS_JOINTS`` moved onto their body's hinge axis."""
    points = np.array(points, dtype=np.float64)
    for m, (joint, body) in enumerate(zip(robot.mapped_smpl_joints, robot.map_body_ids)):
        if joint in ON_AXIS_JOINTS:
            points[m] = onto_hinge_axis(robot.model, int(body), points[m])
    return points


def calibrate_points(robot: Robot, clips: list[HumanClip], rounds: int = 3,
                     config: TeacherConfig = TeacherConfig(),
                     initial_points: np.ndarray | None = None) -> tuple[np.ndarray, list[float]]:
    """(M, 3) calibrated body-frame points and the mean keypoint error (m) before each round.

    Starts from the robot file's points (or ``initial_points``), so re-running refines them.
    """
    points = onto_knee_axes(robot, robot.tracked_points if initial_points is None else initial_points)
    history = []
    for _ in range(rounds + 1):
        residuals, errors = [], []
        for clip in clips:
            target = build_targets(clip, robot, tracked_points=points)
            solver = TeacherSolver(robot, config, tracked_points=points)
            traj = solver.solve(target)
            errors.append(traj.keypoint_error_m.mean())
            pos, rot = robot.fk(traj.root_pos, traj.root_quat_wxyz, traj.dof_pos)
            tracked = pos + np.einsum("tmij,mj->tmi", rot, points)
            residuals.append(np.einsum("tmji,tmj->tmi", rot, target.positions - tracked).reshape(-1, len(points), 3))
        history.append(float(np.mean(errors)))
        if len(history) == rounds + 1:
            break
        step = np.concatenate(residuals).mean(axis=0)
        points = points + step
        norms = np.linalg.norm(points, axis=1, keepdims=True)
        points = np.where(norms > MAX_POINT_M, points * MAX_POINT_M / np.maximum(norms, 1e-12), points)
        points = onto_knee_axes(robot, points)
    return points, history


def write_points(robot_file: Path, joints: tuple[str, ...], points: np.ndarray) -> None:
    """Set ``point_m`` in every ``[map.<joint>]`` table of a robot file, keeping the rest as written."""
    text = Path(robot_file).read_text()
    for joint, point in zip(joints, points):
        line = f"point_m = [{point[0]:.4f}, {point[1]:.4f}, {point[2]:.4f}]"
        header = re.search(rf"^\[map\.{re.escape(joint)}\]\s*$", text, flags=re.M)
        if header is None:
            raise ValueError(f"{robot_file}: no [map.{joint}] table")
        end = re.search(r"^\[", text[header.end():], flags=re.M)
        section_end = header.end() + (end.start() if end else len(text) - header.end())
        section = text[header.end():section_end]
        if re.search(r"^point_m\s*=.*$", section, flags=re.M):
            section = re.sub(r"^point_m\s*=.*$", line, section, flags=re.M)
        else:
            section = section.rstrip("\n") + "\n" + line + "\n" + ("\n" if end else "")
        text = text[:header.end()] + section + text[section_end:]
    Path(robot_file).write_text(text)
