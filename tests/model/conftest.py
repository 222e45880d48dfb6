"""A tiny labelled dataset (four real clips, cut short, two robots) for the model's tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import BYE, RUN, WALK_NORMAL, WAVE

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
