"""`adamorph dataset build / info` on the shipped clips."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner

from tests.conftest import DATA


def _cli(*args) -> tuple[int, str, str]:
    from adamorph_cli.main import cli

    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


def test_build_info_and_resume(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "dataset"
    args = ("dataset", "build", DATA, "-o", out, "--robots", "robotis_op3", "--limit", "2", "--workers", "1")
    code, stdout, stderr = _cli(*args)
    assert code == 0, stderr
    assert "2 clips labelled now, 0 kept" in stdout
    code, stdout, _ = _cli(*args)
    assert code == 0 and "0 clips labelled now, 2 kept" in stdout
    code, stdout, _ = _cli("dataset", "info", out)
    assert code == 0 and "robotis_op3" in stdout and "matches this installation" in stdout
    assert sorted(p.name for p in (out / "clips").iterdir()) == ["bandai_bye_normal.h5", "bandai_raise_both_hands_elderly.h5"]
    # `metrics` on the folder: every clip rescored, per-robot medians, box plots.
    code, stdout, stderr = _cli("metrics", out, "--no-self-collision", "--json", tmp_path / "m.json",
                                "--plot", tmp_path / "box.png")
    assert code == 0, stderr
    assert "median over 2 clips" in stdout and "robotis_op3" in stdout
    saved = json.loads((tmp_path / "m.json").read_text())["files"][0]
    assert set(saved["clips"]) == {"bandai_bye_normal", "bandai_raise_both_hands_elderly"}
    from adamorph.scoring import score_file

    direct = score_file(out / "clips" / "bandai_raise_both_hands_elderly.h5", self_collision=False).metrics["robotis_op3"]
    assert saved["clips"]["bandai_raise_both_hands_elderly"]["robotis_op3"]["keypoint_error_mm"] == direct["keypoint_error_mm"]
    assert (tmp_path / "box.png").read_bytes()[:4] == b"\x89PNG"
    # Robot files edited since the labelling: rescoring would mix old trajectories with new
    # tracked points, so it is refused.
    import shutil

    from adamorph.robots.registry import default_robots_dir

    edited = tmp_path / "robots"
    shutil.copytree(default_robots_dir(), edited)
    with open(edited / "robotis_op3.toml", "a") as stream:
        stream.write("# edited\n")
    monkeypatch.setenv("ADAMORPH_ROBOTS_DIR", str(edited))
    code, _, stderr = _cli("metrics", out, "--no-self-collision")
    assert code == 2 and "labelled with another robot registry" in stderr, stderr
    assert len(stderr.strip().splitlines()) == 1


def test_bad_arguments_are_one_line_errors(tmp_path: Path) -> None:
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    for args, expect in [
        (("dataset", "build", DATA, "-o", a_file, "--robots", "robotis_op3"), "not a folder"),
        (("dataset", "build", DATA, "-o", DATA / "inside", "--robots", "robotis_op3"), "inside the inputs"),
        (("dataset", "build", tmp_path / "none", "-o", tmp_path / "d"), "no such file"),
        (("dataset", "build", DATA, "-o", tmp_path / "d", "--robots", "no_such_robot"), "unknown robot"),
        (("dataset", "info", tmp_path), "not an adamorph dataset"),
    ]:
        code, _, stderr = _cli(*args)
        assert code == 2 and expect in stderr and len(stderr.strip().splitlines()) == 1, (args, stderr)
    assert not (tmp_path / "d").exists() and not (DATA / "inside").exists()
