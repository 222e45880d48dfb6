import numpy as np

from adamorph import geometry as geo
from adamorph.motion.features import compute_features, dead_reckon


def test_dead_reckoning_reproduces_a_10s_real_clip(walk_clip):
    assert walk_clip.duration_s >= 10.0
    feats = compute_features(walk_clip.root_position, walk_clip.root_rotation, walk_clip.local_rotations,
                             walk_clip.fps)
    pos, rot = dead_reckon(feats.linear_velocity, feats.angular_velocity, walk_clip.fps,
                           walk_clip.root_position[0], walk_clip.root_rotation[0])
    assert np.linalg.norm(pos - walk_clip.root_position, axis=1).max() < 1e-3  # 1 mm
    assert np.degrees(geo.geodesic_angle(rot, walk_clip.root_rotation)).max() < 0.1  # 0.1 deg
    # and the recovered joint articulation is the input's
    np.testing.assert_allclose(geo.rot6d_to_matrix(feats.joint_rot6d), walk_clip.local_rotations, atol=1e-12)


def test_feature_definitions_on_a_known_motion():
    fps = 30.0
    t = np.arange(60) / fps
    yaw = 0.5 * t  # 0.5 rad/s about world z
    rot = geo.axis_angle_to_matrix(np.stack([0 * t, 0 * t, yaw], axis=1))
    pos = np.stack([np.cos(yaw), np.sin(yaw), 0 * t], axis=1)  # unit circle, heading along x-axis of R
    feats = compute_features(pos, rot, np.broadcast_to(np.eye(3), (60, 21, 3, 3)), fps)
    np.testing.assert_allclose(feats.angular_velocity[1:], np.tile([0, 0, 0.5], (59, 1)), atol=1e-9)
    np.testing.assert_allclose(feats.projected_gravity, np.tile([0, 0, -1.0], (60, 1)), atol=1e-12)
    speed = np.linalg.norm(feats.linear_velocity, axis=1)
    np.testing.assert_allclose(speed[1:], 2 * np.sin(0.5 / fps / 2) * fps, rtol=1e-9)  # chord / dt
    np.testing.assert_allclose(feats.linear_velocity[0], feats.linear_velocity[1])  # documented first frame
    assert feats.as_array().shape == (60, 9 + 21 * 6)
