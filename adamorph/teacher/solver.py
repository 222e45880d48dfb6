r"""The teacher: one Levenberg-Marquardt solve over every frame of a clip at once.

Unknowns per frame t: root position p_t, root orientation R_t (updated as R <- exp(dw) R with a
world-frame dw) and joint positions q_t; n = 6 + N per frame, T n in all. The cost is a sum of
squared residual blocks (``costs.py``), each weighted:

    tracking      w_p |x_b(t) - x*_b(t)|^2 + w_o |log(R_b(t) R*_b(t)^T)|^2   for mapped bodies b
    ground        w_g min(0, z_c(t))^2                         toe/heel points c, every frame
    contact       w_z z_c(t)^2 + w_s |xy_c(t) - xy_c(t-1)|^2   while the human's foot is planted
    smoothness    w_v |s_t - s_{t-1}|^2 + w_a |s_{t+1} - 2 s_t + s_{t-1}|^2   s = (p, R, q)
    posture       w_r |q_t - q_default|^2

Joint limits are hard bounds: every step is projected into [q_min, q_max]. Smoothness and foot
sliding couple neighbouring frames, so the Gauss-Newton matrix is block-banded with half-band
2n; it is assembled straight into LAPACK banded storage and solved by banded Cholesky
(``scipy.linalg.solveh_banded``) in O(T n^3) instead of a dense O((T n)^3) solve. Frames are
never solved one by one, so there is no warm start to derail (GMR's large-initial-yaw failure):
the initial guess of every frame is the human pelvis pose itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, solveh_banded
from threadpoolctl import threadpool_limits

from adamorph import geometry as geo
from adamorph.robots.kinematics import jacobians
from adamorph.robots.robot import Robot
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.teacher.targets import TeacherTargets


@dataclass(frozen=True)
class TeacherConfig:
    position_weight: float = 1.0  # times each body's weight in the robot file
    root_position_gain: float = 5.0  # extra weight on the root body (pelvis): keeps the rhythm of the trajectory
    orientation_weight: float = 0.02
    ground_weight: float = 100.0
    contact_height_weight: float = 5.0
    contact_slide_weight: float = 200.0  # 1 mm/frame of planted-foot slip costs like 1.4 cm of tracking error
    velocity_weight: float = 1e-3
    acceleration_weight: float = 0.2  # joint positions (rad / frame^2)
    root_acceleration_weight: float = 50.0  # root position (m / frame^2); keeps contact switches smooth
    root_rotation_acceleration_weight: float = 5.0
    posture_weight: float = 1e-4
    iterations: int = 6
    tolerance: float = 2e-3  # stop when the cost drops by less than this fraction
    initial_damping: float = 1e-3


class _Banded:
    """Upper banded storage of the (T n x T n) normal matrix, half-band u = 2 n.

    LAPACK keeps A[i, j] (i <= j) at ab[u + i - j, j]. A dense n x n block that couples frame
    t - k (rows) with frame t (columns) therefore lands on a *skewed* slice of ab; a strided view
    exposes that slice as an ordinary (T, n, n) array, so whole blocks are added with one numpy
    operation instead of index arrays (measured 10x faster than fancy indexing here). Scratch
    rows below the band catch the lower triangle of the diagonal blocks and are never solved.
    """

    def __init__(self, frames: int, n: int):
        self.frames, self.n, self.u = frames, n, 2 * n
        self.storage = np.zeros((3 * n, frames * n))  # rows > u: scratch for the lower triangles
        self.ab = self.storage[: self.u + 1]

    def _skewed(self, first_row: int) -> np.ndarray:
        """View V[t, i, j] = storage[first_row + i - j, t n + j]."""
        row_stride, col_stride = self.storage.strides
        base = self.storage[first_row:]
        return np.lib.stride_tricks.as_strided(
            base, shape=(self.frames, self.n, self.n),
            strides=(self.n * col_stride, row_stride, col_stride - row_stride), writeable=True)

    def add_diagonal_blocks(self, blocks: np.ndarray) -> None:  # (T, n, n), symmetric
        self._skewed(self.u)[:] += blocks

    def add_next_blocks(self, pairs: np.ndarray, blocks: np.ndarray) -> None:
        """blocks[k] couples rows of frame pairs[k] with columns of frame pairs[k] + 1."""
        self._skewed(self.u - self.n)[pairs + 1] += blocks

    def add_band(self, offset_frames: int, values: np.ndarray) -> None:
        """Per-component diagonal of the block offset_frames apart; values (T - offset, n)."""
        row = self.u - offset_frames * self.n
        self.ab[row, offset_frames * self.n:] += values.ravel()


def _smoothness(n_frames: int, weights: np.ndarray, diffs: tuple[np.ndarray, np.ndarray],
                system: _Banded, grad: np.ndarray) -> float:
    """Velocity/acceleration terms on the stacked state difference ``diffs`` (first, second)."""
    w_v, w_a = weights
    first, second = diffs  # (T-1, n), (T-2, n)
    cost = float((w_v * first**2).sum() + (w_a * second**2).sum())
    diag = np.zeros((n_frames, len(w_v)))
    diag[1:] += w_v
    diag[:-1] += w_v
    near = np.broadcast_to(-w_v, (n_frames - 1, len(w_v))).copy()
    if n_frames >= 3:
        diag[:-2] += w_a
        diag[1:-1] += 4 * w_a
        diag[2:] += w_a
        near[:-1] += -2 * w_a
        near[1:] += -2 * w_a
        system.add_band(2, np.broadcast_to(w_a, (n_frames - 2, len(w_a))))
        grad[:-2] += w_a * second
        grad[1:-1] += -2 * w_a * second
        grad[2:] += w_a * second
    system.add_band(0, diag)
    system.add_band(1, near)
    grad[1:] += w_v * first
    grad[:-1] -= w_v * first
    return cost


class TeacherSolver:
    def __init__(self, robot: Robot, config: TeacherConfig = TeacherConfig(),
                 tracked_points: np.ndarray | None = None):
        self.robot = robot
        self.config = config
        tree = robot.tree
        self.n = 6 + tree.ndof
        lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
        self.lower, self.upper = lo, hi
        self.w_pos = config.position_weight * robot.position_weights
        self.w_pos[robot.map_body_ids == tree.root_body] *= config.root_position_gain
        self.w_rot = config.orientation_weight * robot.orientation_weights
        self.foot_ids = np.repeat(robot.foot_body_ids, 2)  # left toe, left heel, right toe, right heel
        self.foot_points = robot.foot_points.reshape(4, 3)
        self.jacobian_ids = np.concatenate([robot.map_body_ids, self.foot_ids])
        # Body-frame points that track the SMPL joints (robot file, or a calibration in progress).
        self.tracked_points = robot.tracked_points if tracked_points is None else np.asarray(tracked_points)
        self.jacobian_points = np.concatenate([self.tracked_points, self.foot_points])
        n = self.n
        accel = np.full(n, config.acceleration_weight)
        accel[0:3], accel[3:6] = config.root_acceleration_weight, config.root_rotation_acceleration_weight
        self.w_smooth = (np.full(n, config.velocity_weight), accel)
        self.posture = np.clip(robot.default_dof_pos, lo, hi)

    # ---- state helpers -------------------------------------------------------------------
    def _initial_state(self, targets: TeacherTargets) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        root_map = [i for i, b in enumerate(self.robot.map_body_ids) if b == self.robot.tree.root_body]
        m = root_map[0] if root_map else 0
        position = targets.positions[:, m].copy()
        rotation = targets.rotations[:, m].copy()
        dof = np.broadcast_to(self.posture, (len(position), self.robot.dof)).copy()
        return position, rotation, dof

    def _state_differences(self, p, rot, q) -> tuple[np.ndarray, np.ndarray]:
        rel = geo.so3_log(rot[1:] @ np.swapaxes(rot[:-1], -1, -2))  # world-frame angular steps
        first = np.concatenate([np.diff(p, axis=0), rel, np.diff(q, axis=0)], axis=1)
        return first, np.diff(first, axis=0)

    def _evaluate(self, targets: TeacherTargets, p, rot, q, build: bool):
        """Cost, and (if build) the banded normal matrix and gradient."""
        cfg, robot = self.config, self.robot
        frames, n = len(p), self.n
        fk = robot.fk_full(p, geo.matrix_to_quat_wxyz(rot), q)
        body_rot = fk.body_rot[:, robot.map_body_ids]
        body_pos = fk.body_pos[:, robot.map_body_ids] + np.einsum("tmij,mj->tmi", body_rot, self.tracked_points)
        e_pos = body_pos - targets.positions  # (T, M, 3)
        e_rot = geo.so3_log(body_rot @ np.swapaxes(targets.rotations, -1, -2))
        foot = fk.body_pos[:, self.foot_ids] + np.einsum("tkij,kj->tki", fk.body_rot[:, self.foot_ids], self.foot_points)
        z = foot[..., 2]  # (T, 4)
        below = z < 0.0
        planted = np.repeat(targets.contacts, 2, axis=1)  # (T, 4)
        sliding = planted[1:] & planted[:-1]
        slide = (foot[1:, :, :2] - foot[:-1, :, :2]) * sliding[..., None]
        posture = q - self.posture
        first, second = self._state_differences(p, rot, q)
        cost = (float((self.w_pos[None, :, None] * e_pos**2).sum())
                + float((self.w_rot[None, :, None] * e_rot**2).sum())
                + cfg.ground_weight * float(((z * below) ** 2).sum())
                + cfg.contact_height_weight * float(((z * planted) ** 2).sum())
                + cfg.contact_slide_weight * float((slide**2).sum())
                + cfg.posture_weight * float((posture**2).sum())
                + float((self.w_smooth[0] * first**2).sum() + (self.w_smooth[1] * second**2).sum()))
        if not build:
            return cost, None, None
        # One Jacobian call for the mapped bodies (origins) and the four foot contact points.
        jp_all, jr_all = jacobians(robot.tree, fk, self.jacobian_ids, self.jacobian_points)
        num_mapped = len(robot.map_body_ids)
        jp, jr, jf = jp_all[:, :num_mapped], jr_all[:, :num_mapped], jp_all[:, num_mapped:]
        # Per-frame residual rows stacked into one (T, R, n) Jacobian so J^T W J is one batched
        # matmul (BLAS) rather than several einsums (measured 6x faster here).
        jz = jf[:, :, 2, :]  # (T, 4, n)
        jac = np.concatenate([jp.reshape(frames, -1, n), jr.reshape(frames, -1, n), jz], axis=1)
        res = np.concatenate([e_pos.reshape(frames, -1), e_rot.reshape(frames, -1), z], axis=1)
        weight = np.concatenate([
            np.broadcast_to(np.repeat(self.w_pos, 3), (frames, 3 * len(self.w_pos))),
            np.broadcast_to(np.repeat(self.w_rot, 3), (frames, 3 * len(self.w_rot))),
            cfg.ground_weight * below + cfg.contact_height_weight * planted], axis=1)
        weighted = np.swapaxes(jac * weight[..., None], 1, 2)  # (T, n, R)
        hess = weighted @ jac
        grad = (weighted @ res[..., None])[..., 0]
        dof = slice(6, n)
        hess[:, dof, dof] += cfg.posture_weight * np.eye(n - 6)
        grad[:, dof] += cfg.posture_weight * posture
        system = _Banded(frames, n)
        # Sliding: residual xy_c(t) - xy_c(t-1) with Jacobians A = J(t), B = -J(t-1); only the
        # frame pairs where a foot is planted contribute, so only those are assembled.
        pairs = np.flatnonzero(sliding.any(axis=1))  # pair k couples frames k and k+1
        if len(pairs):
            ws = np.repeat(cfg.contact_slide_weight * sliding[pairs], 2, axis=1)  # (P, 8)
            a = jf[pairs + 1, :, :2, :].reshape(len(pairs), 8, n)
            b = jf[pairs, :, :2, :].reshape(len(pairs), 8, n)
            r = slide[pairs].reshape(len(pairs), 8)
            wa = np.swapaxes(a * ws[..., None], 1, 2)
            wb = np.swapaxes(b * ws[..., None], 1, 2)
            hess[pairs + 1] += wa @ a
            hess[pairs] += wb @ b
            grad[pairs + 1] += (wa @ r[..., None])[..., 0]
            grad[pairs] -= (wb @ r[..., None])[..., 0]
            system.add_next_blocks(pairs, -(wb @ a))
        system.add_diagonal_blocks(hess)
        _smoothness(frames, self.w_smooth, (first, second), system, grad)
        return cost, system, grad

    def tracked_positions(self, p: np.ndarray, rot: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(T, M, 3) world positions of the tracked points of the mapped bodies."""
        body_pos, body_rot = self.robot.fk(p, geo.matrix_to_quat_wxyz(rot), q)
        return body_pos + np.einsum("tmij,mj->tmi", body_rot, self.tracked_points)

    def _step(self, p, rot, q, delta):
        p_new = p + delta[:, 0:3]
        rot_new = geo.so3_exp(delta[:, 3:6]) @ rot
        q_new = np.clip(q + delta[:, 6:], self.lower, self.upper)
        return p_new, rot_new, q_new

    def solve(self, targets: TeacherTargets) -> RobotTrajectory:
        # One BLAS thread: these per-frame matrices are small, and OpenBLAS threads only spin
        # (measured 0.60 s CPU with 1 thread vs 1.15 s with 2, same wall time); the parallelism
        # is across robots, one process each (teacher.batch).
        with threadpool_limits(1):
            return self._solve(targets)

    def _solve(self, targets: TeacherTargets) -> RobotTrajectory:
        cfg = self.config
        p, rot, q = self._initial_state(targets)
        q = np.clip(q, self.lower, self.upper)
        damping = cfg.initial_damping
        cost, system, grad = self._evaluate(targets, p, rot, q, build=True)
        for _ in range(cfg.iterations):
            diag = system.ab[system.u].copy()
            accepted = False
            for _attempt in range(6):
                system.ab[system.u] = diag * (1.0 + damping) + 1e-9
                try:
                    delta = solveh_banded(system.ab, -grad.ravel(), check_finite=False).reshape(len(p), self.n)
                except LinAlgError:
                    damping *= 10.0
                    continue
                candidate = self._step(p, rot, q, delta)
                # Build the next system right away: a step is almost always accepted, so this
                # saves a separate cost-only pass per iteration.
                new_cost, new_system, new_grad = self._evaluate(targets, *candidate, build=True)
                if new_cost < cost:
                    accepted = True
                    break
                damping *= 10.0
            if not accepted:
                break
            improvement = (cost - new_cost) / max(cost, 1e-12)
            (p, rot, q), cost, system, grad = candidate, new_cost, new_system, new_grad
            damping = max(damping / 3.0, 1e-7)
            if improvement < cfg.tolerance:
                break
        error = np.linalg.norm(self.tracked_positions(p, rot, q) - targets.positions, axis=-1).mean(axis=1)
        return RobotTrajectory(
            robot=self.robot.name, fps=targets.fps, root_pos=p, root_quat_wxyz=geo.matrix_to_quat_wxyz(rot),
            dof_pos=q, joint_names=self.robot.joint_names, joint_range=self.robot.joint_ranges.copy(),
            keypoint_error_m=error, source="teacher",
        )
