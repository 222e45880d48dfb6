import numpy as np
from scipy.spatial.transform import Rotation

from adamorph import geometry as geo


def random_rotations(n, seed=0):
    return Rotation.random(n, random_state=seed).as_matrix()


def test_rot6d_round_trip_and_layout():
    mats = random_rotations(500)
    six = geo.matrix_to_rot6d(mats)
    assert six.shape == (500, 6)
    np.testing.assert_allclose(six[:, :3], mats[:, :, 0])  # column 0 first (Zhou et al.)
    np.testing.assert_allclose(six[:, 3:], mats[:, :, 1])
    np.testing.assert_allclose(geo.rot6d_to_matrix(six), mats, atol=1e-12)


def test_gram_schmidt_projects_noisy_6d_onto_so3():
    six = geo.matrix_to_rot6d(random_rotations(100)) + np.random.default_rng(1).normal(0, 0.05, (100, 6))
    mats = geo.rot6d_to_matrix(six)
    np.testing.assert_allclose(mats @ np.swapaxes(mats, -1, -2), np.broadcast_to(np.eye(3), mats.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(mats), 1.0, atol=1e-12)


def test_quaternion_orders_are_named_and_distinct():
    mats = random_rotations(50, seed=3)
    xyzw = geo.matrix_to_quat_xyzw(mats)
    wxyz = geo.matrix_to_quat_wxyz(mats)
    np.testing.assert_allclose(wxyz[:, 0], xyzw[:, 3])
    np.testing.assert_allclose(geo.quat_wxyz_to_matrix(wxyz), mats, atol=1e-12)
    np.testing.assert_allclose(geo.quat_xyzw_to_matrix(xyzw), mats, atol=1e-12)
    # 90 deg about z: MuJoCo order puts w first.
    quarter = geo.axis_angle_to_matrix(np.array([0, 0, np.pi / 2]))
    np.testing.assert_allclose(geo.matrix_to_quat_wxyz(quarter), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)


def test_exp_log_inverse_and_geodesic():
    vec = np.random.default_rng(2).normal(size=(200, 3))
    vec *= (np.pi * 0.95 / np.maximum(np.linalg.norm(vec, axis=1), np.pi))[:, None]
    np.testing.assert_allclose(geo.so3_log(geo.so3_exp(vec)), vec, atol=1e-10)
    angle = geo.geodesic_angle(np.eye(3), geo.so3_exp(vec))
    np.testing.assert_allclose(angle, np.linalg.norm(vec, axis=1), atol=1e-7)


def test_bvh_euler_is_intrinsic_in_channel_order():
    angles = np.array([30.0, 45.0, 60.0])  # Zrotation Xrotation Yrotation
    expected = (geo.axis_angle_to_matrix(np.radians([0, 0, 30])) @ geo.axis_angle_to_matrix(np.radians([45, 0, 0]))
                @ geo.axis_angle_to_matrix(np.radians([0, 60, 0])))
    np.testing.assert_allclose(geo.euler_to_matrix(angles, "ZXY"), expected, atol=1e-12)


def test_swing_and_wahba():
    src = np.array([0.0, -1.0, 0.0])
    dst = np.array([1.0, 0.0, 0.0])
    swing = geo.rotation_between(src, dst)
    np.testing.assert_allclose(swing @ src, dst, atol=1e-12)
    np.testing.assert_allclose(geo.rotation_between(src, -src) @ src, -src, atol=1e-12)
    truth = random_rotations(1, seed=9)[0]
    dirs = np.random.default_rng(4).normal(size=(4, 3))
    np.testing.assert_allclose(geo.wahba(dirs, dirs @ truth.T), truth, atol=1e-10)


def test_slerp_resample_120_to_30_of_a_rotation_ramp():
    # A constant-rate spin about a fixed axis: 120 Hz samples, 90 deg/s.
    times_120 = np.arange(121) / 120.0
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    ramp = geo.axis_angle_to_matrix(np.outer(np.radians(90.0) * times_120, axis))
    times_30 = np.arange(31) / 30.0
    out = geo.slerp_resample(ramp, times_120, times_30)
    expected = geo.axis_angle_to_matrix(np.outer(np.radians(90.0) * times_30, axis))
    np.testing.assert_allclose(out, expected, atol=1e-12)
    # Off-grid times interpolate along the geodesic (not by picking neighbours).
    mid = geo.slerp_resample(ramp, times_120, np.array([1.0 / 240.0]))[0]
    np.testing.assert_allclose(mid, geo.axis_angle_to_matrix(np.radians(90.0) / 240.0 * axis), atol=1e-12)


def test_euler_matches_scipy_for_every_order():
    angles = np.random.default_rng(7).uniform(-180, 180, (100, 3))
    for order in ("ZXY", "XYZ", "YZX", "ZYX", "XZY", "YXZ"):
        expected = Rotation.from_euler(order, angles, degrees=True).as_matrix()
        np.testing.assert_allclose(geo.euler_to_matrix(angles, order), expected, atol=1e-13)


def test_chordal_mean_is_the_nearest_rotation_to_the_sum():
    rng = np.random.default_rng(3)
    centre = Rotation.random(random_state=4)
    spread = Rotation.from_rotvec(rng.normal(scale=0.2, size=(2, 50, 3)))
    mats = (centre * spread).as_matrix().reshape(2, 50, 3, 3)  # two batches
    mean = geo.chordal_mean(mats, axis=1)
    assert mean.shape == (2, 3, 3)
    np.testing.assert_allclose(mean @ np.swapaxes(mean, -1, -2), np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(mean), 1.0)
    for b in range(2):
        # SciPy's quaternion mean: a different (quaternion chordal) criterion, equal to within
        # a fraction of a degree for a 0.2 rad spread.
        scipy_mean = Rotation.from_matrix(mats[b]).mean().as_matrix()
        assert np.degrees(geo.geodesic_angle(mean[b], scipy_mean)) < 0.5
        # and it is the minimiser: any small turn away raises the summed squared distance
        cost = lambda r: ((mats[b] - r) ** 2).sum()
        for turn in Rotation.from_rotvec(rng.normal(scale=0.01, size=(5, 3))).as_matrix():
            assert cost(mean[b]) < cost(turn @ mean[b])
    np.testing.assert_allclose(geo.chordal_mean(np.stack([centre.as_matrix()] * 3)), centre.as_matrix(), atol=1e-12)
