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
