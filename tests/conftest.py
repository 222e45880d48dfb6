"""Shared fixtures: real Bandai Namco clips shipped in examples/data (CC BY-NC 4.0)."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "examples" / "data"
WALK = DATA / "bandai_walk_proud.bvh"  # 10.1 s
WALK_NORMAL = DATA / "bandai_walk_normal.bvh"
RUN = DATA / "bandai_run_normal.bvh"
WAVE = DATA / "bandai_wave_right_hand.bvh"
BYE = DATA / "bandai_bye_normal.bvh"
RAISE_HANDS = DATA / "bandai_raise_both_hands_elderly.bvh"  # overhead arms, 4.9 s


@pytest.fixture(scope="session")
def walk_clip():
    from adamorph.motion.load import load_motion

    return load_motion(WALK)


# -- a tiny labelled dataset and a checkpoint trained on it (model and retarget tests) ----------
MODEL_ROBOTS = ["unitree_g1", "berkeley_humanoid"]


def short_copy(source: Path, folder: Path, frames: int) -> Path:
    """The first ``frames`` frames of a BVH file."""
    head, _, motion = source.read_text().partition("MOTION")
    lines = [line for line in motion.splitlines() if line.strip()][2:2 + frames]
    target = folder / source.name
    target.write_text(f"{head}MOTION\nFrames: {len(lines)}\nFrame Time: 0.0333333\n" + "\n".join(lines) + "\n")
    return target


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    from adamorph.dataset.build import build_dataset

    sources = tmp_path_factory.mktemp("tiny_sources")
    clips = [short_copy(s, sources, n) for s, n in ((WALK_NORMAL, 90), (RUN, 60), (WAVE, 70), (BYE, 50))]
    folder = tmp_path_factory.mktemp("tiny") / "dataset"
    report = build_dataset(clips, folder, MODEL_ROBOTS, workers=2)
    assert not report.failed
    return folder


TINY_CONFIG = Path(__file__).resolve().parent / "model" / "tiny.toml"


@pytest.fixture(scope="session")
def tiny_checkpoint(tiny_dataset, tmp_path_factory) -> Path:
    """A checkpoint of the tiny config trained for a few steps on ``tiny_dataset``."""
    from adamorph.model.training_set import TrainingSet
    from adamorph.model.network import load_config
    from adamorph.model.train import Trainer, load_train_config

    trainer = Trainer(TrainingSet.load(tiny_dataset), tmp_path_factory.mktemp("tiny_run"),
                      load_config(str(TINY_CONFIG)), load_train_config(str(TINY_CONFIG)))
    trainer.run()
    return trainer.export()


@pytest.fixture(scope="session", autouse=True)
def _model_cache_dir():
    """A temporary compiled-model cache for the whole run (adamorph/robots/model_cache.py), so
    tests never read or fill the user's cache; kept when ADAMORPH_CACHE_DIR is already set."""
    import os
    import shutil
    import tempfile

    if os.environ.get("ADAMORPH_CACHE_DIR"):
        yield
        return
    folder = tempfile.mkdtemp(prefix="adamorph-test-cache-")
    os.environ["ADAMORPH_CACHE_DIR"] = folder
    try:
        yield
    finally:
        os.environ.pop("ADAMORPH_CACHE_DIR", None)
        shutil.rmtree(folder, ignore_errors=True)
