"""Optional self-collision term of the teacher: penetrating body pairs are pushed apart.

MuJoCo's own collision detection runs on the robot's collision geoms for every frame; each
contact between two bodies of the robot adds the residual below. Pairs that interpenetrate in
the model's own default pose are hull artefacts and are ignored, with the same rule as
``metrics.self_collision_frames``.

    r = dist + allowed_depth   (only while r < 0; dist < 0 is penetration)

with the Jacobian n^T (J_b2(x) - J_b1(x)) of the contact point x along the contact normal n. It
costs one ``mj_kinematics`` + ``mj_collision`` per frame and evaluation (tens of microseconds
per frame on mesh models), so it is opt-in (``TeacherConfig.self_collision_weight``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from adamorph import geometry as geo
from adamorph.metrics import SELF_COLLISION_DEPTH_M
from adamorph.robots.robot import Robot


class SelfCollisionTerm:
    def __init__(self, robot: Robot, weight: float, allowed_depth: float = 0.005):
        self.robot = robot
        self.weight = weight
        self.clearance = -allowed_depth  # penetration up to this depth is free (hulls are coarse)
        self.model = robot.model
        self.data = mujoco.MjData(self.model)
        self.jac_a = np.zeros((3, self.model.nv))
        self.jac_b = np.zeros((3, self.model.nv))
        self.ignored = self._pairs(robot.qpos(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0]),
                                              robot.default_dof_pos), depth=-SELF_COLLISION_DEPTH_M)
        tree = robot.tree
        free = int(self.model.body_jntadr[tree.root_body])
        self.root_dof = int(self.model.jnt_dofadr[free])
        self.dof_adr = np.array([int(self.model.jnt_dofadr[j]) for j in self._dof_joint_ids()])

    def _dof_joint_ids(self) -> list[int]:
        model = self.model
        names = self.robot.joint_names
        return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]

    def _contacts(self, qpos: np.ndarray):
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)  # mj_jac reads the com-based dof motions (cdof)
        mujoco.mj_collision(self.model, self.data)
        model = self.model
        for contact in self.data.contact[: self.data.ncon]:
            b1, b2 = int(model.geom_bodyid[contact.geom1]), int(model.geom_bodyid[contact.geom2])
            if b1 != 0 and b2 != 0 and b1 != b2:
                yield contact, b1, b2

    def _pairs(self, qpos: np.ndarray, depth: float) -> set[tuple[int, int]]:
        return {(min(b1, b2), max(b1, b2)) for c, b1, b2 in self._contacts(qpos) if c.dist < depth}

    def evaluate(self, p: np.ndarray, rot: np.ndarray, q: np.ndarray, hess: np.ndarray | None,
                 grad: np.ndarray | None) -> float:
        """Cost of all frames; adds the gradient to grad (T, n) and the Gauss-Newton matrix to
        hess (T, n, n, upper triangles) when given, in the solver's coordinates [dp, dw (world), dq]."""
        quat = geo.matrix_to_quat_wxyz(rot)
        cost = 0.0
        n = 6 + len(self.dof_adr)
        row = np.zeros(n)
        for t in range(len(p)):
            qpos = self.robot.qpos(p[t], quat[t], q[t])
            for contact, b1, b2 in self._contacts(qpos):
                if (min(b1, b2), max(b1, b2)) in self.ignored:
                    continue
                r = contact.dist - self.clearance
                if r >= 0.0:
                    continue
                cost += self.weight * r * r
                if grad is None:
                    continue
                normal = contact.frame[:3]  # from geom1 towards geom2
                mujoco.mj_jac(self.model, self.data, self.jac_a, None, contact.pos, b1)
                mujoco.mj_jac(self.model, self.data, self.jac_b, None, contact.pos, b2)
                d_dist = normal @ (self.jac_b - self.jac_a)  # (nv,) in MuJoCo's velocity coordinates
                root = self.root_dof
                row[0:3] = d_dist[root:root + 3]
                # MuJoCo's free joint turns with a body-frame angular velocity; ours is world-frame.
                row[3:6] = d_dist[root + 3:root + 6] @ rot[t].T
                row[6:] = d_dist[self.dof_adr]
                if hess is not None:
                    hess[t] += self.weight * np.triu(np.outer(row, row))
                grad[t] += self.weight * r * row
        return cost
