"""Adapting a checkpoint to a new robot: old robots bit-identical, the new one learns."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from adamorph.adaptation import AdaptSettings, adapt_robot
from adamorph.errors import InputError
from adamorph.model.checkpoint import load_checkpoint
from adamorph.model.infer import decode, human_features
from tests.conftest import MODEL_ROBOTS

NEW = "robotis_op3"


@pytest.fixture(scope="module")
def adapted(tiny_checkpoint, tmp_path_factory):
    folder = tmp_path_factory.mktemp("adapt")
    base = load_checkpoint(tiny_checkpoint)
    path, trainer = adapt_robot(NEW, base, folder / "new.safetensors", folder / "work",
                                settings=AdaptSettings(train_clips=3, validation_clips=1, steps=60, batch=8, lr=1e-2))
    return base, load_checkpoint(path), trainer


def test_old_robots_are_bit_identical(adapted, walk_clip) -> None:
    base, new, _ = adapted
    assert new.robots == MODEL_ROBOTS + [NEW]
    before = decode(base, human_features(walk_clip), walk_clip.betas, MODEL_ROBOTS)
    after = decode(new, human_features(walk_clip), walk_clip.betas, MODEL_ROBOTS)
    for robot in MODEL_ROBOTS:
        assert np.array_equal(before[robot], after[robot])
    old, now = base.model.state_dict(), new.model.state_dict()
    shared = [k for k in old if not k.startswith(("robot_prompts.", "heads."))]
    assert shared and all(torch.equal(old[k], now[k]) for k in shared)
    assert new.meta["robots"][NEW]["joint_names"] and "adapted" in new.meta


def test_adapted_checkpoint_still_names_the_corpus_dataset(adapted) -> None:
    """A second `adapt` from the adapted checkpoint finds the corpus's clips (both splits) there."""
    from adamorph.adaptation import choose_clips, corpus_sources

    base, new, _ = adapted
    assert new.meta["dataset"] == base.meta["dataset"]
    assert new.meta["split"]["validation"] == base.meta["split"]["validation"]
    train, validation = choose_clips(corpus_sources(new, None), new, AdaptSettings(train_clips=3, validation_clips=1))
    assert train and validation


def test_adaptation_lowers_the_new_robots_loss(adapted) -> None:
    history = adapted[2].history
    assert np.mean([h["inst"] for h in history[-10:]]) < 0.7 * np.mean([h["inst"] for h in history[:5]])


def test_a_robot_the_checkpoint_has_needs_replace(tiny_checkpoint, tmp_path) -> None:
    with pytest.raises(InputError, match="already has robot unitree_g1 .pass --replace"):
        adapt_robot("unitree_g1", load_checkpoint(tiny_checkpoint), tmp_path / "x.safetensors", tmp_path / "w")
    done = subprocess.run([sys.executable, "-m", "adamorph_cli.main", "adapt", "--robot", "no_such_robot",
                           "--checkpoint", str(tiny_checkpoint), "-o", str(tmp_path / "y.safetensors")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "no_such_robot" in done.stderr and "Traceback" not in done.stderr
