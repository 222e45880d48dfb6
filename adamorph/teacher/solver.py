r"""The teacher: one Levenberg-Marquardt solve over every frame of a clip at once.

Unknowns per frame t: root position p_t, root orientation R_t (updated as R <- exp(dw) R with a
world-frame dw) and joint positions q_t; n = 6 + N per frame, T n in all. The cost is a sum of
squared residual blocks, each weighted; each term is computed where the last column says
(modules of ``adamorph.teacher.kernel``):

    tracking       w_p |x_b(t) - x*_b(t)|^2 + w_o |log(R_b(t) R*_b(t)^T)|^2      frame_terms.add_tracking
                   for mapped bodies b
    ground         w_g min(0, z_c(t))^2, toe/heel points c, every frame          frame_terms.add_foot_heights
    contact height w_z z_c(t)^2 while the human's toe / heel is planted          frame_terms.add_foot_heights
    contact slide  w_s |xy_c(t) - xy_c(t-1)|^2 while planted in both frames      sliding.add_sliding
    smoothness     w_v |s_t - s_{t-1}|^2 + w_a |s_{t+1} - 2 s_t + s_{t-1}|^2     smoothness.smoothness
                   s = (p, R, q)
    root speed     w_rv |(p_t - p_{t-1}) - (x*_t - x*_{t-1})|^2                  smoothness.state_differences
                   x* = the pelvis target
    posture        w_r |q_t - q_default|^2                                       frame_terms.add_posture
    self-contact   w_c min(0, d + 5 mm)^2 per MuJoCo contact (opt-in)            collisions.SelfCollisionTerm

The root-speed term keeps the human's speed profile on near-still takes, where the arms
otherwise pulled the root around (the paper's root-speed PCC); it has the velocity term's
sparsity, so it only adds to that band's weights. Joint limits are hard bounds: every step is
projected into [q_min, q_max]. Smoothness and foot sliding couple neighbouring frames, so the
Gauss-Newton matrix is block-pentadiagonal (frame blocks; the blocks two frames apart are
diagonal); it is written straight into frame-block storage and factorised by block elimination
(``kernel.blocks``) in O(T n^3) instead of a dense O((T n)^3) solve.

The schedule (``TeacherSolver._solve``) has three phases. The start (``_start``): a few
frame-by-frame steps (a dense n x n solve per frame, cheap), then frames that jumped to another
IK branch than their neighbours are re-solved from the neighbours' joints (``_reseed_jumps``),
and the orientation targets are re-centred on the result (``_recentred``): each body's mean
offset between its target and where the positions put it is removed, and the upper body's
orientation weights are doubled. The first guess of every frame is the human pelvis pose itself,
not the previous frame's answer, so there is no warm start to derail (GMR's large-initial-yaw
failure). The coupled solve (``_coupled_solve``): Levenberg-Marquardt on the whole clip, whose
late steps reuse a factorisation (chord steps). The lift (``_lifted``): the root raised where a
foot point is still below the ground.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import ThreadpoolController

from adamorph import geometry as geo
from adamorph.robots.robot import Robot
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.teacher import kernel
from adamorph.teacher.collisions import SelfCollisionTerm
from adamorph.teacher.kernel import COST, GRADIENT, HESSIAN
from adamorph.teacher.targets import SEGMENT_OF_JOINT, TeacherTargets, level_planted_feet


# Re-seeding the per-frame start across IK branch jumps (``TeacherSolver._reseed_jumps``); the
# measurements behind these values are in docs/teacher.md.
RESEED_JUMP_RADPS = 12.0  # a joint step faster than this (rad/s) ...
RESEED_SPIKE = 2.0  # ... and this many times its steps before and after is a jump, not a fast motion
RESEED_SLACK = 0.05  # how much more a frame's own cost may get on its neighbour's branch (more: feet sink)
RESEED_SWEEPS = 2  # forward + backward pass pairs
RESEED_SPAN = 60  # frames one front walks at most: long enough for a forearm twist jump to be walked out
RESEED_STEPS = 2  # LM steps per re-solved frame
SELF_COLLISION_WEIGHT = 100.0  # `adamorph ik --avoid-self-collision`: per m^2 of penetration


@dataclass(frozen=True)
class TeacherConfig:
    """The teacher's weights and schedule. Weights multiply squared residuals in the units given;
    the measurements that chose them are in docs/teacher.md."""

    position_weight: float = 1.0  # tracking, per m^2, times each body's weight in the robot file
    root_position_gain: float = 5.0  # times position_weight on the root body: keeps the trajectory's rhythm
    orientation_weight: float = 0.02  # tracking, per rad^2, times each body's weight in the robot file
    recentre_orientations: bool = True  # re-centre orientation targets on the start (``_recentred``)
    upper_body_orientation_gain: float = 2.0  # times orientation_weight on pelvis, trunk, arms once re-centred
    recentred_steps: int = 1  # frame-by-frame steps on the re-centred targets, before the coupled solve
    ground_weight: float = 100.0  # ground, per m^2 of a toe/heel point below z = 0
    ground_model_margin: float = 0.005  # metres above the ground where the LM model already holds points
    contact_height_weight: float = 5.0  # contact height, per m^2 of a planted point above the ground
    contact_slide_weight: float = 200.0  # contact slide, per m^2 of planted-point slip per frame
    velocity_weight: float = 0.01  # smoothness, per (rad/frame)^2 of joint steps: damps untracked drift
    acceleration_weight: float = 0.04  # smoothness, per (rad/frame^2)^2: lower follows rhythm, higher smoother
    root_acceleration_weight: float = 50.0  # smoothness, per (m/frame^2)^2 of the root: smooth contact switch
    root_rotation_acceleration_weight: float = 5.0  # smoothness, per (rad/frame^2)^2 of the root orientation
    root_velocity_weight: float = 60.0  # root speed, per (m/frame)^2 of root steps off the pelvis target's
    posture_weight: float = 1e-4  # posture, per rad^2 from the default joint positions
    self_collision_weight: float = 0.0  # self-contact, per m^2 of penetration; > 0 turns it on (slower)
    joint_step_damping: float = 1e-3  # per rad^2 on every joint's Gauss-Newton diagonal (straight knees)
    per_frame_steps: int = 3  # frame-by-frame LM steps of the start (a cheap first guess)
    reseed_jumps: bool = True  # re-solve frames that jumped to another IK branch than their neighbours
    max_steps: int = 20  # coupled steps tried, rejected ones included (twice as many while a foot is sunk)
    max_factorisations: int = 8  # block factorisations of the coupled matrix (the expensive part of a step)
    max_sunk_factorisations: int = 12  # ... while a toe/heel point is deeper than max_penetration
    fresh_steps: int = 5  # the first coupled steps each get a fresh factorisation ...
    factor_reuse: int = 6  # ... later ones reuse one factor for up to this many extra steps (chord steps)
    max_penetration: float = 0.004  # metres: no stop at the tolerance while a toe/heel point is deeper
    lift_out_of_ground: bool = True  # after the solve, raise the root where a foot point is below ground
    tolerance: float = 5e-3  # stop when a step lowers the cost by less than this fraction
    initial_damping: float = 1e-3  # Levenberg-Marquardt damping, relative to the matrix diagonal
    tolerance_floor_per_frame: float = 0.02  # the tolerance is relative to max(cost, this x frames)

    def with_smoothing(self, factor: float) -> "TeacherConfig":
        """The joints' velocity and acceleration weights scaled by ``factor`` (the root's are
        kept: they hold the root's speed profile and contact switches). Below 1 the labels follow
        the capture's frame-scale detail more closely, at more jerk (figures: docs/teacher.md)."""
        if not factor > 0:
            raise ValueError(f"smoothing factor must be > 0, got {factor}")
        return dataclasses.replace(self, velocity_weight=self.velocity_weight * factor,
                                   acceleration_weight=self.acceleration_weight * factor)


LIFT_BLEND_S = 0.1  # how far (s) a lift fades out on either side of the frames that need it


def lift_out_of_ground(lowest: np.ndarray, fps: float) -> np.ndarray:
    """(T,) root heights to add so that no frame's lowest foot point (``lowest``, (T,) metres
    above the ground) stays below 0: each sunk frame's depth, spread to its neighbours by a
    Gaussian bump (sigma LIFT_BLEND_S / 2), and the maximum over those bumps taken, so that
    every frame gets at least its own depth and the lift has no steps."""
    depth = np.maximum(-np.asarray(lowest, dtype=float), 0.0)
    lift = depth.copy()
    if not depth.any():
        return lift
    sigma = max(LIFT_BLEND_S / 2.0 * fps, 1e-6)
    # A dilation with multiplicative weights (scipy's grey_dilation adds its structure instead).
    for shift in range(1, int(np.ceil(4.0 * sigma)) + 1):  # beyond 4 sigma a bump is < 0.04 %
        weight = np.exp(-0.5 * (shift / sigma) ** 2)
        np.maximum(lift[shift:], weight * depth[:-shift], out=lift[shift:])
        np.maximum(lift[:-shift], weight * depth[shift:], out=lift[:-shift])
    return lift


@functools.cache
def _thread_pools() -> ThreadpoolController:
    # Built once: finding the loaded BLAS libraries takes about a millisecond per call.
    return ThreadpoolController()


def warm_up(robot: Robot) -> None:
    """Compile (or load from numba's cache) every kernel the solver uses, on a 4-frame problem.

    Call before forking workers so each does not compile on its own."""
    frames = 4
    pos, rot = robot.fk(np.tile([0.0, 0.0, 1.0], (frames, 1)), np.tile([1.0, 0, 0, 0], (frames, 1)),
                        np.tile(robot.default_dof_pos, (frames, 1)))
    contacts = np.zeros((frames, 2), dtype=bool)
    contacts[1:3] = True
    targets = TeacherTargets(positions=pos, rotations=rot, contacts=contacts, human_positions=np.zeros((frames, 22, 3)),
                             segment_scale={}, fps=30.0)
    TeacherSolver(robot).solve(targets)


# The coupled matrix in single precision: twice the SIMD width and half the memory traffic of the
# factorisation; costs, gradients and accepted states stay double, so its rounding only changes
# which descent direction is tried (measured: docs/teacher.md).
BLOCK_DTYPE = np.float32


class _BlockSystem:
    """The (T m x T m) normal matrix as frame blocks (``kernel.fill_blocks``): diag (T, m, m),
    near (T-1, m, m) = A[t, t+1], far (T-2, m) = diag of A[t, t+2]. ``kernel.factor_blocks``
    factorises it in place, and ``kernel.solve_blocks`` solves with the factor."""

    def __init__(self, frames: int, m: int, previous: "_BlockSystem | None" = None, dtype: type = BLOCK_DTYPE):
        # One set of buffers per solve, rebuilt and factorised in place (a fresh array per
        # step costs page faults).
        if previous is not None and previous.diag.shape == (frames, m, m) and previous.diag.dtype == dtype:
            self.diag, self.near, self.far = previous.diag, previous.near, previous.far
        else:
            self.diag = np.empty((frames, m, m), dtype=dtype)
            self.near = np.empty((max(frames - 1, 0), m, m), dtype=dtype)
            self.far = np.empty((max(frames - 2, 0), m), dtype=dtype)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x with A x = rhs, rhs (T, m), from the factor (after ``kernel.factor_blocks``)."""
        x = np.array(rhs, dtype=float, order="C")  # a copy: solve_blocks overwrites it
        kernel.solve_blocks(self.diag, self.near, self.far, x)
        return x


class TeacherSolver:
    """The teacher for one robot: ``solve`` turns a clip's ``TeacherTargets`` into a robot trajectory.

    Built once per robot and configuration (weights per unknown, the compiled tree, which
    unknowns the coupled solve carries); ``solve`` may then run on any number of clips. The cost
    terms are in the table at the top of this module, the schedule in ``_solve``.
    """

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
        self.w_rot = config.orientation_weight * robot.orientation_weights  # the frame-by-frame start
        self.w_rot_coupled = self.w_rot  # the coupled solve
        if config.recentre_orientations:
            # Legs keep their weight: theirs fight the planted-foot and ground terms (docs/teacher.md).
            legs = np.array([SEGMENT_OF_JOINT.get(j) == "legs" for j in robot.mapped_smpl_joints])
            self.w_rot_coupled = self.w_rot * np.where(legs, 1.0, config.upper_body_orientation_gain)
        self.foot_ids = np.repeat(robot.foot_body_ids, 2)  # left toe, left heel, right toe, right heel
        self.foot_points = robot.foot_points.reshape(4, 3)
        self.compiled = kernel.compile_tree(tree, np.concatenate([robot.map_body_ids, self.foot_ids]))
        # Joints that move no tracked point (hand fingers, grippers) only feel posture and
        # smoothness, so their optimum is the default posture: they stay out of the coupled
        # solve, whose cost grows with the cube of the unknowns per frame.
        self.solved = np.union1d(np.arange(6), self.compiled.columns).astype(np.int64)
        self.collisions = (SelfCollisionTerm(robot, config.self_collision_weight)
                           if config.self_collision_weight > 0 else None)
        if self.collisions is not None:
            self.solved = np.arange(self.n)  # a collision can involve any joint
        self.solved_position = np.full(self.n, -1, dtype=np.int64)  # unknown -> index among the solved
        self.solved_position[self.solved] = np.arange(len(self.solved))
        # Body-frame points that track the SMPL joints (robot file, or a calibration in progress).
        self.tracked_points = robot.tracked_points if tracked_points is None else np.asarray(tracked_points)
        n = self.n
        accel = np.full(n, config.acceleration_weight)
        accel[0:3], accel[3:6] = config.root_acceleration_weight, config.root_rotation_acceleration_weight
        velocity = np.full(n, config.velocity_weight)
        velocity[0:3] += config.root_velocity_weight
        self.w_smooth = (velocity, accel)
        root_map = [i for i, b in enumerate(robot.map_body_ids) if b == tree.root_body]
        self.root_target = root_map[0] if root_map else 0  # the map entry that anchors the root
        self.pelvis_target = robot.mapped_smpl_joints.index("pelvis")  # every robot file maps it
        self.posture = np.clip(robot.default_dof_pos, lo, hi)
        # Marquardt damping scales the diagonal, which is ~0 along a singular direction (a
        # straight knee moves the foot only to second order): a floor keeps those steps small.
        self.absolute_damping = np.r_[np.full(6, 1e-9), np.full(tree.ndof, config.joint_step_damping)]

    # ---- state helpers -------------------------------------------------------------------
    def _initial_state(self, targets: TeacherTargets) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        position = targets.positions[:, self.root_target].copy()
        rotation = targets.rotations[:, self.root_target].copy()
        dof = np.broadcast_to(self.posture, (len(position), self.robot.dof)).copy()
        return position, rotation, dof

    def _state_differences(self, targets: TeacherTargets, p, rot, q) -> tuple[np.ndarray, np.ndarray]:
        """The smoothness terms' first (T-1, n) and second (T-2, n) state differences (compiled:
        ``kernel.state_differences``)."""
        frames = len(p)
        first, second = np.empty((max(frames - 1, 0), self.n)), np.empty((max(frames - 2, 0), self.n))
        # The velocity term of the root position follows the pelvis target's steps (the
        # root-speed term), also where the free joint is elsewhere (T1: on the trunk, whose
        # own target, the chest, sways more); the acceleration term stays absolute.
        kernel.state_differences(p, rot, q, self._pelvis_steps(targets), first, second)
        return first, second

    def _pelvis_steps(self, targets: TeacherTargets) -> np.ndarray:
        if not self.config.root_velocity_weight > 0:
            return np.zeros((max(len(targets.positions) - 1, 0), 3))
        return np.ascontiguousarray(np.diff(targets.positions[:, self.pelvis_target], axis=0))

    def _workspace(self, frames: int) -> dict[str, np.ndarray]:
        n = self.n
        return {"cost": np.empty(frames), "hess": np.empty((frames, n, n)), "grad": np.empty((frames, n)),
                "foot_pos": np.empty((frames, 4, 3)), "foot_jxy": np.empty((frames, 4, 2, n)),
                "keypoint_error": np.empty(frames)}

    def _frame_terms_of(self, targets: TeacherTargets, w_rot: np.ndarray) -> kernel.FrameTerms:
        """What the per-frame terms track, as the compiled kernels take it, with orientation weights w_rot."""
        cfg = self.config
        return kernel.FrameTerms(
            map_ids=self.robot.map_body_ids, points=self.tracked_points, w_pos=self.w_pos, w_rot=w_rot,
            target_pos=targets.positions, target_rot=targets.rotations, foot_ids=self.foot_ids,
            foot_points=self.foot_points, planted=targets.planted_points(), ground_weight=cfg.ground_weight,
            ground_margin=cfg.ground_model_margin, contact_weight=cfg.contact_height_weight,
            posture_weight=cfg.posture_weight, posture=self.posture)

    def _frame_terms(self, targets: TeacherTargets, p, rot, q, build: int, work: dict[str, np.ndarray]) -> np.ndarray:
        """The per-frame terms into ``work`` (compiled kernel); returns the planted mask (T, 4)."""
        terms = self._frame_terms_of(targets, self.w_rot_coupled)
        kernel.evaluate_frames(build, self.compiled, terms, p, rot, q, work["cost"], work["hess"], work["grad"],
                               work["foot_pos"], work["foot_jxy"], work["keypoint_error"])
        return terms.planted  # (T, 4): left toe, left heel, right toe, right heel

    def _evaluate(self, targets: TeacherTargets, p, rot, q, build: int, work: dict[str, np.ndarray] | None = None):
        """Cost, and the gradient (build >= GRADIENT) and the normal-matrix blocks in ``work``
        (build == HESSIAN, see ``_assemble``).

        Every term runs in the compiled kernels (the table at the top of this module), but for
        the opt-in self-contact.
        """
        cfg, c = self.config, self.compiled
        work = work if work is not None else self._workspace(len(p))
        planted = self._frame_terms(targets, p, rot, q, build, work)
        first, second = self._state_differences(targets, p, rot, q)
        cost = float(work["cost"].sum())
        if not build:
            cost += kernel.sliding_cost(planted, cfg.contact_slide_weight, work["foot_pos"])
            cost += kernel.smoothness(*self.w_smooth, first, second, work["grad"], False)
            if self.collisions is not None:
                cost += self.collisions.evaluate(p, rot, q, None, None)
            return cost, None
        sliding = planted[1:] & planted[:-1]
        work["pairs"] = np.flatnonzero(sliding.any(axis=1)).astype(np.int64)  # pair k couples frames k, k+1
        with_hess = build == HESSIAN
        work["planted"] = planted
        cost += kernel.add_sliding(work["pairs"], planted, cfg.contact_slide_weight, work["foot_pos"],
                                   work["foot_jxy"], c.column_ptr, c.columns, len(self.robot.map_body_ids),
                                   work["hess"], work["grad"], with_hess)
        if self.collisions is not None:
            cost += self.collisions.evaluate(p, rot, q, work["hess"] if with_hess else None, work["grad"])
        grad = work["grad"].copy()
        cost += kernel.smoothness(*self.w_smooth, first, second, grad, True)
        return cost, grad

    def _assemble(self, work: dict[str, np.ndarray]) -> _BlockSystem:
        """The block Gauss-Newton matrix from the blocks of the last build (``_evaluate``)."""
        system = _BlockSystem(len(work["cost"]), len(self.solved), work.get("system"))
        work["system"] = system
        kernel.fill_blocks(work["hess"], self.solved, self.w_smooth[0][self.solved], self.w_smooth[1][self.solved],
                           system.diag, system.near, system.far)
        c = self.compiled
        kernel.add_sliding_coupling(work["pairs"], work["planted"], self.config.contact_slide_weight,
                                    work["foot_pos"], work["foot_jxy"], c.column_ptr, c.columns,
                                    len(self.robot.map_body_ids), self.solved_position, system.near)
        return system

    def _per_frame_start(self, targets: TeacherTargets, p, rot, q, steps: int | None = None,
                         rows: np.ndarray | None = None, w_rot: np.ndarray | None = None):
        """A few Levenberg-Marquardt steps of every frame on its own (per-frame terms only: no
        smoothness, no sliding), accepted frame by frame (``kernel.per_frame_steps``). Each costs
        one dense n x n solve per frame instead of a factorisation of the coupled matrix, and
        brings every frame close to its own IK optimum, so the coupled solve that follows starts
        near the answer. State row i tracks target frame rows[i] (default: frame i). Returns the
        new state and each row's cost."""
        cfg = self.config
        p, rot, q = (np.ascontiguousarray(a, dtype=float) for a in (p, rot, q))  # updated in place
        rows = np.arange(len(p), dtype=np.int64) if rows is None else np.asarray(rows, dtype=np.int64)
        terms = self._frame_terms_of(targets, self.w_rot if w_rot is None else w_rot)
        cost = np.empty(len(p))
        kernel.per_frame_steps(cfg.per_frame_steps if steps is None else steps, rows, self.compiled, terms,
                               p, rot, q, self.lower, self.upper, self.solved, self.absolute_damping,
                               cfg.initial_damping, cost)
        return p, rot, q, cost

    @staticmethod
    def _jumps(q: np.ndarray, limit: float) -> np.ndarray:
        """Frame pairs (t, t+1) where some joint steps by more than ``limit`` and by more than
        RESEED_SPIKE times its steps just before and after: a discontinuity, not a fast motion."""
        step = np.abs(np.diff(q, axis=0))
        padded = np.pad(step, ((1, 1), (0, 0)))
        around = np.maximum(padded[:-2], padded[2:])
        return np.flatnonzero(((step > limit) & (step > RESEED_SPIKE * around)).any(axis=1))

    def _reseed_jumps(self, targets: TeacherTargets, p, rot, q, costs: np.ndarray):
        """Frames solved on their own can land on different IK branches than their neighbours
        (an arm reaching overhead with the elbow bent either way), and the coupled solve, a
        local method, then keeps the jump. From every jump a front walks forward one frame at
        a time: the frame is solved again from the joints of the frame before it, and takes
        that solution where it lies closer to those joints and costs at most RESEED_SLACK
        more. The front stops where a frame refuses, or where the step to the next frame is
        no jump any more (the branches agree again), or after RESEED_SPAN frames; then the
        same backwards. All fronts advance together, so each step is one batched solve of a
        few frames."""
        frames = len(q)
        limit = RESEED_JUMP_RADPS / targets.fps
        costs = costs.copy()  # each frame's own cost (from the per-frame start), kept current
        for direction in (1, -1) * RESEED_SWEEPS:
            jumps = self._jumps(q, limit)
            if not len(jumps):
                break
            front = jumps + 1 if direction == 1 else jumps  # the frame after (before) each jump
            for _ in range(RESEED_SPAN):
                front = np.unique(front[(front >= 0) & (front < frames)])
                if not len(front):
                    break
                # Only frames that still jump from the (re-solved) frame before them.
                front = front[np.abs(q[front] - q[front - direction]).max(axis=1) > limit]
                if not len(front):
                    break
                seed = q[front - direction]
                *cand, new = self._per_frame_start(targets, p[front], rot[front], seed.copy(), RESEED_STEPS, front)
                closer = np.abs(cand[2] - seed).max(axis=1) < np.abs(q[front] - seed).max(axis=1)
                take = closer & (new <= costs[front] * (1.0 + RESEED_SLACK))
                idx = front[take]
                p[idx], rot[idx], q[idx] = cand[0][take], cand[1][take], cand[2][take]
                costs[idx] = new[take]
                front = idx + direction
        return p, rot, q

    def _recentred(self, targets: TeacherTargets, p, rot, q) -> TeacherTargets:
        """The targets with each mapped body's orientation target turned by the clip's mean
        offset between it and the body in the frame-by-frame start (the chordal mean over frames,
        in the body frame).

        The rest offsets relate the human's segments to the robot's links in one T-pose, but
        where the positions put a link differs from that by a near-constant 10-30 deg (G1's
        knees 16-21 deg, shoulders ~30; over the shipped walks and runs its leg offsets vary
        by under 7 deg from clip to clip): different proportions, joint axes and tracked
        points. An orientation term that fights that offset is a constant pull against the
        positions; once it is removed, the term carries the human's rotation *changes*, which
        is what the activity PCC measures. The start is position-driven (orientation weights
        0.002-0.02), so it shows where the positions put each link (measured: docs/teacher.md)."""
        summed = np.empty((len(self.robot.map_body_ids), 3, 3))
        kernel.summed_rotation_offsets(self.compiled, p, rot, q, self.robot.map_body_ids, targets.rotations, summed)
        offset = geo.nearest_rotation(summed)  # (M, 3, 3): the chordal mean of the summed offsets
        # Feet keep the human's heading (``targets.head_feet_along_human_feet``): only the
        # swing of their offset (the tilt of the sole normal) is removed, not its twist about
        # the normal. The positions turn a robot foot with its knee plane, and no robot here
        # has the human's tibial torsion, so the start's feet point inward of the human's and
        # the full offset put that toe-in back (docs/teacher.md).
        for side, foot in enumerate(self.robot.foot_body_ids):
            for m in np.flatnonzero(self.robot.map_body_ids == foot):
                offset[m] = geo.swing(offset[m], self.robot.sole_frames[side][:, 2])
        rotations = np.ascontiguousarray(targets.rotations @ offset)
        # The foot targets are levelled again while planted (flat soles, see
        # ``level_planted_feet``): re-centring brought back the start's mean roll of the soles.
        level_planted_feet(rotations, self.robot, targets.contacts, targets.fps)
        return dataclasses.replace(targets, rotations=rotations)

    def _at_limit(self, grad: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(T, n) unknowns to hold: joints at a limit whose descent direction points outward."""
        g_dof = grad[:, 6:]
        held = np.zeros(grad.shape, dtype=bool)
        held[:, 6:] = (((q <= self.lower + kernel.AT_LIMIT) & (g_dof > 0.0))
                       | ((q >= self.upper - kernel.AT_LIMIT) & (g_dof < 0.0)))
        return held

    def _factorise(self, work: dict[str, np.ndarray], grad: np.ndarray, q: np.ndarray, damping: float):
        """Block factor of the damped Gauss-Newton matrix, and the frozen unknowns.

        Projected Newton: joints at a limit whose descent direction points outward are held
        fixed (clipping them after a free step makes the step worse than the model predicts,
        and LM would then reject it and raise the damping).
        """
        frozen = self._at_limit(grad, q)[:, self.solved]
        frozen = np.flatnonzero(frozen).astype(np.int64)  # flat indices into the solved unknowns
        floor = self.absolute_damping[self.solved]
        for _attempt in range(8):
            # Factorised in place: a failed attempt (rare) assembles the matrix again.
            system = self._assemble(work)
            kernel.freeze_variables(system.diag, system.near, system.far, frozen)
            kernel.damp_diagonal(system.diag, 1.0 + damping, floor.astype(system.diag.dtype))
            if kernel.factor_blocks(system.diag, system.near, system.far) == 0:
                return system, frozen, damping
            damping *= 10.0  # not positive definite: damp more
        return None, frozen, damping

    def _step(self, p, rot, q, delta, scale: float = 1.0):
        """The state after the step scale * delta (joints clipped to their limits)."""
        out = np.empty_like(p), np.empty_like(rot), np.empty_like(q)
        kernel.step_states(p, rot, q, delta, scale, self.lower, self.upper, *out)
        return out

    def solve(self, targets: TeacherTargets) -> RobotTrajectory:
        # One BLAS thread: these per-frame matrices are small, and OpenBLAS threads only spin
        # (twice the CPU time, the same wall time); the parallelism is across robots, one
        # process each (teacher.batch).
        with _thread_pools().limit(limits=1):
            return self._solve(targets)

    def _solve(self, targets: TeacherTargets) -> RobotTrajectory:
        """The three phases: the frame-by-frame start, the coupled solve, the lift."""
        targets, p, rot, q = self._start(targets)
        work = self._workspace(len(p))
        state = self._coupled_solve(targets, p, rot, q, work)
        p, error = self._lifted(targets, state, work)
        return RobotTrajectory(
            robot=self.robot.name, fps=targets.fps, root_pos=p, root_quat_wxyz=geo.matrix_to_quat_wxyz(state.rot),
            dof_pos=state.q, joint_names=self.robot.joint_names, joint_range=self.robot.joint_ranges.copy(),
            keypoint_error_m=error, source="teacher",
        )

    def _start(self, targets: TeacherTargets) -> tuple[TeacherTargets, np.ndarray, np.ndarray, np.ndarray]:
        """Phase 1, every frame on its own: from the human pelvis pose and the default posture, a
        few frame-by-frame steps; frames that jumped IK branch re-solved from their neighbours;
        the orientation targets re-centred on the result and one more step on them. Returns the
        (possibly re-centred) targets and the state."""
        cfg = self.config
        p, rot, q = self._initial_state(targets)
        q = np.clip(q, self.lower, self.upper)
        p, rot, q, costs = self._per_frame_start(targets, p, rot, q)
        if cfg.reseed_jumps:
            p, rot, q = self._reseed_jumps(targets, p, rot, q, costs)
        if cfg.recentre_orientations:
            targets = self._recentred(targets, p, rot, q)
            if cfg.recentred_steps:
                p, rot, q, _ = self._per_frame_start(targets, p, rot, q, cfg.recentred_steps, w_rot=self.w_rot_coupled)
        return targets, p, rot, q

    def _coupled_solve(self, targets: TeacherTargets, p, rot, q,
                       work: dict[str, np.ndarray]) -> "_CoupledState":
        """Phase 2, the whole clip at once: Levenberg-Marquardt steps on the block-pentadiagonal
        system until a step gains less than the tolerance or the step / factorisation budget is
        spent. Each step: a factor if none is current (``_refactorise``), its Newton step, a
        line search (``_line_search``), then the accepted step's bookkeeping (``_accept``) or
        the rejected one's (``_reject``)."""
        cfg = self.config
        cost, grad = self._evaluate(targets, p, rot, q, build=HESSIAN, work=work)
        state = _CoupledState(p=p, rot=rot, q=q, cost=cost, grad=grad, error=work["keypoint_error"].copy(),
                              lowest=work["foot_pos"][:, :, 2].min(axis=1), damping=cfg.initial_damping,
                              cost_floor=max(1e-12, cfg.tolerance_floor_per_frame * len(p)))
        for step in range(2 * cfg.max_steps):
            if step >= cfg.max_steps and not state.sunk:
                break
            if state.factor is None and not self._refactorise(targets, state, work):
                break
            trial = self._line_search(targets, state, work)
            if not trial.cost < state.cost:
                self._reject(state)
            elif self._accept(targets, state, trial, work):
                break
        return state

    def _refactorise(self, targets: TeacherTargets, state: "_CoupledState",
                     work: dict[str, np.ndarray]) -> bool:
        """A fresh factor of the damped matrix at the accepted state, unless the budget is spent
        (max_factorisations; max_sunk_factorisations while a foot is sunk) or no damping makes it
        positive definite: then False, and the solve ends."""
        cfg = self.config
        if state.factorisations >= (cfg.max_sunk_factorisations if state.sunk else cfg.max_factorisations):
            return False
        if not state.have_hessian:
            state.cost, state.grad = self._evaluate(targets, state.p, state.rot, state.q, build=HESSIAN, work=work)
            state.have_hessian = True
        state.factor, state.frozen, state.damping = self._factorise(work, state.grad, state.q, state.damping)
        state.reuses, state.factorisations, state.fresh = 0, state.factorisations + 1, True
        return state.factor is not None

    def _line_search(self, targets: TeacherTargets, state: "_CoupledState",
                     work: dict[str, np.ndarray]) -> "_Trial":
        """The Newton step of the current factor, tried at full length and, with a fresh factor,
        halved twice: the first that lowers the cost, else the last one tried.

        A fresh factor's step is a descent direction (the damped matrix is positive definite), and
        a cost evaluation is ~10x cheaper than the factorisation a more damped step would need; a
        stale factor's step that fails at full length falls back to a fresh factor instead. While
        every accepted step gets a fresh factor anyway (the first fresh_steps), the full-length
        trial builds the Gauss-Newton blocks at once (speculates), saving the cost-only evaluation
        before them, unless the model's predicted gain -g.delta is under the tolerance: the solve
        then stops after this step, and the blocks would go unused."""
        cfg = self.config
        flat_grad = state.grad[:, self.solved].ravel()  # a copy: grad itself is kept
        flat_grad[state.frozen] = 0.0
        delta = np.zeros((len(state.p), self.n))
        delta[:, self.solved] = state.factor.solve(-flat_grad.reshape(len(state.p), len(self.solved)))
        predicted_gain = -float(flat_grad @ delta[:, self.solved].ravel()) / max(state.cost, state.cost_floor)
        speculate = state.fresh and state.accepted + 1 < cfg.fresh_steps and predicted_gain >= cfg.tolerance
        for scale in (1.0, 0.5, 0.25) if state.fresh else (1.0,):
            candidate = self._step(state.p, state.rot, state.q, delta, scale)
            build = HESSIAN if speculate and scale == 1.0 else COST
            cost, grad = self._evaluate(targets, *candidate, build=build, work=work)
            state.have_hessian = state.have_hessian and build == COST  # work's blocks are the candidate's now
            if cost < state.cost:
                break
        return _Trial(candidate, scale, build, cost, grad)

    @staticmethod
    def _reject(state: "_CoupledState") -> None:
        """A step that lowered no cost: a stale factor is refreshed at the same damping, a fresh
        one that still failed gets more damping (Levenberg-Marquardt)."""
        if state.fresh:
            state.damping *= 10.0
        state.factor = None

    def _accept(self, targets: TeacherTargets, state: "_CoupledState", trial: "_Trial",
                work: dict[str, np.ndarray]) -> bool:
        """Take the trial step; True where the solve has converged (a fresh full step gained less
        than the tolerance, with no foot sunk). Otherwise decide whether the next step reuses the
        factor (chord method: after the first fresh_steps, one factor serves further steps, one
        triangular solve and a gradient each, until a step gains less than the tolerance or
        factor_reuse steps) and evaluate what it needs."""
        cfg = self.config
        if trial.scale < 1.0 and state.fresh:
            state.damping *= 4.0  # the model over-reached: damp the next factorisation more
        improvement = (state.cost - trial.cost) / max(state.cost, state.cost_floor)
        state.p, state.rot, state.q = trial.state
        state.error = work["keypoint_error"].copy()  # from the evaluation of the accepted state
        state.lowest = work["foot_pos"][:, :, 2].min(axis=1)
        state.accepted += 1
        # The tolerance is relative to the whole clip's cost, in which one frame's foot pushed
        # into the ground hardly counts: such a solve goes on, with a few more factorisations.
        state.sunk = state.lowest.min() < -cfg.max_penetration
        if state.fresh and trial.scale == 1.0 and improvement < cfg.tolerance and not state.sunk:
            state.cost = trial.cost
            return True
        state.reuses += 1
        refresh = (state.accepted < cfg.fresh_steps or state.reuses > cfg.factor_reuse
                   or (not state.fresh and improvement < cfg.tolerance))
        if refresh:
            state.factor = None
            state.damping = max(state.damping / 3.0, 1e-7)
        if refresh and trial.build == HESSIAN and trial.scale == 1.0:
            state.cost, state.grad = trial.cost, trial.grad  # built with the trial step
        else:
            state.cost, state.grad = self._evaluate(targets, state.p, state.rot, state.q,
                                                    build=HESSIAN if refresh else GRADIENT, work=work)
        state.have_hessian, state.fresh = refresh, False
        return False

    def _lifted(self, targets: TeacherTargets, state: "_CoupledState",
                work: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Phase 3: the root positions raised wherever a toe/heel point is still below the ground
        (``lift_out_of_ground``; the ground term is a penalty, and where an ankle limit keeps a
        planted toe from reaching level the solve trades a few mm of depth for tracking), and the
        keypoint error of the result."""
        if not self.config.lift_out_of_ground:
            return state.p, state.error
        lift = lift_out_of_ground(state.lowest, targets.fps)
        if not lift.any():
            return state.p, state.error
        p = state.p.copy()
        p[:, 2] += lift
        self._evaluate(targets, p, state.rot, state.q, build=COST, work=work)
        return p, work["keypoint_error"].copy()


@dataclass
class _CoupledState:
    """Where the coupled solve stands: the accepted state, its cost and gradient, and the
    schedule's damping, factor and counters."""

    p: np.ndarray  # (T, 3) root positions
    rot: np.ndarray  # (T, 3, 3) root orientations
    q: np.ndarray  # (T, N) joint positions
    cost: float
    grad: np.ndarray  # (T, n)
    error: np.ndarray  # (T,) keypoint error, metres
    lowest: np.ndarray  # (T,) lowest toe/heel point, metres above the ground
    damping: float  # Levenberg-Marquardt damping of the next factorisation
    cost_floor: float  # the tolerance is relative to max(cost, cost_floor)
    factor: "_BlockSystem | None" = None  # the factor steps are taken with; None: factorise first
    frozen: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # held by the factor
    reuses: int = 0  # steps taken with the current factor
    factorisations: int = 0
    accepted: int = 0  # accepted steps
    fresh: bool = False  # the factor is of the accepted state (no chord step taken with it yet)
    have_hessian: bool = True  # ``work`` holds the accepted state's normal-matrix blocks
    sunk: bool = False  # a toe/heel point deeper than max_penetration


@dataclass
class _Trial:
    """The last step the line search tried: the state, its length, what its evaluation built."""

    state: tuple[np.ndarray, np.ndarray, np.ndarray]
    scale: float
    build: int
    cost: float
    grad: np.ndarray | None
