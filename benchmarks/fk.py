"""Frames/s of the batched FK (compiled, `robots.kinematics`), torch FK (float32/float64) and a per-frame mujoco mj_kinematics loop.

Usage: python benchmarks/fk.py [--robot unitree_g1] [--frames 2000]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch

from adamorph.robots.registry import get_robot


def _rate(fn, frames: int, repeats: int = 3) -> float:
    fn()  # warm-up
    best = min(_timed(fn) for _ in range(repeats))
    return frames / best


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robot", default="unitree_g1")
    parser.add_argument("--frames", type=int, default=2000)
    args = parser.parse_args()
    robot, frames = get_robot(args.robot), args.frames
    rng = np.random.default_rng(0)
    root_pos = rng.normal(size=(frames, 3))
    root_quat = rng.normal(size=(frames, 4))
    root_quat /= np.linalg.norm(root_quat, axis=1, keepdims=True)
    dof = rng.uniform(-0.5, 0.5, size=(frames, robot.dof))
    qpos = np.array([robot.qpos(root_pos[t], root_quat[t], dof[t]) for t in range(frames)])
    data = mujoco.MjData(robot.model)

    def mujoco_loop() -> None:
        for t in range(frames):
            data.qpos[:] = qpos[t]
            mujoco.mj_kinematics(robot.model, data)

    rates = {"mujoco mj_kinematics loop": _rate(mujoco_loop, frames)}
    rates["batched FK (all bodies)"] = _rate(lambda: robot.fk(root_pos, root_quat, dof, all_bodies=True), frames)
    for dtype in (torch.float64, torch.float32):
        fk = robot.torch_fk(dtype)
        t_args = [torch.tensor(a, dtype=dtype) for a in (root_pos, root_quat, dof)]
        with torch.no_grad():
            rates[f"torch FK {str(dtype)[6:]} (no grad)"] = _rate(lambda: fk(*t_args), frames)
    base = rates["mujoco mj_kinematics loop"]
    print(f"robot {robot.name}: {robot.dof} dof, {robot.tree.nbody} bodies, {frames} frames, torch threads {torch.get_num_threads()}")
    for name, rate in rates.items():
        print(f"{name:32s} {rate:12,.0f} frames/s   x{rate / base:6.2f} vs mujoco loop")


if __name__ == "__main__":
    main()
