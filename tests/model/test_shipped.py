"""The model shipped in the package: loads offline, knows every registered robot, and retargets
the shipped walk onto each with root-speed PCC >= 0.9 (a regression guard, not a timing)."""

from __future__ import annotations

import pytest

from adamorph.model.checkpoint import default_checkpoint_path, load_checkpoint
from adamorph.robots.registry import get_robot, robot_files
from tests.conftest import WALK_NORMAL

pytestmark = pytest.mark.skipif(not default_checkpoint_path().is_file(), reason="no shipped checkpoint")


def test_shipped_checkpoint_covers_the_registry() -> None:
    ckpt = load_checkpoint()
    assert default_checkpoint_path().stat().st_size <= 20 * 2**20
    trained = set(ckpt.robots)
    registered = {p.stem for p in robot_files()}
    assert len(trained) >= 15 and trained == registered
    for robot in trained:
        assert tuple(ckpt.robot_info(robot)["joint_names"]) == get_robot(robot).joint_names


def test_shipped_model_retargets_the_walk() -> None:
    from adamorph.motion.load import load_motion
    from adamorph.retarget import load_model, retarget_clip, score

    clip = load_motion(WALK_NORMAL)
    ckpt, robots = load_model(None, "all")
    result = retarget_clip(clip, ckpt, robots)  # seated and lifted, not pinned: the model's own root speed
    table = score(clip, result)
    low = {r: round(m["root_speed_pcc"], 3) for r, m in table.items() if not m["root_speed_pcc"] >= 0.9}
    assert not low, low
    assert all(m["limit_violations"] == 0 and m["penetration_mm"] < 1e-3 for m in table.values())
