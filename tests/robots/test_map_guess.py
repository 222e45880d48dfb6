"""The guessed body map agrees with the hand-checked maps: the 12 registered robots and the three
example-robot-data humanoids registered after the first twelve (IHMC Alexander, Romeo, iCub), whose starter
files from ``robots add`` also load and validate."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from adamorph.robots.assets import load_spec, locate_asset
from adamorph.robots.map_guess import body_side, guess_body_map, name_tokens
from adamorph.robots.registry import get_robot, load_robot_file
from adamorph.robots.spec import parse_robot_file
from adamorph.robots.tree import tree_from_model
from adamorph_cli.main import cli
from tests.robots.conftest import ROBOT_NAMES

NEW_ROBOTS = Path(__file__).resolve().parents[2] / "robots"  # the hand-checked files of the three
ERD = "cmeel.prefix/share/example-robot-data/robots"
ALEXANDER = f"{ERD}/alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf"
ROMEO = f"{ERD}/romeo_description/urdf/romeo.urdf"
ICUB = f"{ERD}/icub_description/robots/icub.urdf"
# Map entries a hand changed after the guess, with why (robots/README.md): H1 tracks its wrists
# on the forearm link with a calibrated point, which the guess does not invent; iCub's chest is
# the jointless 'torso' frame, the guess takes the jointed chest link.
HAND_EDITS = {"unitree_h1": {"left_wrist", "right_wrist"}, "icub": {"spine3"}}


def test_name_tokens_and_side_markers():
    assert name_tokens("LHipYawLink") == ["l", "hip", "yaw", "link"]
    assert name_tokens("LEFT_HIP_X_LINK") == ["left", "hip", "x", "link"]
    assert body_side("LHipYawLink") == "left"
    assert body_side("RShoulderPitchLink") == "right"
    assert body_side("left_knee_link") == "left"
    assert body_side("l_hip_yaw_link") == "left"
    assert body_side("Hip_Pitch_Right") == "right"
    assert body_side("torso_link") is None
    assert body_side("LeftLeg") == "left"
    assert body_side("ll_hr") is None  # Berkeley's 'left leg': its side comes from the geometry


def _compare(guess: dict[str, str], checked: dict[str, str], allowed: set[str]) -> list[str]:
    return [f"{j}: guessed {guess.get(j)}, file {checked.get(j)}" for j in sorted(set(guess) | set(checked))
            if guess.get(j) != checked.get(j) and j not in allowed]


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_guess_matches_the_registered_map(name):
    robot = get_robot(name)
    guess, feet = guess_body_map(robot.model, robot.tree)
    checked = {t.smpl_joint: t.body for t in robot.spec.body_map}
    assert _compare(guess, checked, HAND_EDITS.get(name, set())) == []
    assert feet == {f.side: f.body for f in robot.spec.feet}


def test_guess_does_not_depend_on_names(tmp_path):
    """G1 with every body and joint renamed to a number: the same bodies, found by structure
    (left is +y without name markers)."""
    robot = get_robot("unitree_g1")
    spec = load_spec(locate_asset(robot.spec.asset.package, robot.spec.asset.path), "mjcf", robot.spec.root_body)
    for element in [*spec.actuators, *spec.sensors, *spec.excludes, *spec.pairs, *spec.keys]:  # they use names
        spec.delete(element)
    numbered = {}
    for i, body in enumerate(spec.bodies):
        if body.name != "world":
            numbered[f"b{i}"], body.name = body.name, f"b{i}"
    for i, joint in enumerate(spec.joints):
        joint.name = f"j{i}"
    model = spec.compile()
    guess, feet = guess_body_map(model, tree_from_model(model))
    checked = {t.smpl_joint: t.body for t in robot.spec.body_map}
    assert {j: numbered[b] for j, b in guess.items()} == checked
    assert {s: numbered[b] for s, b in feet.items()} == {f.side: f.body for f in robot.spec.feet}


def test_alexander_starter_matches_the_hand_checked_file(tmp_path):
    result = CliRunner().invoke(cli, ["robots", "add", str(locate_asset("example-robot-data", ALEXANDER)),
                                      "--name", "ihmc_alexander", "--out-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    starter = load_robot_file(tmp_path / "ihmc_alexander.toml")
    checked = parse_robot_file(NEW_ROBOTS / "ihmc_alexander.toml")
    assert {t.smpl_joint: t.body for t in starter.spec.body_map} == {t.smpl_joint: t.body for t in checked.body_map}
    assert [f.body for f in starter.spec.feet] == [f.body for f in checked.feet]
    # Scales from joint centres, not link origins: the hand-checked file's (no shoulders: torso = legs).
    assert starter.spec.scale == pytest.approx(checked.scale, abs=1e-3)


@pytest.mark.parametrize(("urdf", "name", "differences"), [
    (ROMEO, "aldebaran_romeo", {}),
    # The registered iCub file tracks its feet on z-up frames it adds at the origin of
    # l_ankle_2 / r_ankle_2 ([[asset.frames]]), and its chest on the jointless 'torso' frame.
    (ICUB, "icub", {"left_ankle": "l_ankle_2", "right_ankle": "r_ankle_2", "spine3": "chest"}),
])
def test_collada_robots_starter_loads_and_matches(tmp_path, urdf, name, differences):
    """Romeo's and iCub's URDFs as shipped: COLLADA meshes, and links MuJoCo refuses (massless
    fingers, non-positive-definite inertias), which the starter bounds."""
    model = locate_asset("example-robot-data", urdf)
    result = CliRunner().invoke(cli, ["robots", "add", str(model), "--name", name, "--out-dir", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert "min_mass_kg = 0.001" in (tmp_path / "out" / f"{name}.toml").read_text()
    starter = load_robot_file(tmp_path / "out" / f"{name}.toml")
    assert starter.model.nmesh > 0
    checked = {t.smpl_joint: t.body for t in parse_robot_file(NEW_ROBOTS / f"{name}.toml").body_map}
    guess = {t.smpl_joint: t.body for t in starter.spec.body_map}
    assert guess == {**checked, **differences}
    assert len(guess) == 15
