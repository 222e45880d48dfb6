"""Batch conversion continues past bad files; inputs are never touched, even by successful runs."""

from __future__ import annotations

import shutil

from reliability_helpers import leftovers, run_cli, snapshot, temp_files


def _mixed_folder(tmp_path, corpus, good_files):
    directory, _ = corpus
    source = tmp_path / "in"
    (source / "nested").mkdir(parents=True)
    shutil.copy(good_files["bvh"], source / "good_a.bvh")
    shutil.copy(good_files["npz"], source / "nested" / "good_b.npz")
    bad = ["bvh_nan_channel.bvh", "bvh_truncated_mid_frames.bvh", "npz_object_poses.npz", "npz_empty.npz"]
    for name in bad:
        shutil.copy(directory / name, source / ("nested" if name.endswith(".npz") else "") / name)
    (source / "notes.txt").write_text("not a motion file, ignored")
    return source, bad


def test_batch_converts_good_files_and_lists_bad_ones(tmp_path, corpus, good_files):
    from adamorph.io.mcap_human import read_human_mcap

    source, bad = _mixed_folder(tmp_path, corpus, good_files)
    before = {p: snapshot(p) for p in source.rglob("*") if p.is_file()}
    out = tmp_path / "out"
    outcome = run_cli(["convert", source, "-o", out])
    assert outcome.exit_code == 2 and outcome.exception is None
    assert sorted(leftovers(out)) == ["good_a.mcap", "good_b.mcap"]
    for name in ("good_a", "good_b"):
        assert read_human_mcap(out / f"{name}.mcap")[0].num_frames > 0
    lines = outcome.error_lines
    assert len(lines) == len(bad) + 1 and lines[-1] == f"2 converted, {len(bad)} failed"
    for line, name in zip(lines, sorted(bad, key=lambda n: (n.endswith(".npz"), n))):
        assert line.startswith("adamorph: error: ") and name in line, (line, name)
    assert "Traceback" not in outcome.stderr
    assert {p: snapshot(p) for p in source.rglob("*") if p.is_file()} == before
    assert temp_files(tmp_path) == []


def test_batch_of_only_bad_files_leaves_no_folder(tmp_path, corpus, good_files):
    directory, _ = corpus
    source = tmp_path / "in"
    source.mkdir()
    for name in ("bvh_empty.bvh", "npz_nan_poses.npz"):
        shutil.copy(directory / name, source / name)
    outcome = run_cli(["convert", source, "-o", tmp_path / "out"])
    assert outcome.exit_code == 2 and len(outcome.error_lines) == 3
    assert not (tmp_path / "out").exists()


def test_two_inputs_with_one_output_name(tmp_path, good_files):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    shutil.copy(good_files["bvh"], tmp_path / "a" / "clip.bvh")
    shutil.copy(good_files["bvh"], tmp_path / "b" / "clip.bvh")
    outcome = run_cli(["convert", tmp_path / "a", tmp_path / "b", "-o", tmp_path / "out"])
    assert outcome.exit_code == 2
    assert leftovers(tmp_path / "out") == ["clip.mcap"]
    assert "already used" in outcome.error_lines[0] and outcome.error_lines[-1] == "1 converted, 1 failed"


def test_successful_runs_leave_inputs_untouched(tmp_path, good_files):
    from adamorph.io.hdf5 import read_robot_h5

    before = {k: snapshot(p) for k, p in good_files.items()}
    assert run_cli(["convert", good_files["bvh"], good_files["npz"], "-o", tmp_path / "c"]).exit_code == 0
    assert run_cli(["info", good_files["mcap"]]).exit_code == 0
    outcome = run_cli(["ik", good_files["mcap"], "--robots", "unitree_g1", "--h5", tmp_path / "r.h5",
                       "--workers", "1"])
    assert outcome.exit_code == 0, outcome.stderr
    assert "unitree_g1" in read_robot_h5(tmp_path / "r.h5")[0]
    assert {k: snapshot(p) for k, p in good_files.items()} == before
    assert temp_files(tmp_path) == [] and temp_files(good_files["bvh"].parent) == []


def test_parallel_convert_equals_sequential(tmp_path, corpus, good_files):
    from adamorph.convert import convert_files
    from adamorph.motion.load import find_motion_files

    source, _ = _mixed_folder(tmp_path, corpus, good_files)
    (source / "again").mkdir()
    shutil.copy(good_files["bvh"], source / "again" / "good_a.bvh")  # same output name as good_a
    files = find_motion_files([source])
    reports = {}
    for workers in (1, 2):
        out = tmp_path / f"out{workers}"
        out.mkdir()
        report = convert_files(files, out, workers=workers)
        reports[workers] = ([(s, t.name, n) for s, t, n in report.converted], report.failed)
    assert reports[1] == reports[2]
    assert any("already used" in reason for _, reason in reports[2][1])
    assert {p.name: p.read_bytes() for p in (tmp_path / "out1").iterdir()} == \
        {p.name: p.read_bytes() for p in (tmp_path / "out2").iterdir()}
