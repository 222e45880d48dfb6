"""The activity reference: the human's own motion, smoothed by one frame, scored against the human."""

from __future__ import annotations

import dataclasses

import numpy as np

from adamorph import geometry as geo
from adamorph.metrics import smoothed_human_activity_pcc, smoothed_rotations
from adamorph.motion.load import load_motion
from adamorph.robots.registry import get_robot
from tests.conftest import RUN, WALK_NORMAL


def _with_rotations(clip, local_rotations):
    return dataclasses.replace(clip, local_rotations=local_rotations)


def test_smoothing_keeps_rotations_and_removes_jitter():
    rng = np.random.default_rng(0)
    t = np.arange(200) / 30.0
    smooth = geo.axis_angle_to_matrix(np.stack([0.6 * np.sin(2 * np.pi * t), 0.2 * np.cos(np.pi * t), 0 * t], -1))
    jitter = geo.axis_angle_to_matrix(rng.normal(scale=0.02, size=(200, 3)))
    out = smoothed_rotations(smooth @ jitter, 1.0)
    np.testing.assert_allclose(out @ np.swapaxes(out, -1, -2), np.broadcast_to(np.eye(3), out.shape), atol=1e-12)
    before = np.degrees(geo.geodesic_angle(smooth @ jitter, smooth)).mean()
    after = np.degrees(geo.geodesic_angle(out, smooth)).mean()
    assert after < 0.7 * before, (before, after)


def test_reference_is_one_for_smooth_motion_and_drops_with_jitter():
    """A clip whose joints move smoothly scores ~1; the same motion with per-frame jitter of about
    1 degree (the size capture noise has) scores clearly lower, as no smooth retarget could do better."""
    clip = load_motion(WALK_NORMAL)
    robot = get_robot("unitree_g1")
    smooth = _with_rotations(clip, smoothed_rotations(clip.local_rotations, 3.0))
    assert smoothed_human_activity_pcc(smooth, robot) > 0.99
    rng = np.random.default_rng(1)
    noise = geo.axis_angle_to_matrix(rng.normal(scale=np.radians(1.0), size=clip.local_rotations.shape[:2] + (3,)))
    jittered = _with_rotations(clip, smooth.local_rotations @ noise)
    assert smoothed_human_activity_pcc(jittered, robot) < 0.9


def test_real_run_reference_is_below_the_activity_target():
    """On the shipped run, the human's own motion smoothed by one frame (33 ms) already scores
    under the 0.95 target for Berkeley Humanoid's joints: the capture's frame-to-frame variation
    carries much of the activity signal there."""
    run = load_motion(RUN)
    berkeley = smoothed_human_activity_pcc(run, get_robot("berkeley_humanoid"))
    g1 = smoothed_human_activity_pcc(run, get_robot("unitree_g1"))
    assert 0.3 < berkeley < 0.95 and 0.3 < g1 < 1.0, (berkeley, g1)
