"""`adamorph metrics`: every figure recomputed from the files `ik` writes, clean errors otherwise."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner

from adamorph.io.hdf5 import read_robot_h5, write_robot_h5
from adamorph.scoring import score_file
from tests.conftest import RUN

ROBOTS = "unitree_g1,fourier_gr2"


def _cli(*args) -> tuple[int, str, str]:
    from adamorph_cli.main import cli

    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module")
def ik_outputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("metrics")
    code, _, err = _cli("ik", RUN, "--robots", ROBOTS, "-o", folder / "run.mcap", "--h5", folder / "run.h5",
                        "--workers", "1")
    assert code == 0, err
    return {"mcap": folder / "run.mcap", "h5": folder / "run.h5", "dir": folder}


def test_scores_equal_what_ik_reported(ik_outputs) -> None:
    _, _, attrs = read_robot_h5(ik_outputs["h5"])
    reported = json.loads(attrs["metrics_json"])
    for kind in ("mcap", "h5"):
        report = score_file(ik_outputs[kind])
        assert set(report.metrics) == set(ROBOTS.split(","))
        for robot, row in report.metrics.items():
            for key, value in row.items():  # keypoint error is measured again, not copied
                assert value == pytest.approx(reported[robot][key], rel=1e-9, abs=1e-12), (kind, robot, key)


def test_cli_table_json_and_plot(ik_outputs) -> None:
    folder = ik_outputs["dir"]
    code, out, err = _cli("metrics", ik_outputs["mcap"], ik_outputs["h5"], "--json", folder / "m.json",
                          "--no-self-collision")
    assert code == 0, err
    assert out.count("median") == 2 and "self-coll" not in out and "unitree_g1" in out
    saved = json.loads((folder / "m.json").read_text())
    assert [Path(f["source"]).suffix for f in saved["files"]] == [".mcap", ".h5"]
    assert 0.9 < saved["files"][0]["robots"]["unitree_g1"]["root_speed_pcc"] <= 1.0
    code, _, err = _cli("metrics", ik_outputs["h5"], "--robots", "fourier_gr2", "--plot", folder / "m.png",
                        "--no-self-collision")
    assert code == 0, err
    assert (folder / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(folder.glob(".*tmp*"))


def test_human_given_separately(ik_outputs, tmp_path) -> None:
    trajectories, _, _ = read_robot_h5(ik_outputs["h5"])
    bare = tmp_path / "robots_only.h5"
    write_robot_h5(bare, list(trajectories.values()))  # no human group: the pose must come from --human
    code, _, err = _cli("metrics", bare, "--no-self-collision")
    assert code == 2 and "--human" in err and str(bare) in err
    code, out, err = _cli("metrics", bare, "--human", RUN, "--no-self-collision")
    assert code == 0, err
    with_pose = score_file(ik_outputs["h5"], self_collision=False).metrics
    from adamorph.motion.load import load_motion

    separate = score_file(bare, human=load_motion(RUN), self_collision=False).metrics
    for robot in with_pose:
        assert separate[robot]["keypoint_error_mm"] == pytest.approx(with_pose[robot]["keypoint_error_mm"], rel=1e-9)


def _edited_copy(source: Path, target: Path, edit) -> Path:
    target.write_bytes(source.read_bytes())
    with h5py.File(target, "r+") as h5:
        edit(h5)
    return target


def test_bad_robot_files_are_clean_errors(ik_outputs, tmp_path) -> None:
    unknown = _edited_copy(ik_outputs["h5"], tmp_path / "unknown.h5",
                           lambda h5: h5["robots"].move("fourier_gr2", "made_up_bot"))
    code, _, err = _cli("metrics", unknown)
    assert code == 2 and "made_up_bot" in err and "not registered" in err and len(err.strip().splitlines()) == 1

    def drop_joint(h5):
        group = h5["robots/unitree_g1"]
        dof = group["dof_pos"][()][:, 1:]
        del group["dof_pos"]
        group["dof_pos"] = dof
        group.attrs["joint_names"] = list(group.attrs["joint_names"])[1:]
        group.attrs["joint_range"] = group.attrs["joint_range"][1:]

    other = _edited_copy(ik_outputs["h5"], tmp_path / "other_joints.h5", drop_joint)
    code, _, err = _cli("metrics", other, "--no-self-collision")
    assert code == 2 and "joints differ" in err
    # A batch goes on past a bad file, lists it, and exits 2.
    code, out, err = _cli("metrics", other, ik_outputs["h5"], "--no-self-collision")
    assert code == 2 and "1 scored, 1 failed" in err and "fourier_gr2" in out


def test_output_paths_are_checked(ik_outputs, tmp_path) -> None:
    code, _, err = _cli("metrics", ik_outputs["h5"], "--plot", tmp_path / "a.jpg")
    assert code == 2 and ".png" in err
    code, _, err = _cli("metrics", ik_outputs["h5"], ik_outputs["mcap"], "--plot", tmp_path / "a.png")
    assert code == 2 and "exactly one FILE" in err
    code, _, err = _cli("metrics", ik_outputs["h5"], "--json", ik_outputs["h5"])
    assert code == 2 and str(ik_outputs["h5"]) in err and "input" in err
    assert read_robot_h5(ik_outputs["h5"])[0]  # the input is untouched
