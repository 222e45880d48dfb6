"""BVH capture -> SMPL on real Bandai Namco clips: known answers."""

import numpy as np
import pytest

from adamorph import geometry as geo
from adamorph.motion.bvh import read_bvh
from adamorph.motion.capture import UP_TO_WORLD, CaptureAligner, bvh_to_clip
from adamorph.motion.features import compute_features
from adamorph.motion.joint_maps import JointMapError, load_joint_map, select_joint_map
from adamorph.motion.load import LoadOptions, load_motion
from adamorph.motion.skeleton import JOINT_INDEX, load_embedded_body_model
from tests.conftest import BYE, RAISE_HANDS, RUN, WALK, WALK_NORMAL, WAVE


def features_of(clip):
    return compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)


def test_bandai_map_is_detected_and_spine2_reported(walk_clip):
    assert walk_clip.missing_joints == ["spine2"]
    assert walk_clip.source_format == "bvh" and walk_clip.fps == 30.0
    np.testing.assert_allclose(walk_clip.local_rotations[:, JOINT_INDEX["spine2"] - 1],
                               np.broadcast_to(np.eye(3), (walk_clip.num_frames, 3, 3)))


def test_walk_speed_gravity_and_up():
    feats = features_of(load_motion(WALK_NORMAL))
    np.testing.assert_allclose(np.linalg.norm(feats.projected_gravity, axis=1), 1.0, atol=1e-12)
    forward = feats.linear_velocity[:, 2]  # SMPL pelvis frame: +z is forward
    assert 0.8 <= np.median(forward) <= 2.0
    assert np.median(feats.projected_gravity[:, 1]) < -0.95  # upright: gravity along -y (body)


def test_run_is_faster_than_walk():
    run, walk = features_of(load_motion(RUN)), features_of(load_motion(WALK_NORMAL))
    assert np.median(run.linear_velocity[:, 2]) > 1.5 * np.median(walk.linear_velocity[:, 2])


def test_body_model_joints_follow_the_capture():
    """SMPL FK with our rotations puts every limb joint near the capture's (bone lengths differ)."""
    motion = read_bvh(WALK)
    joint_map = select_joint_map(motion.skeleton.names, str(WALK))
    clip = bvh_to_clip(motion, joint_map, load_embedded_body_model())
    _, smpl_pos = clip.global_joints()
    _, cap_pos = motion.forward_kinematics()
    aligner = CaptureAligner(motion, joint_map)
    for name in ("left_knee", "right_ankle", "left_elbow", "right_wrist", "left_foot"):
        capture = cap_pos[:, aligner.capture_of[JOINT_INDEX[name]]] @ UP_TO_WORLD["y"].T * 0.01
        # Rigs place shoulders differently from SMPL (see capture.SHAPE_PAIRS): < 9 cm on average.
        assert np.linalg.norm(smpl_pos[:, JOINT_INDEX[name]] - capture, axis=1).mean() < 0.09, name
    # Feet touch the ground (lowest foot joint over the clip at the capture's toe height).
    assert abs(smpl_pos[:, [JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"]], 2].min()
               - cap_pos[:, [motion.skeleton.index("Toes_L"), motion.skeleton.index("Toes_R")], 1].min() * 0.01) < 1e-9


def test_knee_is_a_hinge_about_smpl_x(walk_clip):
    knee = geo.matrix_to_axis_angle(walk_clip.local_rotations[:, JOINT_INDEX["left_knee"] - 1])
    # Flexion varies about the lateral axis; the other components stay near a constant offset.
    assert knee[:, 0].std() > 4 * knee[:, 1:].std(axis=0).max()


def test_wave_moves_the_right_arm_most():
    clip = load_motion(WAVE)
    speed = {name: np.abs(np.diff(clip.local_rotations[:, JOINT_INDEX[name] - 1], axis=0)).sum()
             for name in ("right_elbow", "left_elbow", "right_shoulder", "left_shoulder")}
    assert speed["right_elbow"] > 2 * speed["left_elbow"]
    assert speed["right_shoulder"] > 2 * speed["left_shoulder"]


def test_standing_pose_is_near_smpl_rest_except_arms():
    clip = load_motion(BYE)
    first = geo.matrix_to_axis_angle(clip.local_rotations[0])
    angles = np.degrees(np.linalg.norm(first, axis=1))
    for name in ("left_knee", "right_knee", "spine1", "neck"):
        assert angles[JOINT_INDEX[name] - 1] < 25, name
    # Arms hang down: collar + shoulder together are ~60-90 deg away from the T-pose.
    for side in ("left", "right"):
        arm = clip.local_rotations[0, JOINT_INDEX[f"{side}_collar"] - 1] @ clip.local_rotations[0, JOINT_INDEX[f"{side}_shoulder"] - 1]
        assert 55 < np.degrees(geo.geodesic_angle(np.eye(3), arm)) < 100, side


def _thigh_twist_deg(clip, side: str) -> float:
    """Median twist (deg) of a hip's local rotation about the thigh's rest direction (SMPL -y)."""
    quat_xyzw = geo.matrix_to_quat_wxyz(clip.local_rotations[:, JOINT_INDEX[f"{side}_hip"] - 1])[:, [1, 2, 3, 0]]
    twist = 2 * np.arctan2(-quat_xyzw[:, 1], quat_xyzw[:, 3])
    return float(np.degrees(np.median((twist + np.pi) % (2 * np.pi) - np.pi)))


@pytest.mark.parametrize("path", [WALK, WALK_NORMAL, RUN, WAVE, RAISE_HANDS])
def test_bandai_thighs_twist_as_mirror_images(path):
    """The joint map's reference (one actor's standing frame) had the right thigh turned ~25 deg:
    over 61 clips of both datasets the right hip's twist median was 28.6 deg and the left's -3.5,
    while the feet point symmetrically (toes out 8-9 deg each). On these clips the left + right
    twist was 18-30 deg before the correction and is 0-8 now."""
    clip = load_motion(path)
    assert abs(_thigh_twist_deg(clip, "left") + _thigh_twist_deg(clip, "right")) < 12.0


def _elbow_flexion_direction_deg(clip, side: str) -> float:
    """Direction (deg from SMPL's y) in which the elbow's local rotation vectors vary: the axis
    its flexion turns about, seen in the plane across the forearm (its twist left out)."""
    vectors = geo.matrix_to_axis_angle(clip.local_rotations[:, JOINT_INDEX[f"{side}_elbow"] - 1])[:, 1:]
    vectors = vectors - vectors.mean(axis=0)
    _, axes = np.linalg.eigh(vectors.T @ vectors)
    angle = np.degrees(np.arctan2(axes[1, -1], axes[0, -1]))
    return float((angle + 90.0) % 180.0 - 90.0)


@pytest.mark.parametrize("path", [WALK_NORMAL, RUN])
def test_bandai_elbows_flex_about_smpl_vertical(path):
    """SMPL's T-pose has the elbow crease forward, so an elbow flexes about its local y. The
    reference pose's upper arms were turned in (the actor stood relaxed): the flexion axis lay
    22-40 deg off y on these clips (left more than right), so every robot's upper arm was asked
    for a twist its elbow then had to undo. Now within 5 deg."""
    clip = load_motion(path)
    for side in ("left", "right"):
        assert abs(_elbow_flexion_direction_deg(clip, side)) < 10.0, side


@pytest.mark.parametrize("path", [WALK_NORMAL, RUN])
def test_bandai_knees_flex_about_smpl_lateral_axis(path):
    """A knee flexes about SMPL's x (lateral). With the reference pose's thigh twist the axis lay
    8.3-10.0 deg off x on these clips (mirror images left and right); now within 2.5 deg."""
    clip = load_motion(path)
    for side in ("left", "right"):
        vectors = geo.matrix_to_axis_angle(clip.local_rotations[:, JOINT_INDEX[f"{side}_knee"] - 1])[:, [0, 2]]
        vectors = vectors - vectors.mean(axis=0)
        _, axes = np.linalg.eigh(vectors.T @ vectors)
        angle = (np.degrees(np.arctan2(axes[1, -1], axes[0, -1])) + 90.0) % 180.0 - 90.0
        assert abs(angle) < 4.0, (side, angle)


@pytest.mark.parametrize("path", [WALK_NORMAL, RUN, WAVE, RAISE_HANDS])
def test_uncaptured_bandai_hands_follow_the_forearm(path):
    """503 of 507 sampled Bandai files hold the hand's twist channel constant (5.3 / 5.4 deg): the
    hands were not captured. The reference took 45.3 / 35.8 deg from a take that captured them,
    so these wrists carried a constant -38 / -27 deg twist; now their median is within 3 deg."""
    clip = load_motion(path)
    for side in ("left", "right"):
        quat = geo.matrix_to_quat_wxyz(clip.local_rotations[:, JOINT_INDEX[f"{side}_wrist"] - 1])
        twist = np.degrees(np.median(2 * np.arctan2(quat[:, 1], quat[:, 0])))  # about the forearm (x)
        assert abs(twist) < 8.0, (side, twist)


def test_betas_and_stature_are_estimated(walk_clip):
    assert np.abs(walk_clip.betas).max() < 3.0
    assert 1.5 < walk_clip.stature_m < 1.8  # the actor is roughly 1.6 m


def test_unknown_skeleton_needs_a_map(tmp_path):
    text = WALK.read_text().replace("UpperLeg_L", "ThighLeft").replace("LowerLeg_L", "ShinLeft")
    renamed = tmp_path / "renamed.bvh"
    renamed.write_text(text)
    with pytest.raises(JointMapError, match="--joint-map"):
        load_motion(renamed)
    user_map = tmp_path / "map.toml"
    base = (WALK.parents[2] / "adamorph/motion/joint_maps/bandai_namco.toml").read_text()
    user_map.write_text(base.replace('"UpperLeg_L"', '"ThighLeft"').replace('"LowerLeg_L"', '"ShinLeft"')
                        .replace("UpperLeg_L =", "ThighLeft =").replace("LowerLeg_L =", "ShinLeft ="))
    custom = load_motion(renamed, LoadOptions(joint_map=str(user_map)))
    reference = load_motion(WALK)
    np.testing.assert_allclose(custom.local_rotations, reference.local_rotations, atol=1e-12)


def test_bad_joint_map_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[joints]\npelvis = "Hips"\nelbow_of_doom = "X"\n')
    with pytest.raises(JointMapError, match="unknown SMPL joints"):
        load_joint_map(bad)
