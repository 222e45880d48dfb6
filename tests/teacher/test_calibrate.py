import numpy as np

from adamorph.motion.load import load_motion
from adamorph.robots.registry import get_robot
from adamorph.teacher import TeacherSolver, build_targets
from adamorph.teacher.calibrate import calibrate_points, onto_knee_axes, write_points
from adamorph.robots.spec import parse_robot_file
from tests.conftest import RUN, WAVE, WALK_NORMAL


def test_calibration_helps_on_a_held_out_clip():
    robot = get_robot("booster_t1")
    zero = np.zeros_like(robot.tracked_points)
    calibrated, history = calibrate_points(robot, [load_motion(WALK_NORMAL), load_motion(WAVE)], rounds=2,
                                           initial_points=zero)
    assert history[-1] < 0.6 * history[0]
    targets = build_targets(load_motion(RUN), robot)  # not used for calibration
    before = TeacherSolver(robot, tracked_points=zero).solve(targets).keypoint_error_m.mean()
    after = TeacherSolver(robot, tracked_points=calibrated).solve(targets).keypoint_error_m.mean()
    assert after < 0.7 * before
    assert np.linalg.norm(calibrated, axis=1).max() <= 0.30 + 1e-9
    knees = [robot.mapped_smpl_joints.index(j) for j in ("left_knee", "right_knee")]
    np.testing.assert_allclose(onto_knee_axes(robot, calibrated), calibrated, atol=1e-12)  # moved along the axis only
    assert np.abs(calibrated[knees] - zero[knees]).max() > 1e-3  # ... but moved


def test_write_points_round_trips(tmp_path):
    robot = get_robot("unitree_h1")
    copy = tmp_path / "unitree_h1.toml"
    copy.write_text(robot.spec.source.read_text())
    points = np.arange(len(robot.mapped_smpl_joints) * 3).reshape(-1, 3) * 0.001
    write_points(copy, robot.mapped_smpl_joints, points)
    spec = parse_robot_file(copy)
    np.testing.assert_allclose([t.point_m for t in spec.body_map], points, atol=1e-4)
    assert [t.body for t in spec.body_map] == [t.body for t in robot.spec.body_map]
