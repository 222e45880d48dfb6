"""Robots: registry of robot files, model loading, batched kinematics (NumPy/torch), Jacobians."""

from adamorph.robots.kinematics import FKResult, forward_kinematics, forward_kinematics_full, jacobians
from adamorph.robots.registry import get_robot, load_registry, load_robot_file, registry_hash
from adamorph.robots.robot import Robot
from adamorph.robots.spec import RobotSpec, RobotSpecError
from adamorph.robots.starter import write_starter_robot_file

__all__ = [
    "FKResult", "Robot", "RobotSpec", "RobotSpecError", "forward_kinematics", "forward_kinematics_full",
    "get_robot", "jacobians", "load_registry", "load_robot_file", "registry_hash", "write_starter_robot_file",
]  # fmt: skip
