"""The teacher on real robots and real clips."""

import dataclasses

import numpy as np
import pytest

from adamorph import geometry as geo
from adamorph.metrics import evaluate, keypoint_error
from adamorph.motion.load import load_motion
from adamorph.motion.skeleton import NUM_BODY_JOINTS
from adamorph.robots.registry import get_robot
from adamorph.teacher import TeacherSolver, build_targets, retarget_with_teacher
from adamorph.robots.kinematics import jacobians
from adamorph.teacher import kernel
from adamorph.teacher.solver import HESSIAN, SELF_COLLISION_WEIGHT, TeacherConfig, _BlockSystem
from tests.conftest import BYE, RAISE_HANDS, RUN, WALK, WALK_NORMAL, WAVE


def _dense_system(frames, n, solved, rng):
    """Random per-frame blocks, sliding blocks and smoothness weights, and the dense matrix
    they stand for, built term by term (smoothness as D^T W D), on the solved unknowns."""
    jac = rng.normal(size=(frames, n + 2, n))
    diag = np.einsum("tki,tkj->tij", jac, jac) + 0.1 * np.eye(n)  # positive definite per frame
    pairs = np.array([k for k in (0, 2, 3) if k < frames - 1], dtype=np.int64)
    cross = 0.1 * rng.normal(size=(max(len(pairs), 1), n, n))
    w_v, w_a = rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    full = np.zeros((frames * n, frames * n))
    for t in range(frames):
        full[t * n:(t + 1) * n, t * n:(t + 1) * n] += diag[t]
    for k, t in enumerate(pairs):
        full[t * n:(t + 1) * n, (t + 1) * n:(t + 2) * n] += cross[k]
        full[(t + 1) * n:(t + 2) * n, t * n:(t + 1) * n] += cross[k].T
    first = np.diff(np.eye(frames), axis=0)  # (T-1, T) velocity rows
    second = np.diff(np.eye(frames), n=2, axis=0) if frames >= 3 else np.zeros((0, frames))
    full += np.kron(first.T @ first, np.diag(w_v)) + np.kron(second.T @ second, np.diag(w_a))
    keep = (np.arange(frames)[:, None] * n + solved).ravel()
    return (np.triu(diag), pairs, cross[: len(pairs)], w_v[solved], w_a[solved]), full[np.ix_(keep, keep)]


def _fill(hess, pairs, cross, solved, w_v, w_a, diag, near, far):
    """fill_blocks, then the coupling blocks (which the solver's sliding terms add with
    kernel.add_sliding_coupling, tested against its own dense build below)."""
    kernel.fill_blocks(hess, solved, w_v, w_a, diag, near, far)
    for k, t in enumerate(pairs):
        near[t] += cross[k][np.ix_(solved, solved)]


@pytest.mark.parametrize("frames", [1, 2, 3, 6])
def test_block_assembly_equals_dense(frames):
    """fill_blocks against the dense matrix, with every entry of stale buffers overwritten."""
    rng = np.random.default_rng(frames)
    n, solved = 5, np.array([0, 1, 3, 4])
    m = len(solved)
    (hess, pairs, cross, w_v, w_a), dense = _dense_system(frames, n, solved, rng)
    diag = np.full((frames, m, m), np.nan)
    near = np.full((max(frames - 1, 0), m, m), np.nan)
    far = np.full((max(frames - 2, 0), m), np.nan)
    _fill(hess, pairs, cross, solved, w_v, w_a, diag, near, far)
    rebuilt = np.zeros_like(dense)
    for t in range(frames):
        rebuilt[t * m:(t + 1) * m, t * m:(t + 1) * m] = diag[t]
        if t + 1 < frames:
            rebuilt[t * m:(t + 1) * m, (t + 1) * m:(t + 2) * m] = near[t]
            rebuilt[(t + 1) * m:(t + 2) * m, t * m:(t + 1) * m] = near[t].T
        if t + 2 < frames:
            rows = t * m + np.arange(m)
            rebuilt[rows, rows + 2 * m] = rebuilt[rows + 2 * m, rows] = far[t]
    np.testing.assert_allclose(rebuilt, dense, atol=1e-12)


@pytest.mark.parametrize("dtype, tolerance", [(np.float64, 1e-9), (np.float32, 1e-4)])
@pytest.mark.parametrize("frames, n", [(1, 5), (2, 5), (3, 5), (7, 5), (60, 30)])
def test_block_factor_solves_like_dense(frames, n, dtype, tolerance):
    """factor_blocks + solve_blocks against a dense solve, with frozen unknowns decoupled; in
    double precision and in the single precision the solver stores the matrix in."""
    rng = np.random.default_rng(frames + n)
    solved = np.array([0, 1, 3, 4]) if n == 5 else np.arange(n)
    m = len(solved)
    (hess, pairs, cross, w_v, w_a), dense = _dense_system(frames, n, solved, rng)
    blocks = _BlockSystem(frames, m, dtype=dtype)
    _fill(hess, pairs, cross, solved, w_v, w_a, blocks.diag, blocks.near, blocks.far)
    frozen = np.unique(rng.integers(0, frames * m, size=max(1, frames // 3))).astype(np.int64)
    kernel.freeze_variables(blocks.diag, blocks.near, blocks.far, frozen)
    dense[frozen, :] = 0.0
    dense[:, frozen] = 0.0
    dense[frozen, frozen] = 1.0
    rhs = rng.normal(size=(frames, m))
    rhs.reshape(-1)[frozen] = 0.0
    assert kernel.factor_blocks(blocks.diag, blocks.near, blocks.far) == 0
    x = blocks.solve(rhs)
    expected = np.linalg.solve(dense, rhs.ravel())
    np.testing.assert_allclose(x.ravel(), expected, rtol=0, atol=tolerance * np.abs(expected).max())
    assert np.all(x.reshape(-1)[frozen] == 0.0)


def _solve_frames(hess, grad, damping, floor, frozen, solved, delta):
    """kernel.solve_chunk over all frames, FRAME_CHUNK at a time (as kernel.per_frame_steps runs it)."""
    m, chunk = len(solved), kernel.FRAME_CHUNK
    work = np.empty((m, m, chunk)), np.empty((m, chunk)), np.empty(chunk, dtype=bool)
    for start in range(0, len(hess), chunk):
        part = slice(start, start + chunk)
        kernel.solve_chunk(hess[part], grad[part], damping[part], floor, frozen[part], solved, delta[part], *work)


def test_per_frame_solves_equal_dense():
    """The batched per-frame solves against one dense solve per frame: a frame count that is not
    a multiple of the batch, held unknowns, unsolved unknowns and an indefinite frame."""
    rng = np.random.default_rng(3)
    frames, n = kernel.FRAME_CHUNK + 5, 7
    solved = np.array([0, 1, 2, 4, 5, 6])
    jac = rng.normal(size=(frames, n + 2, n))
    full = np.einsum("tki,tkj->tij", jac, jac) + 0.1 * np.eye(n)
    full[3] = -np.eye(n)  # not positive definite: a zero step
    grad = rng.normal(size=(frames, n))
    damping = rng.uniform(0.0, 0.5, frames)
    floor = rng.uniform(0.0, 0.1, n)
    frozen = rng.random((frames, n)) < 0.15
    delta = np.full((frames, n), np.nan)
    _solve_frames(np.triu(full), grad, damping, floor, frozen, solved, delta)
    for t in range(frames):
        keep = [c for c in solved if not frozen[t, c]]
        expected = np.zeros(n)
        if t != 3:
            a = full[t][np.ix_(keep, keep)]
            a[np.diag_indices(len(keep))] = a.diagonal() * (1.0 + damping[t]) + floor[keep]
            expected[keep] = np.linalg.solve(a, -grad[t, keep])
        np.testing.assert_allclose(delta[t], expected, rtol=1e-9, atol=1e-12)


def test_block_factor_reports_an_indefinite_block():
    diag = np.stack([np.eye(3), -np.eye(3), np.eye(3)])
    near, far = np.zeros((2, 3, 3)), np.zeros((1, 3))
    assert kernel.factor_blocks(diag, near, far) == 2


@pytest.mark.parametrize("name", ["unitree_g1", "fourier_gr1t2", "robotis_op3"])
def test_compiled_normal_equations_equal_numpy_jacobians(name):
    """The compiled per-frame kernel against a dense NumPy build from ``kinematics.jacobians``."""
    clip = load_motion(WALK_NORMAL)
    robot = get_robot(name)
    targets = build_targets(clip, robot)
    targets.contacts[:] = False  # per-frame terms only (sliding is checked by the solve tests)
    targets.point_contacts[:] = False
    solver = TeacherSolver(robot)
    p, rot, q = solver._initial_state(targets)
    rng = np.random.default_rng(1)
    q = np.clip(q + rng.normal(scale=0.3, size=q.shape), solver.lower, solver.upper)
    p = p + rng.normal(scale=0.05, size=p.shape)
    p[:5, 2] -= 0.9  # push some frames' feet below the ground
    work = solver._workspace(len(p))
    solver._evaluate(targets, p, rot, q, build=HESSIAN, work=work)
    fk = robot.fk_full(p, geo.matrix_to_quat_wxyz(rot), q)
    ids = np.concatenate([robot.map_body_ids, solver.foot_ids])
    jp, jr = jacobians(robot.tree, fk, ids, np.concatenate([solver.tracked_points, solver.foot_points]))
    m = len(robot.map_body_ids)
    body_rot = fk.body_rot[:, robot.map_body_ids]
    e_pos = fk.body_pos[:, robot.map_body_ids] + np.einsum("tmij,mj->tmi", body_rot, solver.tracked_points) \
        - targets.positions
    e_rot = geo.so3_log(body_rot @ np.swapaxes(targets.rotations, -1, -2))
    z = (fk.body_pos[:, solver.foot_ids] + np.einsum("tkij,kj->tki", fk.body_rot[:, solver.foot_ids],
                                                     solver.foot_points))[..., 2]
    w_z = solver.config.ground_weight * (z < 0)
    w_z_model = solver.config.ground_weight * (z < solver.config.ground_model_margin)
    hess = (np.einsum("tmin,m,tmik->tnk", jp[:, :m], solver.w_pos, jp[:, :m])
            + np.einsum("tmin,m,tmik->tnk", jr[:, :m], solver.w_rot_coupled, jr[:, :m])
            + np.einsum("tcn,tc,tck->tnk", jp[:, m:, 2], w_z_model, jp[:, m:, 2]))
    grad = (np.einsum("tmin,m,tmi->tn", jp[:, :m], solver.w_pos, e_pos)
            + np.einsum("tmin,m,tmi->tn", jr[:, :m], solver.w_rot_coupled, e_rot)
            + np.einsum("tcn,tc,tc->tn", jp[:, m:, 2], w_z, z))
    dof = np.arange(6, solver.n)
    hess[:, dof, dof] += solver.config.posture_weight
    grad[:, 6:] += solver.config.posture_weight * (q - solver.posture)
    np.testing.assert_allclose(work["hess"], np.triu(hess), atol=1e-9 * np.abs(hess).max())
    np.testing.assert_allclose(work["grad"], grad, atol=1e-9 * np.abs(grad).max())
    np.testing.assert_allclose(work["keypoint_error"], np.linalg.norm(e_pos, axis=-1).mean(axis=1), atol=1e-12)


@pytest.mark.parametrize("name", ["unitree_g1", "apptronik_apollo"])
def test_fused_per_frame_steps_equal_step_by_step(name):
    """kernel.per_frame_steps (one compiled loop, chunks of frames, trial evaluations that build
    the next matrix) against the same Levenberg-Marquardt steps done one batch-wide call at a
    time: evaluate_frames, the batched solves, geometry.so3_exp, accept per frame. A frame count
    that is not a multiple of the chunk, a subset of target rows, joints at their limits."""
    robot = get_robot(name)
    targets = build_targets(load_motion(WALK_NORMAL), robot)
    # The start and the coupled terms (``_frame_terms``) share their orientation weights only
    # without the re-centring, which raises the upper body's for the coupled solve.
    solver = TeacherSolver(robot, TeacherConfig(recentre_orientations=False))
    rows = np.r_[np.arange(0, kernel.FRAME_CHUNK + 9), [120, 7, 7]].astype(np.int64)
    p, rot, q = (a[rows] for a in solver._initial_state(targets))
    q[:, ::3] = solver.upper[::3]  # a third of the joints at their upper limit: the held-joint rule matters
    steps = 3
    sub = type(targets)(positions=targets.positions[rows], rotations=targets.rotations[rows],
                        contacts=targets.contacts[rows], human_positions=targets.human_positions[rows],
                        segment_scale=targets.segment_scale, fps=targets.fps,
                        point_contacts=targets.point_contacts[rows])
    work = solver._workspace(len(rows))
    ref_p, ref_rot, ref_q = p.copy(), rot.copy(), q.copy()
    damping = np.full(len(rows), solver.config.initial_damping)
    delta = np.zeros((len(rows), solver.n))
    for _ in range(steps):
        solver._frame_terms(sub, ref_p, ref_rot, ref_q, HESSIAN, work)
        cost = work["cost"].copy()
        frozen = solver._at_limit(work["grad"], ref_q)
        _solve_frames(work["hess"], work["grad"], damping, solver.absolute_damping, frozen, solver.solved, delta)
        trial = solver._step(ref_p, ref_rot, ref_q, delta)
        solver._frame_terms(sub, *trial, 0, work)
        better = work["cost"] < cost
        ref_p, ref_rot, ref_q = (np.where(better.reshape(-1, *[1] * (a.ndim - 1)), t, a)
                                 for t, a in zip(trial, (ref_p, ref_rot, ref_q)))
        damping = np.where(better, np.maximum(damping / 3.0, 1e-7), damping * 10.0)
    solver._frame_terms(sub, ref_p, ref_rot, ref_q, 0, work)
    ref_cost = work["cost"].copy()
    out_p, out_rot, out_q, out_cost = solver._per_frame_start(targets, p.copy(), rot.copy(), q.copy(), steps, rows)
    assert np.abs(out_q - q).max() > 0.1  # the steps moved the joints
    assert (out_q[:, ::3] == solver.upper[::3]).any()  # ... and held some at the limit
    np.testing.assert_allclose(out_q, ref_q, atol=1e-9)
    np.testing.assert_allclose(out_p, ref_p, atol=1e-9)
    np.testing.assert_allclose(out_rot, ref_rot, atol=1e-9)
    np.testing.assert_allclose(out_cost, ref_cost, rtol=1e-9)
    np.testing.assert_array_equal(out_q[-2], out_q[-1])  # the same target row twice: the same answer


def test_sliding_terms_equal_dense():
    """kernel.add_sliding and add_sliding_coupling (one pass per foot over toe and heel rows)
    against the sliding terms built densely: w |xy_c(t+1) - xy_c(t)|^2 for every point planted in
    both frames."""
    robot = get_robot("unitree_g1")
    solver = TeacherSolver(robot)
    c, first = solver.compiled, len(robot.map_body_ids)
    rng = np.random.default_rng(5)
    frames, n, weight = 9, solver.n, 7.0
    foot_pos = rng.normal(size=(frames, 4, 3))
    foot_jxy = np.zeros((frames, 4, 2, n))
    for f in range(4):
        cols = c.columns[c.column_ptr[first + f]:c.column_ptr[first + f + 1]]
        foot_jxy[:, f, :, cols] = rng.normal(size=(len(cols), frames, 2))
    planted = rng.random((frames, 4)) < 0.6
    planted[2:5] = True
    planted[5, 1] = planted[6, 1] = False  # a foot on its toe only
    sliding = planted[1:] & planted[:-1]
    pairs = np.flatnonzero(sliding.any(axis=1)).astype(np.int64)
    hess, grad = np.zeros((frames, n, n)), np.zeros((frames, n))
    cost = kernel.add_sliding(pairs, planted, weight, foot_pos, foot_jxy, c.column_ptr, c.columns, first, hess, grad,
                              True)
    near = np.zeros((frames - 1, n, n))
    kernel.add_sliding_coupling(pairs, planted, weight, foot_pos, foot_jxy, c.column_ptr, c.columns, first,
                                np.arange(n), near)
    full_hess, full_grad, expected_cost = np.zeros((frames * n, frames * n)), np.zeros(frames * n), 0.0
    for t, f, ax in zip(*np.nonzero(sliding[:, :, None] & np.ones(2, dtype=bool))):
        row = np.zeros(frames * n)
        row[(t + 1) * n:(t + 2) * n], row[t * n:(t + 1) * n] = foot_jxy[t + 1, f, ax], -foot_jxy[t, f, ax]
        r = foot_pos[t + 1, f, ax] - foot_pos[t, f, ax]
        full_hess += weight * np.outer(row, row)
        full_grad += weight * r * row
        expected_cost += weight * r * r
    assert len(pairs) >= 4 and cost == pytest.approx(expected_cost, rel=1e-12)
    np.testing.assert_allclose(grad, full_grad.reshape(frames, n), atol=1e-12)
    for t in range(frames):
        np.testing.assert_allclose(hess[t], np.triu(full_hess[t * n:(t + 1) * n, t * n:(t + 1) * n]), atol=1e-12)
    for t in range(frames - 1):  # pairs without sliding stay zero
        np.testing.assert_allclose(near[t], full_hess[t * n:(t + 1) * n, (t + 1) * n:(t + 2) * n], atol=1e-12)
    # Unknowns outside the solved set (position -1) are left out, the others land at their index.
    position = np.full(n, -1)
    position[::2] = np.arange(len(position[::2]))
    part = np.zeros((frames - 1, len(position[::2]), len(position[::2])))
    kernel.add_sliding_coupling(pairs, planted, weight, foot_pos, foot_jxy, c.column_ptr, c.columns, first,
                                position, part)
    np.testing.assert_allclose(part, near[:, ::2, ::2], atol=1e-12)


def test_compiled_state_helpers_equal_numpy():
    """The solver's compiled state helpers against NumPy/scipy: a step (exp of the world-frame
    rotation, joints clipped), the state differences (pelvis-relative velocity, absolute
    acceleration) and the smoothness cost and gradient (sum of w_v d1^2 + w_a d2^2, gradient
    D^T W d)."""
    rng = np.random.default_rng(11)
    frames, ndof = 7, 5
    n = 6 + ndof
    p, q = rng.normal(size=(frames, 3)), rng.uniform(-1, 1, size=(frames, ndof))
    rot = geo.axis_angle_to_matrix(rng.normal(size=(frames, 3)))
    delta = rng.normal(scale=0.5, size=(frames, n))
    delta[0, 3:6] = 1e-10  # the series branch of exp
    lower, upper = np.full(ndof, -0.8), np.full(ndof, 0.9)
    out = np.empty_like(p), np.empty_like(rot), np.empty_like(q)
    kernel.step_states(p, rot, q, delta, 0.5, lower, upper, *out)
    np.testing.assert_allclose(out[0], p + 0.5 * delta[:, :3], atol=1e-14)
    np.testing.assert_allclose(out[1], geo.so3_exp(0.5 * delta[:, 3:6]) @ rot, atol=1e-12)
    np.testing.assert_allclose(out[2], np.clip(q + 0.5 * delta[:, 6:], lower, upper), atol=1e-14)

    pelvis_steps = rng.normal(size=(frames - 1, 3))
    first, second = np.empty((frames - 1, n)), np.empty((frames - 2, n))
    kernel.state_differences(p, rot, q, pelvis_steps, first, second)
    plain = np.concatenate([np.diff(p, axis=0), geo.so3_log(rot[1:] @ np.swapaxes(rot[:-1], -1, -2)),
                            np.diff(q, axis=0)], axis=1)
    np.testing.assert_allclose(second, np.diff(plain, axis=0), atol=1e-12)
    plain[:, :3] -= pelvis_steps
    np.testing.assert_allclose(first, plain, atol=1e-12)

    w_v, w_a = rng.uniform(0.1, 1, n), rng.uniform(0.1, 1, n)
    grad = rng.normal(size=(frames, n))
    start = grad.copy()
    cost = kernel.smoothness(w_v, w_a, first, second, grad, True)
    d1, d2 = np.diff(np.eye(frames), axis=0), np.diff(np.eye(frames), n=2, axis=0)
    assert cost == pytest.approx((w_v * first**2).sum() + (w_a * second**2).sum(), rel=1e-12)
    np.testing.assert_allclose(grad - start, d1.T @ (w_v * first) + d2.T @ (w_a * second), atol=1e-12)
    assert kernel.smoothness(w_v, w_a, first, second, grad, False) == pytest.approx(cost, rel=1e-12)


@pytest.fixture(scope="module")
def walk():
    return load_motion(WALK_NORMAL)


# docs/teacher.md's walk table: keypoint error mm, activity PCC, planted-foot skating m/s.
DOCUMENTED_WALK = {"unitree_g1": (9.8, 0.908, 0.007), "booster_t1": (11.2, 0.891, 0.008),
                   "fourier_gr1t2": (12.8, 0.910, 0.014)}


@pytest.mark.parametrize("name", sorted(DOCUMENTED_WALK))
def test_real_walk_quality(walk, name):
    """The documented walk figures hold within 1.5x (errors; the shortfall from 1 for activity PCC),
    and the README's claims: root-speed PCC >= 0.993, no foot point below the floor, no limit hit."""
    robot = get_robot(name)
    targets = build_targets(walk, robot)
    traj = TeacherSolver(robot).solve(targets)
    metrics = evaluate(walk, robot, traj, targets.planted_points(), check_self_collision=False)
    # The solver keeps the per-frame errors of the last accepted state's evaluation.
    np.testing.assert_allclose(traj.keypoint_error_m, keypoint_error(robot, traj, targets.positions), atol=1e-9)
    keypoint_mm, activity, skate = DOCUMENTED_WALK[name]
    assert metrics["limit_violations"] == 0
    assert metrics["keypoint_error_mm"] < 1.5 * keypoint_mm, metrics
    assert metrics["activity_pcc"] > 1 - 1.5 * (1 - activity), metrics
    assert metrics["foot_skate_mps"] < 1.5 * skate, metrics
    assert metrics["root_speed_pcc"] >= 0.993, metrics
    assert metrics["penetration_mm"] < 0.05, metrics  # the table's 0.0
    assert targets.contacts.mean(axis=0).min() > 0.3  # walking: each foot planted a good part of the time


def test_tpose_gives_horizontal_arms_and_grounded_feet(walk):
    from dataclasses import replace

    frames = 10
    standing = geo.axis_angle_to_matrix(np.array([np.pi / 2, 0, 0]))  # SMPL y-up -> world z-up
    clip = replace(walk, root_position=np.tile([0.0, 0.0, 0.95], (frames, 1)),
                   root_rotation=np.broadcast_to(standing, (frames, 3, 3)).copy(),
                   local_rotations=np.broadcast_to(np.eye(3), (frames, NUM_BODY_JOINTS - 1, 3, 3)).copy())
    for name in ("unitree_g1", "unitree_h1", "fourier_gr2"):
        robot = get_robot(name)
        traj = retarget_with_teacher(clip, robot)
        pos, _ = robot.fk(traj.root_pos, traj.root_quat_wxyz, traj.dof_pos)
        mapped = robot.mapped_smpl_joints
        for side in ("left", "right"):
            shoulder, elbow = pos[:, mapped.index(f"{side}_shoulder")], pos[:, mapped.index(f"{side}_elbow")]
            arm = elbow - shoulder
            # SMPL's own T-pose arms droop ~16 deg; "roughly horizontal" = within 30 deg (arms down: 90).
            assert abs(arm[:, 2]).max() < 0.5 * np.linalg.norm(arm, axis=1).min(), (name, side)
        from adamorph.metrics import foot_points_world

        feet = foot_points_world(robot, traj)
        assert np.abs(feet[..., 2]).max() < 0.03, name


def test_large_initial_yaw_does_not_break_it():
    clip = load_motion(RUN)
    from dataclasses import replace

    yaw = geo.axis_angle_to_matrix(np.array([0, 0, np.radians(160.0)]))
    turned = replace(clip, root_position=clip.root_position @ yaw.T, root_rotation=yaw @ clip.root_rotation)
    robot = get_robot("unitree_g1")
    base = retarget_with_teacher(clip, robot)
    rotated = retarget_with_teacher(turned, robot)
    assert rotated.keypoint_error_m.mean() < base.keypoint_error_m.mean() + 0.005
    # The same motion, to rounding: re-seeding takes threshold decisions per frame, which rounding
    # can tip (measured: 3 of 1,972 joint values differ by up to 0.074 rad, the rest < 0.05).
    difference = np.abs(rotated.dof_pos - base.dof_pos)
    assert np.mean(difference < 0.05) > 0.99 and difference.max() < 0.15, difference.max()


def test_self_collision_term_cuts_collision_frames(walk):
    """H1's elbows pass through the torso when it copies the human's arm swing; the opt-in
    collision term (MuJoCo contacts) must push them out without breaking the tracking. Measured:
    126 frames -> 34 (80 -> 5 before the Bandai upper arms were untwisted: relaxed arms turn in,
    and H1's elbows now swing closer to its torso)."""
    robot = get_robot("unitree_h1")
    targets = build_targets(walk, robot)
    plain = TeacherSolver(robot).solve(targets)
    config = TeacherConfig(self_collision_weight=SELF_COLLISION_WEIGHT)
    avoided = TeacherSolver(robot, config).solve(targets)
    before = evaluate(walk, robot, plain, targets.planted_points())
    after = evaluate(walk, robot, avoided, targets.planted_points())
    assert before["self_collision_frames"] > 50
    assert after["self_collision_frames"] < before["self_collision_frames"] / 3
    assert after["limit_violations"] == 0
    assert after["keypoint_error_mm"] < before["keypoint_error_mm"] * 1.2


def test_elbow_orientation_target_drops_the_forearm_twist(walk):
    """The elbow target keeps the swing of the elbow's local rotation and drops its twist about
    the forearm; the wrist target (and every other joint) keeps the full rotation."""
    from dataclasses import replace

    from adamorph.motion.skeleton import JOINT_INDEX, SMPL_BODY_PARENTS
    from adamorph.teacher.targets import orientation_targets

    elbow, wrist = JOINT_INDEX["left_elbow"], JOINT_INDEX["left_wrist"]
    forearm = walk.rest_offsets[wrist] / np.linalg.norm(walk.rest_offsets[wrist])
    bend = geo.axis_angle_to_matrix(np.cross(forearm, [0.0, 0.0, 1.0]) * 1.2)  # flex, 69 deg
    locals_ = walk.local_rotations.copy()
    twisted = locals_.copy()
    twisted[:, elbow - 1] = bend @ geo.axis_angle_to_matrix(forearm * np.radians(110.0))
    locals_[:, elbow - 1] = bend
    plain = replace(walk, local_rotations=locals_)
    pronated = replace(walk, local_rotations=twisted)
    full_plain, _ = plain.global_joints()
    full_pronated, _ = pronated.global_joints()
    target = orientation_targets(pronated, full_pronated)
    np.testing.assert_allclose(target[:, elbow], full_plain[:, elbow], atol=1e-9)
    np.testing.assert_allclose(target[:, elbow], full_pronated[:, SMPL_BODY_PARENTS[elbow]] @ bend, atol=1e-9)
    others = [j for j in range(NUM_BODY_JOINTS) if j not in (elbow, JOINT_INDEX["right_elbow"])]
    np.testing.assert_allclose(target[:, others], full_pronated[:, others], atol=1e-12)
    assert np.degrees(geo.geodesic_angle(full_pronated[:, wrist], full_plain[:, wrist])).min() > 100


def test_overhead_arms_stay_on_one_branch():
    """Raising both hands (elderly style): GR1T2's elbows can bend both ways and TALOS/GR2 twist
    the forearm in the wrist. The teacher once flipped GR1T2's left arm to the mirrored
    configuration mid-clip (18 rad/s joint jumps, activity PCC -0.54), and GR2 scored 0.85 with
    the forearm twist in its elbow target; now no joint may move faster than 4 rad/s on this slow
    clip (measured 1.9-2.3) and activity PCC is above 0.88 (0.91-0.97)."""
    clip = load_motion(RAISE_HANDS)
    for name in ("fourier_gr1t2", "fourier_gr2", "unitree_g1"):
        robot = get_robot(name)
        targets = build_targets(clip, robot)
        traj = TeacherSolver(robot).solve(targets)
        speed = np.abs(np.diff(traj.dof_pos, axis=0)).max() * clip.fps
        metrics = evaluate(clip, robot, traj, targets.planted_points(), check_self_collision=False)
        assert speed < 4.0, (name, speed)
        assert metrics["activity_pcc"] > 0.88, (name, metrics["activity_pcc"])
        assert metrics["root_speed_pcc"] > 0.9, (name, metrics["root_speed_pcc"])


def test_velocity_damping_keeps_atlas_run_arm_on_one_branch():
    """On the shipped run Atlas's right arm swept through another branch in a few frames
    (shoulder yaw to its upper limit and back, elbow 0 -> 2.4 rad: up to 23 rad/s, activity PCC
    0.695) with the joints' velocity weight at 1e-3 and acceleration weight 0.05. With the
    defaults (0.01, 0.04) it stays on one branch: measured 12 rad/s at most, activity 0.890."""
    robot = get_robot("atlas")
    run = load_motion(RUN)
    targets = build_targets(run, robot)
    arm = [i for i, name in enumerate(robot.joint_names) if name.startswith("r_arm_")]
    result = {}
    for label, config in (("default", TeacherConfig()),
                          ("before", TeacherConfig(velocity_weight=1e-3, acceleration_weight=0.05))):
        traj = TeacherSolver(robot, config).solve(targets)
        metrics = evaluate(run, robot, traj, targets.planted_points(), check_self_collision=False)
        speed = np.abs(np.diff(traj.dof_pos[:, arm], axis=0)).max() * run.fps
        result[label] = (float(speed), metrics["activity_pcc"])
    assert result["before"][0] > 18.0, result  # the excursion this test guards against
    assert result["default"][0] < 15.0, result
    assert result["default"][1] > 0.85, result


def test_smoothing_factor_trades_jerk_for_fast_detail():
    """``--smoothing`` scales only the joints' velocity and acceleration weights; less smoothing
    follows the capture's frame-scale detail: more jerk, the tracking no worse."""
    config = TeacherConfig().with_smoothing(0.25)
    assert config.velocity_weight == pytest.approx(0.25 * TeacherConfig().velocity_weight)
    assert config.acceleration_weight == pytest.approx(0.25 * TeacherConfig().acceleration_weight)
    assert config.root_acceleration_weight == TeacherConfig().root_acceleration_weight
    with pytest.raises(ValueError):
        TeacherConfig().with_smoothing(0.0)
    robot = get_robot("unitree_g1")
    run = load_motion(RUN)
    targets = build_targets(run, robot)
    scores = {}
    for factor in (1.0, 0.25):
        traj = TeacherSolver(robot, TeacherConfig().with_smoothing(factor)).solve(targets)
        scores[factor] = evaluate(run, robot, traj, targets.planted_points(), check_self_collision=False)
    assert scores[0.25]["jerk_p95_radps3"] > 1.2 * scores[1.0]["jerk_p95_radps3"], scores
    assert scores[0.25]["keypoint_error_mm"] < scores[1.0]["keypoint_error_mm"] + 0.5, scores


def test_cli_smoothing_option(tmp_path):
    from click.testing import CliRunner  # noqa: PLC0415

    from adamorph.io.hdf5 import read_robot_h5  # noqa: PLC0415
    from adamorph_cli.main import cli  # noqa: PLC0415

    jerk = {}
    for factor in ("1", "0.25"):
        out = tmp_path / f"run_{factor}.h5"
        result = CliRunner().invoke(cli, ["ik", str(RUN), "--robots", "unitree_g1", "--h5", str(out), "--workers", "1",
                                          "--smoothing", factor])
        assert result.exit_code == 0, result.output
        dof = read_robot_h5(out)[0]["unitree_g1"].dof_pos
        jerk[factor] = float(np.percentile(np.abs(np.diff(dof, n=3, axis=0)).mean(axis=1), 95))
    assert jerk["0.25"] > 1.2 * jerk["1"], jerk


def test_forearm_points_aim_h1_forearms():
    """H1 has no hand link, so its robot file puts the SMPL wrists on the forearm as points.
    Before, only a weak elbow orientation aimed the forearm, and on the run both shoulder yaws
    sat at their limit in 93-100 % of the frames (measured); now in none of the frames
    (measured 0 %), and the walk's activity PCC is 0.86 (was 0.80)."""
    from adamorph.metrics import driving_joints
    from adamorph.motion.skeleton import JOINT_INDEX

    robot = get_robot("unitree_h1")
    wrists = [robot.mapped_smpl_joints.index(f"{side}_wrist") for side in ("left", "right")]
    assert np.all(robot.orientation_weights[wrists] == 0)
    # Position-only wrists: human activity counts the elbow rotations that move them, not the hands.
    chosen = driving_joints(robot, [])
    assert JOINT_INDEX["left_elbow"] in chosen and JOINT_INDEX["left_wrist"] not in chosen
    run = load_motion(RUN)
    targets = build_targets(run, robot)
    traj = TeacherSolver(robot).solve(targets)
    lo, hi = robot.joint_ranges.T
    for side in ("left", "right"):
        k = robot.joint_names.index(f"{side}_shoulder_yaw")
        at_limit = (traj.dof_pos[:, k] <= lo[k] + 0.02) | (traj.dof_pos[:, k] >= hi[k] - 0.02)
        assert at_limit.mean() < 0.2, (side, at_limit.mean())
    walk = load_motion(WALK_NORMAL)
    targets = build_targets(walk, robot)
    metrics = evaluate(walk, robot, TeacherSolver(robot).solve(targets), targets.planted_points(), check_self_collision=False)
    assert metrics["activity_pcc"] > 0.84, metrics["activity_pcc"]


def test_shoulder_half_width_moves_the_arm_targets(walk):
    """Atlas's robot file gives its shoulder half-width (0.336 m): in the rest pose each arm's
    targets move sideways so the shoulder target lands there, elbow and wrist with it, and
    nothing else moves. Without the key the arms keep the scaled human's width."""
    from dataclasses import replace

    from adamorph.motion.skeleton import JOINT_INDEX

    frames = 3
    standing = geo.axis_angle_to_matrix(np.array([np.pi / 2, 0, 0]))  # SMPL y-up -> world z-up
    rest = replace(walk, root_position=np.tile([0.0, 0.0, 0.95], (frames, 1)),
                   root_rotation=np.broadcast_to(standing, (frames, 3, 3)).copy(),
                   local_rotations=np.broadcast_to(np.eye(3), (frames, NUM_BODY_JOINTS - 1, 3, 3)).copy())
    atlas = get_robot("atlas")
    assert atlas.spec.shoulder_half_width_m == pytest.approx(0.336)
    wide = build_targets(rest, atlas).human_positions
    narrow = build_targets(rest, replace(atlas, spec=replace(atlas.spec, shoulder_half_width_m=None))).human_positions
    pelvis = wide[:, JOINT_INDEX["pelvis"]]
    # This standing pose turns SMPL about x only, so SMPL +x (left) stays world +x.
    np.testing.assert_allclose(wide[:, JOINT_INDEX["left_shoulder"], 0] - pelvis[:, 0], 0.336, atol=1e-9)
    np.testing.assert_allclose(wide[:, JOINT_INDEX["right_shoulder"], 0] - pelvis[:, 0], -0.336, atol=1e-9)
    arm_joints = [JOINT_INDEX[f"{s}_{j}"] for s in ("left", "right") for j in ("shoulder", "elbow", "wrist")]
    shift = wide[:, arm_joints] - narrow[:, arm_joints]
    np.testing.assert_allclose(shift[:, :3], shift[:, :1].repeat(3, axis=1), atol=1e-9)  # one shift per arm
    assert shift[0, 0, 0] > 0.1 and shift[0, 3, 0] < -0.1  # outwards, ~17 cm
    others = [j for j in range(NUM_BODY_JOINTS) if j not in arm_joints]
    np.testing.assert_allclose(wide[:, others], narrow[:, others], atol=1e-12)


def test_root_follows_the_human_root_speed_on_a_near_still_take():
    """Waving in place: the human pelvis moves ~2 cm/s, so the root-speed PCC measures whether
    the robot root keeps the human's small sways. Without the root velocity term (weight 0) the
    root drifted wherever the arms pulled it: TALOS scored 0.47, GR3 0.82; with the default
    weight 0.62 and 0.91, and the keypoint error is unchanged. (TALOS scored 0.89 before the
    Bandai upper arms were untwisted: its hanging left arm now turns in by 40 deg, as a relaxed
    human arm does, and the waving arm sways its torso more.)"""
    clip = load_motion(WAVE)
    for name, floor, gain in (("pal_talos", 0.55, 0.1), ("fourier_gr3", 0.85, 0.05)):
        robot = get_robot(name)
        targets = build_targets(clip, robot)
        scores = {}
        for weight in (0.0, TeacherConfig().root_velocity_weight):
            traj = TeacherSolver(robot, TeacherConfig(root_velocity_weight=weight)).solve(targets)
            scores[weight] = evaluate(clip, robot, traj, targets.planted_points(), check_self_collision=False)
        with_term, without = scores[TeacherConfig().root_velocity_weight], scores[0.0]
        assert with_term["root_speed_pcc"] > max(floor, without["root_speed_pcc"] + gain), (name, with_term, without)
        assert with_term["keypoint_error_mm"] < without["keypoint_error_mm"] + 1.0, name


def test_root_speed_is_measured_at_the_robot_pelvis(walk):
    """Booster T1's free joint sits on its trunk; the root-speed PCC's robot side is the point
    that tracks the human pelvis (on the Waist body), as the human side is the pelvis joint."""
    from adamorph.metrics import consistency_signals, robot_pelvis_positions, speed

    robot = get_robot("booster_t1")
    assert robot.tree.body_names[robot.tree.root_body] == "Trunk"
    targets = build_targets(walk, robot)
    traj = TeacherSolver(robot).solve(targets)
    pelvis = robot_pelvis_positions(robot, traj)
    m = robot.mapped_smpl_joints.index("pelvis")
    assert robot.tree.body_names[robot.map_body_ids[m]] == "Waist"
    pos, rot = robot.fk(traj.root_pos, traj.root_quat_wxyz, traj.dof_pos)
    np.testing.assert_allclose(pelvis, pos[:, m] + rot[:, m] @ robot.tracked_points[m], atol=1e-9)
    assert np.linalg.norm(pelvis - traj.root_pos, axis=1).min() > 0.05  # not the trunk origin
    np.testing.assert_allclose(consistency_signals(walk, robot, traj)["root_speed"][1], speed(pelvis, traj.fps))


@pytest.mark.parametrize(("clip_path", "name"), [(WAVE, "fourier_gr3"), (BYE, "pal_talos"), (RAISE_HANDS, "atlas")])
def test_reseeding_removes_ik_branch_jumps(clip_path, name):
    """Frames solved on their own land on different IK branches, and the coupled solve kept
    those jumps: without re-seeding GR3 on the wave, TALOS on the bye and Atlas raising both
    hands moved a joint at 23-36 rad/s (measured); with it at most 2.5-7.1, and keypoint error
    is no higher. (Atlas's proud walk, the case here before the orientation re-centring, no
    longer jumps.) (Apollo's and Atlas's jumps on the bye went with the arm rest offsets that asked
    for a twisted forearm.)"""
    clip = load_motion(clip_path)
    robot = get_robot(name)
    targets = build_targets(clip, robot)
    speeds, errors = {}, {}
    for reseed in (False, True):
        traj = TeacherSolver(robot, TeacherConfig(reseed_jumps=reseed)).solve(targets)
        speeds[reseed] = np.abs(np.diff(traj.dof_pos, axis=0)).max() * clip.fps
        errors[reseed] = traj.keypoint_error_m.mean()
    assert speeds[False] > 15.0, speeds  # the jump this test is about
    assert speeds[True] < 8.0, speeds
    assert errors[True] < errors[False] + 1e-3


def test_solve_goes_on_while_a_foot_is_in_the_ground():
    """The stopping tolerance is relative to the whole clip's cost, in which one frame's toe
    17.6 mm deep in the ground (GR1T2's walk, measured) is 0.03 %: the solve stopped there.
    It now goes on (up to max_sunk_factorisations) while a point is deeper than 4 mm. H1 on the
    proud walk: 12.6 mm without the rule, 1.1 mm with it (measured)."""
    from adamorph.metrics import foot_points_world

    robot = get_robot("unitree_h1")
    targets = build_targets(load_motion(WALK), robot)
    depth = {}
    targets = dataclasses.replace(targets, point_contacts=None)
    for guard in (False, True):
        # Without the orientation re-centring and the per-point contacts, and at the old
        # acceleration weight, each of whose solves of this clip stops with under 4 mm left
        # either way: the rule is tested where it acts.
        # The lift out of the ground after the solve is off: it would hide what the solve left.
        config = TeacherConfig(max_penetration=0.004 if guard else np.inf, recentre_orientations=False,
                               acceleration_weight=0.1, lift_out_of_ground=False)
        depth[guard] = -foot_points_world(robot, TeacherSolver(robot, config).solve(targets))[..., 2].min()
    assert depth[False] > 0.010, depth  # the stop this test is about
    assert depth[True] < 0.004, depth


def test_lift_out_of_ground_covers_every_sunk_frame_smoothly():
    """Each frame gets at least its own depth, frames far from a sunk one get nothing, and the
    lift fades out over LIFT_BLEND_S instead of stepping."""
    from adamorph.teacher.solver import LIFT_BLEND_S, lift_out_of_ground

    lowest = np.full(60, 0.02)
    lowest[10], lowest[11], lowest[40] = -0.006, -0.005, -0.001
    lowest[30] = 0.0  # touching is not sunk
    lift = lift_out_of_ground(lowest, 30.0)
    assert np.all(lift >= np.maximum(-lowest, 0.0) - 1e-15)
    sigma = LIFT_BLEND_S / 2.0 * 30.0  # frames
    bump = lambda frames: np.exp(-0.5 * (frames / sigma) ** 2)
    # The maximum of the bumps, not their sum: frame 12 takes frame 11's, the larger there.
    np.testing.assert_allclose(lift[[10, 11, 12, 40]], [0.006, 0.005, 0.005 * bump(1), 0.001])
    assert lift[25] == 0.0 and lift[0] < 1e-6 and lift[59] == 0.0
    assert np.abs(np.diff(lift)).max() < 0.6 * 0.006  # no full-depth step between frames
    assert LIFT_BLEND_S > 0 and not lift_out_of_ground(np.full(5, 0.01), 30.0).any()


def test_no_foot_point_ends_below_the_ground():
    """Berkeley Humanoid's run (forefoot strike): an ankle pitch limit keeps the planted toe from
    coming level, and the solve left it 6.7 mm deep (measured). The root is now raised by the
    depth left, blended over neighbouring frames: no point below the ground, the rest of the
    trajectory as solved."""
    from adamorph.metrics import foot_points_world

    robot = get_robot("berkeley_humanoid")
    run = load_motion(RUN)
    targets = build_targets(run, robot)
    trajs = {lift: TeacherSolver(robot, TeacherConfig(lift_out_of_ground=lift)).solve(targets) for lift in (False, True)}
    depth = {lift: -foot_points_world(robot, traj)[..., 2].min() for lift, traj in trajs.items()}
    assert depth[False] > 0.004, depth  # the case this test is about
    assert depth[True] <= 1e-9, depth
    np.testing.assert_array_equal(trajs[True].dof_pos, trajs[False].dof_pos)
    rise = trajs[True].root_pos[:, 2] - trajs[False].root_pos[:, 2]
    assert rise.min() >= 0.0 and rise.max() <= depth[False] + 1e-9
    np.testing.assert_array_equal(trajs[True].root_pos[:, :2], trajs[False].root_pos[:, :2])


@pytest.mark.parametrize("name", ["unitree_g1", "booster_t1", "fourier_gr2", "apptronik_apollo", "atlas"])
def test_foot_roll_metric_is_the_sole_roll(name):
    """0 in the default posture (feet flat); a root rolled about the heel-toe axis by 10 deg
    rolls both soles by 10 deg (signed by the sole's left axis)."""
    from adamorph.metrics import foot_roll_deg
    from adamorph.robots.trajectory import RobotTrajectory

    robot = get_robot(name)
    forward = robot.sole_frames[0][:, 0]
    _, rot = robot.fk(np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), robot.default_dof_pos[None], all_bodies=True)
    axis = rot[0, robot.foot_body_ids[0]] @ forward  # the left sole's heel-toe axis in the world
    tilt = geo.axis_angle_to_matrix(np.radians(10.0) * axis)
    quats = geo.matrix_to_quat_wxyz(np.stack([np.eye(3), tilt]))
    traj = RobotTrajectory(robot=name, fps=30.0, root_pos=np.zeros((2, 3)), root_quat_wxyz=quats,
                           dof_pos=np.tile(robot.default_dof_pos, (2, 1)), joint_names=robot.joint_names,
                           joint_range=robot.joint_ranges, keypoint_error_m=np.zeros(2), source="test")
    roll = foot_roll_deg(robot, traj)
    np.testing.assert_allclose(roll[0], 0.0, atol=1e-6)
    np.testing.assert_allclose(np.abs(roll[1, 0]), 10.0, atol=1e-6)


def test_planted_feet_stand_level(walk, monkeypatch):
    """The human ankle frame rolls (Bandai's right ankle ~7 deg when standing) and the toe/heel
    points, on the sole's centre line, do not hold the roll: robots stood on one edge of the sole
    (median |roll| while planted 3.9-6.6 deg on this walk, measured). The foot targets are now
    levelled about the heel-toe axis while planted. With the feet re-centred by the swing of
    their offset only, G1 here (measured): 2.1 deg without the levelling, 0.6 with it."""
    from adamorph.teacher import solver as solver_module
    from adamorph.teacher import targets as targets_module

    robot = get_robot("unitree_g1")
    rolls = {}
    for level in (True, False):
        if not level:  # neither in the targets nor again after the solver's re-centring
            monkeypatch.setattr(targets_module, "level_planted_feet", lambda *args: None)
            monkeypatch.setattr(solver_module, "level_planted_feet", lambda *args: None)
        targets = targets_module.build_targets(walk, robot)
        traj = TeacherSolver(robot).solve(targets)
        rolls[level] = evaluate(walk, robot, traj, targets.planted_points(), check_self_collision=False)["planted_roll_deg"]
    assert rolls[False] > 1.5, rolls
    assert rolls[True] < 1.0, rolls


@pytest.mark.parametrize("name", ["berkeley_humanoid", "fourier_gr1t2"])
def test_thigh_and_shank_take_the_robots_lengths(name):
    """The scaled human's hip->knee and knee->ankle bones measure the robot's distances between
    its tracked points (default posture); the rest of the leg keeps the leg factor."""
    from adamorph.motion.skeleton import JOINT_INDEX

    robot = get_robot(name)
    clip = load_motion(WALK_NORMAL)
    targets = build_targets(clip, robot)
    pos, rot = robot.fk(np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), robot.default_dof_pos[None])
    points = pos[0] + np.einsum("mij,mj->mi", rot[0], robot.tracked_points)
    mapped = list(robot.mapped_smpl_joints)
    for side in ("left", "right"):
        for parent, child in (("hip", "knee"), ("knee", "ankle")):
            a, b = f"{side}_{parent}", f"{side}_{child}"
            human = np.linalg.norm(targets.human_positions[:, JOINT_INDEX[b]] - targets.human_positions[:, JOINT_INDEX[a]], axis=1)
            np.testing.assert_allclose(human, np.linalg.norm(points[mapped.index(b)] - points[mapped.index(a)]), rtol=1e-9)
        foot = np.linalg.norm(targets.human_positions[:, JOINT_INDEX[f"{side}_foot"]]
                              - targets.human_positions[:, JOINT_INDEX[f"{side}_ankle"]], axis=1)
        np.testing.assert_allclose(foot, targets.segment_scale["legs"] * np.linalg.norm(clip.rest_offsets[JOINT_INDEX[f"{side}_foot"]]), rtol=1e-9)


def test_recentred_targets_have_no_mean_offset_from_the_start():
    """_recentred turns each orientation target by the clip's mean offset from the start's links,
    so that offset's chordal mean is the identity afterwards (foot bodies: before their planted
    frames are levelled again); positions are untouched."""
    robot = get_robot("unitree_g1")
    targets = build_targets(load_motion(WALK_NORMAL), robot)
    solver = TeacherSolver(robot)
    p, rot, q = solver._initial_state(targets)
    p, rot, q, _ = solver._per_frame_start(targets, p, rot, q)
    _, links = robot.fk(p, geo.matrix_to_quat_wxyz(rot), q)
    before = geo.chordal_mean(np.swapaxes(targets.rotations, -1, -2) @ links)
    assert np.degrees(geo.geodesic_angle(before, np.eye(3))).max() > 10.0  # there is an offset to remove
    recentred = solver._recentred(targets, p, rot, q)
    after = geo.chordal_mean(np.swapaxes(recentred.rotations, -1, -2) @ links)
    feet = np.isin(robot.map_body_ids, robot.foot_body_ids)  # levelled again while planted
    assert feet.any() and not feet.all()
    np.testing.assert_allclose(after[~feet], np.broadcast_to(np.eye(3), after[~feet].shape), atol=1e-9)
    assert recentred.positions is targets.positions
    assert np.abs(targets.rotations - build_targets(load_motion(WALK_NORMAL), robot).rotations).max() == 0  # input kept


@pytest.mark.parametrize("name", ["unitree_g1", "fourier_gr1t2"])
def test_recentring_raises_activity_pcc_on_the_wave(name):
    """Measured on the shipped wave clip: activity PCC G1 0.69 -> 0.88, GR1T2 0.49 -> 0.67 with
    the re-centred targets (and the upper body's doubled weight), keypoint error +2.4 / -0.3 mm.
    At the acceleration weight of 0.05 (latest): G1 0.77 -> 0.90, GR1T2 0.58 -> 0.75, keypoint
    error +2.0 / -0.3 mm."""
    clip = load_motion(WAVE)
    robot = get_robot(name)
    targets = build_targets(clip, robot)
    result = {}
    for recentre in (False, True):
        traj = TeacherSolver(robot, TeacherConfig(recentre_orientations=recentre)).solve(targets)
        result[recentre] = evaluate(clip, robot, traj, targets.planted_points(), check_self_collision=False)
    assert result[True]["activity_pcc"] > result[False]["activity_pcc"] + 0.1, result
    assert result[True]["activity_pcc"] > 0.62, result
    assert result[True]["keypoint_error_mm"] < result[False]["keypoint_error_mm"] + 3.0, result


def test_recentred_feet_stay_level_while_planted(monkeypatch):
    """Re-centring turns the foot targets by the start's mean offset, roll included, which undid
    the levelling of planted soles; the recentred targets are levelled again. Apollo on the
    wave (measured): planted roll 1.5 deg, 9.6 without the second levelling, 3.9 without
    re-centring. Since the feet are re-centred by the swing of their offset only (their
    heading stays the human's), the offset rolls them less: 0.52 deg, 1.67 without the second
    levelling (measured)."""
    import adamorph.teacher.solver as solver_module

    clip = load_motion(WAVE)
    robot = get_robot("apptronik_apollo")
    targets = build_targets(clip, robot)
    roll = {}
    for relevel in (True, False):
        if not relevel:
            monkeypatch.setattr(solver_module, "level_planted_feet", lambda *args, **kwargs: None)
        traj = TeacherSolver(robot).solve(targets)
        roll[relevel] = evaluate(clip, robot, traj, targets.planted_points(), check_self_collision=False)["planted_roll_deg"]
    assert roll[True] < 1.0 and roll[False] > 2.0 * roll[True], roll


def test_point_contacts_roll_from_heel_to_toe(walk):
    """Per-point contacts of a real walk: within every stance the heel leaves the ground before
    the toe (push-off), a point is planted only while its foot is, and every planted foot frame
    holds at least one point."""
    from adamorph.teacher.contacts import detect_contacts

    _, positions = walk.global_joints()
    feet, points = detect_contacts(positions, walk.fps)
    np.testing.assert_array_equal(points.reshape(-1, 2, 2).any(axis=2), feet)
    heel_first = []
    for side in range(2):
        toe, heel = points[:, 2 * side], points[:, 2 * side + 1]
        edges = np.diff(np.r_[0, feet[:, side].astype(int), 0])
        for start, end in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            if end < len(feet) and heel[start:end].any():  # a stance that ends inside the clip
                heel_first.append(np.flatnonzero(heel[start:end]).max() < np.flatnonzero(toe[start:end]).max())
    assert len(heel_first) >= 15 and all(heel_first), heel_first


def test_heel_rises_while_only_the_toe_is_planted(walk):
    """With both points of a planted foot held down, the sole stayed flat until the toe left and
    the leg then snapped through. Per-point contacts free the heel at push-off. G1 on the shipped
    walk, median heel height over the toe-only frames: 16 mm held per foot, 46 mm per point
    (measured); jerk p95 405 -> 301 rad/s^3."""
    from adamorph.metrics import foot_points_world

    robot = get_robot("unitree_g1")
    targets = build_targets(walk, robot)
    toe_only = targets.point_contacts[:, [0, 2]] & ~targets.point_contacts[:, [1, 3]]
    assert toe_only.sum() > 40  # the walk's push-offs
    heel, jerk = {}, {}
    for per_point in (False, True):
        solve_targets = targets if per_point else dataclasses.replace(targets, point_contacts=None)
        traj = TeacherSolver(robot).solve(solve_targets)
        heel[per_point] = np.median(foot_points_world(robot, traj)[..., 2][:, [1, 3]][toe_only])
        jerk[per_point] = evaluate(walk, robot, traj, targets.planted_points(), check_self_collision=False)["jerk_p95_radps3"]
    assert heel[False] < 0.025 and heel[True] > 0.035, heel
    assert jerk[True] < 0.85 * jerk[False], jerk


def test_skating_metric_counts_only_planted_points(walk):
    """``evaluate`` with per-point contacts (T, 4) measures the horizontal speed of the points
    planted in both frames only; per-foot contacts (T, 2) stand for both points of each foot.
    Planted height and roll stay per foot."""
    from adamorph.metrics import foot_points_world

    robot = get_robot("unitree_g1")
    targets = build_targets(walk, robot)
    traj = TeacherSolver(robot).solve(targets)
    points = targets.point_contacts
    by_point = evaluate(walk, robot, traj, points, check_self_collision=False)
    by_foot = evaluate(walk, robot, traj, targets.contacts, check_self_collision=False)
    feet = foot_points_world(robot, traj)
    slide = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1) * walk.fps
    assert by_point["foot_skate_mps"] == pytest.approx(slide[points[1:] & points[:-1]].mean(), rel=1e-12)
    held = np.repeat(targets.contacts, 2, axis=1)
    assert by_foot["foot_skate_mps"] == pytest.approx(slide[held[1:] & held[:-1]].mean(), rel=1e-12)
    assert by_point["foot_skate_mps"] < by_foot["foot_skate_mps"]  # rising heels are not sliding
    for key in ("planted_height_mm", "planted_roll_deg"):
        assert by_point[key] == by_foot[key]


def _toe_in_deg(robot, traj, clip, contacts) -> np.ndarray:
    """Per planted foot frame: how far (deg) the robot sole's heel -> toe axis points inward of
    the human's foot bone (ankle -> foot joint), in the horizontal plane."""
    from adamorph.motion.skeleton import JOINT_INDEX

    _, rot = robot.fk(traj.root_pos, traj.root_quat_wxyz, traj.dof_pos, all_bodies=True)
    _, human = clip.global_joints()
    out = []
    for side, name in enumerate(("left", "right")):
        sole = rot[:, robot.foot_body_ids[side]] @ robot.sole_frames[side][:, 0]
        bone = human[:, JOINT_INDEX[f"{name}_foot"]] - human[:, JOINT_INDEX[f"{name}_ankle"]]
        turn = np.angle(np.exp(1j * (np.arctan2(sole[:, 1], sole[:, 0]) - np.arctan2(bone[:, 1], bone[:, 0]))))
        out.append(np.degrees(turn if side else -turn)[contacts[:, side]])  # inward: left foot turns right
    return np.concatenate(out)


def test_foot_heading_targets_follow_the_human_foot_bones(walk):
    """head_feet_along_human_feet turns each foot target by one angle about its sole normal, so
    that over the planted frames the sole axis has on average the human foot bone's heading:
    targets turned off by a constant 0.4 rad come back; tilts never change."""
    from adamorph.motion.skeleton import JOINT_INDEX
    from adamorph.teacher.targets import head_feet_along_human_feet

    robot = get_robot("booster_t1")
    targets = build_targets(walk, robot)
    _, human = walk.global_joints()
    turned = targets.rotations.copy()
    for side in range(2):
        m = int(np.flatnonzero(robot.map_body_ids == robot.foot_body_ids[side])[0])
        turned[:, m] = turned[:, m] @ geo.axis_angle_to_matrix(robot.sole_frames[side][:, 2] * 0.4)
        def mean_turn(rotations):
            sole = rotations[:, m] @ robot.sole_frames[side][:, 0]
            name = ("left", "right")[side]
            bone = human[:, JOINT_INDEX[f"{name}_foot"]] - human[:, JOINT_INDEX[f"{name}_ankle"]]
            turn = np.arctan2(bone[:, 1], bone[:, 0]) - np.arctan2(sole[:, 1], sole[:, 0])
            return np.angle(np.exp(1j * turn[targets.contacts[:, side]]).mean())
        assert abs(mean_turn(targets.rotations)) < 0.05 and abs(mean_turn(turned)) > 0.3
        rotations = turned.copy()
        head_feet_along_human_feet(rotations, robot, human, targets.contacts)
        assert abs(mean_turn(rotations)) < 0.03  # one twist about a tilted sole normal turns the heading a little less
        change = np.swapaxes(turned[:, m], -1, -2) @ rotations[:, m]  # one turn about the sole normal
        np.testing.assert_allclose(change, np.broadcast_to(change[0], change.shape), atol=1e-9)
        np.testing.assert_allclose(change[0] @ robot.sole_frames[side][:, 2], robot.sole_frames[side][:, 2], atol=1e-12)
        feet = np.isin(robot.map_body_ids, robot.foot_body_ids)
        np.testing.assert_array_equal(rotations[:, ~feet], turned[:, ~feet])


@pytest.mark.parametrize("name", ["unitree_g1", "booster_t1", "robotis_op3"])
def test_planted_feet_point_where_the_human_feet_point(walk, name, monkeypatch):
    """Bandai's rest skeleton has its feet turned 18-22 deg out, and the robot files' rest offsets
    assume feet straight ahead: every robot toed in by 14-22 deg against the human's feet on
    this walk (measured). Median toe-in now (measured): G1 4.3, T1 5.3, OP3 1.6 deg; without
    the heading targets (``head_feet_along_human_feet``) 16-21."""
    import adamorph.teacher.targets as targets_module

    robot = get_robot(name)
    toe_in = {}
    for heading in (True, False):
        if not heading:
            monkeypatch.setattr(targets_module, "head_feet_along_human_feet", lambda *args: None)  # noqa: E731
        targets = build_targets(walk, robot)
        toe_in[heading] = np.median(_toe_in_deg(robot, TeacherSolver(robot).solve(targets), walk, targets.contacts))
    assert toe_in[True] < 7.0 and toe_in[False] > 12.0, toe_in
