"""Robots: registry of robot files, model loading, batched kinematics (NumPy/torch), Jacobians.

Names are imported on first use (PEP 562), so ``import adamorph.robots.trajectory`` or
``adamorph.robots.kinematics_torch`` does not load MuJoCo (the model package relies on that).
"""

from importlib import import_module

_HOME = {
    "FKResult": "kinematics", "forward_kinematics": "kinematics", "forward_kinematics_full": "kinematics",
    "jacobians": "kinematics", "get_robot": "registry", "load_registry": "registry",
    "load_robot_file": "registry", "registry_hash": "registry", "Robot": "robot", "RobotSpec": "spec",
    "RobotSpecError": "spec", "write_starter_robot_file": "add_robot",
}

__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name in _HOME:
        return getattr(import_module(f"adamorph.robots.{_HOME[name]}"), name)
    raise AttributeError(f"module 'adamorph.robots' has no attribute {name!r}")
