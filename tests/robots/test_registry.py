"""Every registered robot loads offline, names real bodies/joints and has sane limits and size."""

from __future__ import annotations

import shutil

import numpy as np

from adamorph.motion.skeleton import SMPL_BODY_JOINTS
from adamorph.robots.registry import load_registry, registry_hash
from tests.robots.conftest import elbow_flexion_at_tpose

EXPECTED_DOF = {
    "unitree_g1": 29, "unitree_g1_with_hands": 43, "unitree_h1": 19, "booster_t1": 23,
    "berkeley_humanoid": 12, "apptronik_apollo": 32, "robotis_op3": 20, "fourier_gr1t2": 32,
    "fourier_gr2": 29, "fourier_gr3": 31, "pal_talos": 32, "atlas": 25,
    "ihmc_alexander": 13, "aldebaran_romeo": 55, "icub": 32,
}  # fmt: skip


def test_registry_covers_enough_robots_and_makers():
    specs = load_registry()
    assert len(specs) >= 15
    assert len({s.maker for s in specs.values()}) >= 11
    assert set(EXPECTED_DOF) <= set(specs)


def test_robot_loads_with_expected_layout(robot):
    assert robot.dof == EXPECTED_DOF[robot.name]
    assert len(robot.joint_names) == robot.dof == len(set(robot.joint_names))
    assert robot.model.nq == robot.dof + 7  # free root + hinge/slide joints
    assert 0.25 < robot.height < 2.2, robot.height
    assert 1.0 < robot.mass < 250.0, robot.mass
    names = set(robot.tree.body_names)
    assert all(t.body in names for t in robot.spec.body_map)
    assert all(t.smpl_joint in SMPL_BODY_JOINTS for t in robot.spec.body_map)
    assert {"pelvis", "left_knee", "right_knee", "left_ankle", "right_ankle"} <= set(robot.mapped_smpl_joints)


def test_joint_ranges_sane(robot):
    lo, hi = robot.joint_ranges.T
    assert robot.joint_ranges.shape == (robot.dof, 2)
    assert np.all(lo < hi)
    finite = np.isfinite(robot.joint_ranges).all(axis=1)
    assert np.all(hi[finite] - lo[finite] < 4 * np.pi)
    assert np.all((robot.default_dof_pos >= lo) & (robot.default_dof_pos <= hi))


def test_feet_and_offsets(robot):
    pts = robot.foot_points
    assert pts.shape == (2, 2, 3)
    assert np.all(np.abs(pts) < 0.5)
    q = robot.rest_offsets_wxyz
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)
    assert all(0.2 < s < 2.0 for s in robot.spec.scale.values())


def test_arm_rest_offsets_flex_the_elbow_forward(robot):
    """SMPL's T-pose has the palms down and the elbow crease forward, so a human elbow flexes
    the forearm forward; the robot's rest offsets must describe the same T-pose, or every arm
    target asks for a twisted arm (G1's forearm and hand offsets were 87 deg off, Atlas's 90)."""
    if not {"left_elbow", "left_wrist"} <= set(robot.mapped_smpl_joints):
        return  # legs only (Berkeley) or no hand link mapped (OP3): no forearm offset to check
    for side in ("left", "right"):
        swing = elbow_flexion_at_tpose(robot, side)
        if robot.name == "booster_t1":
            # Its tracked wrist point sits 3 cm from the Elbow_Yaw axis, and Elbow_Pitch twists the
            # T-posed arm, so no joint flexes it; its offsets come from the zero pose (arms out).
            assert swing is None
            continue
        assert swing is not None, (robot.name, side)
        angle = np.degrees(np.arccos(np.clip(swing[0] / np.linalg.norm(swing), -1, 1)))
        assert angle < 20.0, (robot.name, side, angle)


def test_registry_hash_is_stable_and_content_sensitive(tmp_path):
    from adamorph.robots.registry import default_robots_dir

    for path in default_robots_dir().glob("*.toml"):
        shutil.copy(path, tmp_path / path.name)
    assert registry_hash(robots_dir=tmp_path) == registry_hash() == registry_hash()
    pair = ["unitree_g1", "pal_talos"]
    assert registry_hash(pair, tmp_path) == registry_hash(pair) != registry_hash()
    (tmp_path / "extra_robot.toml").write_text("# a robot added later\n")
    assert registry_hash(pair, tmp_path) == registry_hash(pair), "adding a robot keeps other robots' hashes"
    target = tmp_path / "unitree_g1.toml"
    target.write_text(target.read_text() + "\n# edited\n")
    assert registry_hash(pair, tmp_path) != registry_hash(pair)
    assert registry_hash(["pal_talos"], tmp_path) == registry_hash(["pal_talos"])


def test_knee_points_sit_on_the_knee_axis(robot):
    """A knee point off the knee's hinge axis circles the knee as it flexes, and the hip then
    swings further than the human's to keep it on its target (see ``teacher.targets``)."""
    model = robot.model
    for joint, body, point in zip(robot.mapped_smpl_joints, robot.map_body_ids, robot.tracked_points):
        if joint not in ("left_knee", "right_knee"):
            continue
        hinges = [j for j in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body])
                  if model.jnt_type[j] == 3]  # mjJNT_HINGE
        assert hinges, f"{robot.name}: {joint}'s body has no hinge"
        distances = []
        for j in hinges:
            axis = model.jnt_axis[j] / np.linalg.norm(model.jnt_axis[j])
            offset = point - model.jnt_pos[j]
            distances.append(np.linalg.norm(offset - axis * (offset @ axis)))
        assert min(distances) < 1e-4, (robot.name, joint, min(distances))  # file precision: 0.1 mm
