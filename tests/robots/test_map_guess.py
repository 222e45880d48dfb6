"""The guessed body map agrees with the hand-checked maps: the 12 registered robots and the three
example-robot-data humanoids of docs/new_robots (IHMC Alexander, Romeo, iCub), whose starter
files from ``robots add`` also load and validate."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from adamorph.robots.assets import load_spec, locate_asset
from adamorph.robots.map_guess import body_side, guess_body_map, name_tokens
from adamorph.robots.registry import get_robot, load_robot_file
from adamorph.robots.spec import parse_robot_file
from adamorph.robots.tree import tree_from_model
from adamorph_cli.main import cli
from tests.robots.conftest import ROBOT_NAMES

NEW_ROBOTS = Path(__file__).resolve().parents[2] / "docs" / "new_robots"
ERD = "cmeel.prefix/share/example-robot-data/robots"
ALEXANDER = f"{ERD}/alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf"
ROMEO = f"{ERD}/romeo_description/urdf/romeo.urdf"
ICUB = f"{ERD}/icub_description/robots/icub.urdf"
# Map entries a hand changed after the guess, with why (robots/README.md): H1 tracks its wrists
# on the forearm link with a calibrated point, which the guess does not invent.
HAND_EDITS = {"unitree_h1": {"left_wrist", "right_wrist"}}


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


def kinematic_copy(source: Path, folder: Path) -> Path:
    """A copy of a URDF without its mesh geometry (Romeo's and iCub's are COLLADA, which MuJoCo
    cannot read) and with the inertias MuJoCo rejects (zero, or not positive definite) replaced
    by a small diagonal one; the kinematic tree is unchanged."""
    root = ET.parse(source).getroot()
    for link in root.iter("link"):
        for element in [e for e in link if e.tag in ("visual", "collision") and e.find(".//mesh") is not None]:
            link.remove(element)
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass, inertia = inertial.find("mass"), inertial.find("inertia")
        values = {k: float(inertia.get(k, 0.0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        matrix = np.array([[values["ixx"], values["ixy"], values["ixz"]],
                           [values["ixy"], values["iyy"], values["iyz"]],
                           [values["ixz"], values["iyz"], values["izz"]]])
        eigen = np.linalg.eigvalsh(matrix)
        if float(mass.get("value")) < 1e-6 or eigen.min() < 1e-9 or eigen[0] + eigen[1] < eigen[2]:
            mass.set("value", str(max(float(mass.get("value")), 1e-3)))
            inertia.attrib.update(ixx="1e-6", iyy="1e-6", izz="1e-6", ixy="0", ixz="0", iyz="0")
    path = folder / source.name
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


@pytest.mark.parametrize(("urdf", "name", "differences"), [
    (ROMEO, "aldebaran_romeo", {}),
    # The hand-checked iCub file tracks its feet on z-up frames added to the converted URDF at
    # the origin of l_ankle_2 / r_ankle_2, and its chest on the jointless 'torso' frame.
    (ICUB, "icub", {"left_ankle": "l_ankle_2", "right_ankle": "r_ankle_2", "spine3": "chest"}),
])
def test_collada_robots_starter_loads_and_matches(tmp_path, urdf, name, differences):
    model = kinematic_copy(locate_asset("example-robot-data", urdf), tmp_path)
    result = CliRunner().invoke(cli, ["robots", "add", str(model), "--name", name, "--out-dir", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    starter = load_robot_file(tmp_path / "out" / f"{name}.toml")
    checked = {t.smpl_joint: t.body for t in parse_robot_file(NEW_ROBOTS / f"{name}.toml").body_map}
    guess = {t.smpl_joint: t.body for t in starter.spec.body_map}
    assert guess == {**checked, **differences}
    assert len(guess) == 15
