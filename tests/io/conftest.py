"""Shared fixtures for the io tests: a synthetic HumanClip with consistent features and FK."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adamorph.motion.clip import HumanClip
from adamorph.motion.features import CanonicalFeatures, compute_features
from adamorph.motion.skeleton import load_embedded_body_model


def make_random_clip(num_frames: int, seed: int) -> tuple[HumanClip, CanonicalFeatures, np.ndarray]:
    """A clip with random (uniform) rotations, a random-walk root, its features and FK joints."""
    rng = np.random.default_rng(seed)
    body_model = load_embedded_body_model()
    betas = rng.normal(size=10)
    clip = HumanClip(
        name=f"random_{seed}", fps=30.0,
        root_position=np.cumsum(rng.normal(scale=0.01, size=(num_frames, 3)), axis=0) + [0, 0, 0.9],
        root_rotation=Rotation.random(num_frames, random_state=seed).as_matrix().reshape(num_frames, 3, 3),
        local_rotations=Rotation.random(num_frames * 21, random_state=seed + 1).as_matrix()
        .reshape(num_frames, 21, 3, 3),
        betas=betas, rest_offsets=body_model.rest_offsets(np.zeros(10)),
        body_model=body_model.description, gender="neutral", source_file="/data/synthetic.npz",
        source_format="amass-smplx", source_fps=120.0, subject="S1",
        missing_joints=["spine2"], stature_m=1.7,
    )
    if num_frames:
        clip.local_rotations[:, 5] = np.eye(3)  # an identity joint: zero quaternion components
    features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
    _, joint_positions = clip.global_joints()
    return clip, features, joint_positions


@pytest.fixture
def random_clip() -> tuple[HumanClip, CanonicalFeatures, np.ndarray]:
    return make_random_clip(120, seed=7)
