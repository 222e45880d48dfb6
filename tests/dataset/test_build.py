"""The labelled dataset: build, resume, refuse mixed settings, and windowed access for training."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from adamorph import geometry as geo
from adamorph.model.training_set import TrainingSet, robot_targets
from adamorph.dataset.build import build_dataset, clip_ids
from adamorph.dataset.format import DatasetError, read_index
from adamorph.motion.features import compute_features
from adamorph.motion.load import LoadOptions, load_motion
from adamorph.teacher.solver import TeacherConfig
from tests.conftest import BYE, RUN, WAVE, short_copy

ROBOTS = ["unitree_g1", "robotis_op3"]


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> list[Path]:
    folder = tmp_path_factory.mktemp("sources")
    return [short_copy(RUN, folder, 40), short_copy(WAVE, folder, 50), short_copy(BYE, folder, 35)]


@pytest.fixture(scope="module")
def built(sources, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("built") / "dataset"
    report = build_dataset(sources, folder, ROBOTS, workers=2)
    assert not report.failed and len(report.built) == 3 and report.frames == 125
    return folder


def test_layout_and_resume(built, sources) -> None:
    index = read_index(built)
    assert [c["id"] for c in index["clips"]] == [s.stem for s in sources]  # source order, not finish order
    with h5py.File(built / "clips" / f"{sources[0].stem}.h5", "r") as h5:
        assert set(h5["robots"]) == set(ROBOTS)
        assert h5["robots/unitree_g1/dof_pos"].shape == (40, 29)
        assert h5.attrs["producer"] == "teacher" and len(h5.attrs["source_sha256"]) == 64
        metrics = json.loads(h5.attrs["metrics_json"])
        assert metrics["unitree_g1"]["limit_violations"] == 0
    stamps = {p: p.stat().st_mtime_ns for p in (built / "clips").glob("*.h5")}
    again = build_dataset(sources, built, ROBOTS, workers=1)
    assert not again.built and len(again.kept) == 3  # nothing relabelled
    assert {p: p.stat().st_mtime_ns for p in (built / "clips").glob("*.h5")} == stamps


def test_changed_source_is_relabelled(sources, tmp_path) -> None:
    folder = tmp_path / "dataset"
    build_dataset(sources[:2], folder, ROBOTS[:1], workers=1)
    edited = tmp_path / "edited"
    edited.mkdir()
    changed = short_copy(RUN, edited, 41)  # same name, one more frame
    report = build_dataset([changed, sources[1]], folder, ROBOTS[:1], workers=1)
    assert [c[0] for c in report.built] == [RUN.stem] and [c[0] for c in report.kept] == [WAVE.stem]
    assert read_index(folder)["clips"][0]["frames"] == 41


def test_other_settings_are_refused(built, sources, tmp_path) -> None:
    with pytest.raises(DatasetError, match="other robots"):
        build_dataset(sources, built, ROBOTS[:1])
    with pytest.raises(DatasetError, match="other teacher_config"):
        build_dataset(sources, built, ROBOTS, config=TeacherConfig(acceleration_weight=0.5))
    with pytest.raises(DatasetError, match="other fps"):
        build_dataset(sources, built, ROBOTS, LoadOptions(fps=25.0))
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match="holds other files"):
        build_dataset(sources, busy, ROBOTS)


def test_bad_clips_are_listed_and_skipped(sources, tmp_path) -> None:
    bad = tmp_path / "broken.bvh"
    bad.write_text(sources[0].read_text()[:-300])  # truncated mid-frame
    report = build_dataset([sources[0], bad], tmp_path / "dataset", ROBOTS[:1], workers=1)
    assert [c[0] for c in report.built] == [sources[0].stem]
    assert len(report.failed) == 1 and str(bad) in report.failed[0][1]
    assert read_index(tmp_path / "dataset")["failed"][0]["source"] == str(bad)


def test_clip_ids_stay_unique(tmp_path) -> None:
    a, b = tmp_path / "a" / "take.bvh", tmp_path / "b" / "take.bvh"
    assert clip_ids([a, tmp_path / "other.npz"]) == ["take", "other"]
    assert clip_ids([a, b]) == ["a__take", "b__take"]
    with pytest.raises(DatasetError, match="same clip id"):
        clip_ids([a, a])


def test_training_set_arrays_and_windows(built, sources) -> None:
    data = TrainingSet.load(built)
    assert data.robots == ROBOTS and data.num_frames == 125 and data.x.dtype == np.float32
    # The human input is the canonical feature vector of the clip itself (paper eq. 2).
    clip = load_motion(sources[1])
    expected = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps).as_array()
    np.testing.assert_allclose(data.x[40:90], expected, atol=2e-5)
    np.testing.assert_allclose(data.betas[1], clip.betas, atol=1e-6)
    # Robot targets: [v, w, g, q] of the stored trajectory.
    with h5py.File(built / "clips" / f"{sources[1].stem}.h5", "r") as h5:
        group = h5["robots/robotis_op3"]
        rot = geo.quat_wxyz_to_matrix(group["root_quat_wxyz"][()])
        y = robot_targets(group["root_pos"][()], rot, group["dof_pos"][()], 30.0)
    np.testing.assert_allclose(data.y["robotis_op3"][40:90], y, atol=1e-5)
    assert np.allclose(np.linalg.norm(data.y["robotis_op3"][:, 6:9], axis=1), 1.0, atol=1e-5)
    windows = data.windows(32, stride=8)
    assert {tuple(w) for w in windows} == {(0, 0), (0, 8), (1, 0), (1, 8), (1, 16), (2, 0)}
    batch = data.batch(windows, 32, "unitree_g1")
    assert batch["x"].shape == (6, 32, 135) and batch["y"].shape == (6, 32, 9 + 29)
    assert batch["root_rot"].shape == (6, 32, 3, 3) and batch["betas"].shape == (6, 10)
    np.testing.assert_array_equal(batch["x"][3], data.x[40 + 8:40 + 40])
    with pytest.raises(ValueError, match="past the end"):
        data.batch([[2, 10]], 32, "unitree_g1")
    stats = data.statistics()
    assert stats["x"][0].shape == (135,) and (stats["y/unitree_g1"][1] > 0).all()


def test_registry_and_format_mismatch_are_refused(built, tmp_path) -> None:
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "clips").symlink_to(built / "clips")
    (copy / "index.json").write_text((built / "index.json").read_text())
    settings = json.loads((built / "dataset.json").read_text())
    (copy / "dataset.json").write_text(json.dumps({**settings, "registry_hash": "0" * 64}))
    with pytest.raises(DatasetError, match="another robot registry"):
        TrainingSet.load(copy)
    (copy / "dataset.json").write_text(json.dumps({**settings, "format_version": 99}))
    with pytest.raises(DatasetError, match="format version 99"):
        TrainingSet.load(copy)
    with pytest.raises(DatasetError, match="no labels for robot"):
        TrainingSet.load(built, robots=["atlas"])


def test_unexpected_errors_fail_one_clip_not_the_run(sources, tmp_path, monkeypatch) -> None:
    from adamorph.teacher import solver

    real = solver.TeacherSolver.solve

    def flaky(self, targets):
        if len(targets.positions) == 50:  # the wave clip only
            raise FloatingPointError("simulated solver failure")
        return real(self, targets)

    monkeypatch.setattr(solver.TeacherSolver, "solve", flaky)
    report = build_dataset(sources, tmp_path / "dataset", ROBOTS[:1], workers=1)
    assert [c[0] for c in report.built] == [sources[0].stem, sources[2].stem]
    assert "internal error (FloatingPointError: simulated solver failure)" in report.failed[0][1]
    with pytest.raises(FloatingPointError):
        build_dataset(sources[1:2], tmp_path / "strict", ROBOTS[:1], workers=1, strict=True)


def test_find_sources_includes_mcap(tmp_path) -> None:
    from adamorph.dataset.build import find_sources

    (tmp_path / "a").mkdir()
    for name in ("a/x.bvh", "a/y.mcap", "a/z.npz", "a/notes.txt"):
        (tmp_path / name).write_text("")
    assert [p.name for p in find_sources([tmp_path, tmp_path / "a" / "x.bvh"])] == ["x.bvh", "y.mcap", "z.npz"]
