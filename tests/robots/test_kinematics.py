"""NumPy and torch FK and the analytic Jacobians agree with MuJoCo on random configurations."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from adamorph.robots.kinematics import forward_kinematics_full, jacobians


def _random_config(robot, frames: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    root_pos = rng.normal(size=(frames, 3))
    root_quat = rng.normal(size=(frames, 4))
    root_quat /= np.linalg.norm(root_quat, axis=1, keepdims=True)
    lo, hi = np.clip(robot.joint_ranges, -np.pi, np.pi).T
    dof = rng.uniform(lo, hi, size=(frames, robot.dof))
    return root_pos, root_quat, dof


def _mujoco_fk(robot, root_pos, root_quat, dof):
    data = mujoco.MjData(robot.model)
    pos, rot = [], []
    for t in range(len(root_pos)):
        data.qpos[:] = robot.qpos(root_pos[t], root_quat[t], dof[t])
        mujoco.mj_kinematics(robot.model, data)
        pos.append(data.xpos.copy())
        rot.append(data.xmat.reshape(-1, 3, 3).copy())
    return np.array(pos), np.array(rot)


def test_numpy_fk_matches_mujoco(robot):
    cfg = _random_config(robot, 8)
    pos, rot = robot.fk(*cfg, all_bodies=True)
    ref_pos, ref_rot = _mujoco_fk(robot, *cfg)
    np.testing.assert_allclose(pos, ref_pos, atol=1e-6)
    np.testing.assert_allclose(rot, ref_rot, atol=1e-6)


def test_torch_fk_matches_mujoco_batched(robot):
    cfg = _random_config(robot, 6, seed=1)
    ref_pos, ref_rot = _mujoco_fk(robot, *cfg)
    fk64 = robot.torch_fk(torch.float64)
    # (B=2, T=3) leading batch.
    args = [torch.tensor(a).reshape(2, 3, -1) for a in cfg]
    pos, rot = fk64(*args)
    np.testing.assert_allclose(pos.reshape(6, -1, 3).numpy(), ref_pos, atol=1e-6)
    np.testing.assert_allclose(rot.reshape(6, -1, 3, 3).numpy(), ref_rot, atol=1e-6)
    fk32 = robot.torch_fk(torch.float32)
    pos32, _ = fk32(*[a.float() for a in args], body_ids=list(robot.map_body_ids))
    np.testing.assert_allclose(pos32.reshape(6, -1, 3).numpy(), ref_pos[:, robot.map_body_ids], atol=2e-5)


def test_torch_fk_gradient_matches_numpy_jacobian():
    from adamorph.robots.registry import get_robot

    robot = get_robot("unitree_g1")
    root_pos, root_quat, dof = _random_config(robot, 1, seed=2)
    q = torch.tensor(dof, requires_grad=True)
    pos, _ = robot.torch_fk()(torch.tensor(root_pos), torch.tensor(root_quat), q, body_ids=list(robot.map_body_ids))
    pos[0, -1, 0].backward()
    jp, _ = robot.mapped_jacobians(robot.fk_full(root_pos, root_quat, dof))
    np.testing.assert_allclose(q.grad.numpy()[0], jp[0, -1, 0, 6:], atol=1e-9)


def test_jacobians_match_mj_jacbody(robot):
    cfg = _random_config(robot, 3, seed=3)
    fk = forward_kinematics_full(robot.tree, *cfg)
    jp, jr = jacobians(robot.tree, fk, robot.map_body_ids)
    model, data = robot.model, mujoco.MjData(robot.model)
    free = int(model.body_jntadr[robot.tree.root_body])
    vadr = int(model.jnt_dofadr[free])
    dof_cols = model.jnt_dofadr[[model.joint(n).id for n in robot.joint_names]]
    for t in range(3):
        data.qpos[:] = robot.qpos(cfg[0][t], cfg[1][t], cfg[2][t])
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        root_rot = data.xmat[robot.tree.root_body].reshape(3, 3)
        for i, body in enumerate(robot.map_body_ids):
            ref_p, ref_r = np.zeros((3, model.nv)), np.zeros((3, model.nv))
            mujoco.mj_jacBody(model, data, ref_p, ref_r, int(body))
            np.testing.assert_allclose(jp[t, i, :, 6:], ref_p[:, dof_cols], atol=1e-8)
            np.testing.assert_allclose(jr[t, i, :, 6:], ref_r[:, dof_cols], atol=1e-8)
            np.testing.assert_allclose(jp[t, i, :, :3], ref_p[:, vadr : vadr + 3], atol=1e-8)
            # MuJoCo's free-joint angular velocity is in the root frame; ours is world.
            np.testing.assert_allclose(jp[t, i, :, 3:6] @ root_rot, ref_p[:, vadr + 3 : vadr + 6], atol=1e-8)


@pytest.mark.parametrize("eps", [1e-6])
def test_jacobian_finite_differences(eps):
    from adamorph.robots.registry import get_robot

    robot = get_robot("fourier_gr1t2")
    root_pos, root_quat, dof = _random_config(robot, 2, seed=4)
    jp, _ = robot.mapped_jacobians(robot.fk_full(root_pos, root_quat, dof))
    for k in range(robot.dof):
        step = np.zeros(robot.dof)
        step[k] = eps
        plus, _ = robot.fk(root_pos, root_quat, dof + step)
        minus, _ = robot.fk(root_pos, root_quat, dof - step)
        np.testing.assert_allclose((plus - minus) / (2 * eps), jp[..., 6 + k], atol=1e-6)
