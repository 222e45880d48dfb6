"""Shared fixtures: one short real clip (Bandai run, 68 frames) with two teacher-retargeted robots."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.conftest import RUN

VIEW_ROBOTS = ("unitree_g1", "fourier_gr2")  # one MJCF, one URDF; both solve in well under a second


@dataclass
class VizFiles:
    human_mcap: Path  # convert's output: human only
    robots_h5: Path  # human joints + both robots + metrics_json
    robots_mcap: Path | None  # human + robots in one MCAP (None until adamorph.io.mcap_robots writes it)
    num_frames: int
    fps: float


@pytest.fixture(scope="session")
def viz_files(tmp_path_factory: pytest.TempPathFactory) -> VizFiles:
    from adamorph.io.hdf5 import write_robot_h5
    from adamorph.io.mcap_human import write_human_mcap
    from adamorph.metrics import evaluate
    from adamorph.motion.features import compute_features
    from adamorph.motion.load import load_motion
    from adamorph.robots.registry import get_robot
    from adamorph.teacher import retarget_with_teacher

    folder = tmp_path_factory.mktemp("viz")
    clip = load_motion(RUN)
    features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
    _, joints = clip.global_joints()
    human_mcap = folder / "run.mcap"
    write_human_mcap(human_mcap, clip, features, joints, {})
    robots = {name: get_robot(name) for name in VIEW_ROBOTS}
    trajectories = [retarget_with_teacher(clip, robot) for robot in robots.values()]
    metrics = {t.robot: evaluate(clip, robots[t.robot], t, check_self_collision=False) for t in trajectories}
    robots_h5 = folder / "run.h5"
    write_robot_h5(robots_h5, trajectories, human=clip, attrs={"metrics_json": json.dumps(metrics)})
    robots_mcap = None
    try:
        from adamorph.io.mcap_robots import write_retarget_mcap
    except ImportError:
        pass
    else:
        robots_mcap = folder / "run_robots.mcap"
        write_retarget_mcap(robots_mcap, clip, features, joints, trajectories, robots, {})
    return VizFiles(human_mcap, robots_h5, robots_mcap, clip.num_frames, clip.fps)
