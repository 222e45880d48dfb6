"""Checkpoints: safetensors round trip, clear errors for damaged files and foreign robots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from adamorph.model.checkpoint import CheckpointError, check_robots, export_checkpoint, load_checkpoint
from adamorph.model.infer import decode, human_features, retarget_clip
from adamorph.robots.registry import get_robot
from tests.conftest import MODEL_ROBOTS

TINY = Path(__file__).with_name("tiny.toml")


@pytest.fixture(scope="module")
def trained(tiny_checkpoint) -> Path:
    return tiny_checkpoint


def test_round_trip_gives_the_same_outputs(trained, walk_clip) -> None:
    ckpt = load_checkpoint(trained)
    assert ckpt.robots == MODEL_ROBOTS and ckpt.meta["steps"] == 8 and len(ckpt.sha256) == 64
    assert set(ckpt.meta["split"]) == {"train", "validation"}
    again = load_checkpoint(trained)
    a = decode(ckpt, human_features(walk_clip), walk_clip.betas, MODEL_ROBOTS)
    b = decode(again, human_features(walk_clip), walk_clip.betas, MODEL_ROBOTS)
    for robot in MODEL_ROBOTS:
        assert a[robot].shape == (walk_clip.num_frames, 9 + get_robot(robot).dof)
        assert np.array_equal(a[robot], b[robot])


def test_trajectories_respect_joint_ranges(trained, walk_clip) -> None:
    trajectories = retarget_clip(load_checkpoint(trained), walk_clip)
    for robot, traj in trajectories.items():
        lo, hi = traj.joint_range.T
        assert np.all(traj.dof_pos >= lo) and np.all(traj.dof_pos <= hi)
        assert traj.root_pos.shape == (walk_clip.num_frames, 3)
        assert np.allclose(np.linalg.norm(traj.root_quat_wxyz, axis=1), 1.0)
        assert traj.source.startswith("adamorph-model")


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_damaged_files_are_one_line_errors(trained, tmp_path, damage) -> None:
    blob = trained.read_bytes()
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes({"truncate": blob[: len(blob) // 2], "garbage": b"\x00\x01not a model" * 50, "empty": b""}[damage])
    with pytest.raises(CheckpointError, match="bad.safetensors: not an adamorph checkpoint"):
        load_checkpoint(bad)


def test_missing_file_and_foreign_safetensors(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="no such checkpoint file"):
        load_checkpoint(tmp_path / "nope.safetensors")
    from safetensors.torch import save_file

    save_file({"w": torch.zeros(2)}, str(tmp_path / "other.safetensors"))
    with pytest.raises(CheckpointError, match="not an adamorph checkpoint"):
        load_checkpoint(tmp_path / "other.safetensors")


def test_unknown_robot_and_registry_mismatch(trained) -> None:
    ckpt = load_checkpoint(trained)
    registry = {r: (get_robot(r).joint_names, get_robot(r).joint_ranges) for r in MODEL_ROBOTS + ["robotis_op3"]}
    check_robots(ckpt, MODEL_ROBOTS, registry)
    with pytest.raises(CheckpointError, match="no robot robotis_op3 in this checkpoint .it knows: unitree_g1"):
        check_robots(ckpt, ["robotis_op3"], registry)
    names, ranges = registry["unitree_g1"]
    changed = dict(registry, unitree_g1=(names[:-1] + ("renamed",), ranges))
    with pytest.raises(CheckpointError, match="another robot registry"):
        check_robots(ckpt, ["unitree_g1"], changed)
    narrowed = dict(registry, unitree_g1=(names, ranges * 0.5))
    with pytest.raises(CheckpointError, match="joint ranges"):
        check_robots(ckpt, ["unitree_g1"], narrowed)


def test_export_is_atomic(trained, tmp_path) -> None:
    ckpt = load_checkpoint(trained)
    path = export_checkpoint(ckpt.model, ckpt.stats, {k: v for k, v in ckpt.meta.items() if not k.startswith("_")
                                                      and k not in ("format", "format_version")},
                             tmp_path / "copy", steps=8)
    assert path.name == "copy.safetensors" and not list(tmp_path.glob(".*tmp"))
    assert load_checkpoint(path).robots == MODEL_ROBOTS
