"""The training objective: integration losses vanish on ground truth and see perturbations."""

from __future__ import annotations

import numpy as np
import torch

from adamorph import geometry as geo
from adamorph.geometry import torch as tgeo
from adamorph.model import losses
from adamorph.motion.features import root_velocities

FPS = 30.0


def ground_truth(frames: int = 50, windows: int = 3):
    """Smooth random root paths and their base-frame velocities (``motion.features``)."""
    rng = np.random.default_rng(0)
    t = np.arange(frames) / FPS
    pos, rot, lin, ang = [], [], [], []
    for _ in range(windows):
        p = np.stack([np.sin(t * rng.uniform(1, 3)), t * rng.uniform(0.5, 1.5), 0.9 + 0.05 * np.sin(4 * t)], 1)
        r = geo.axis_angle_to_matrix(np.stack([0.1 * np.sin(2 * t), 0.05 * np.cos(3 * t), rng.uniform(-1, 1) * t], 1))
        v, w = root_velocities(p, r, FPS)
        pos.append(p), rot.append(r), lin.append(v), ang.append(w)
    f = lambda a: torch.tensor(np.stack(a))  # noqa: E731
    return f(pos), f(rot), f(lin), f(ang)


def test_integration_losses_are_zero_on_ground_truth() -> None:
    pos, rot, lin, ang = ground_truth()
    mask = torch.ones(pos.shape[:2], dtype=torch.bool)
    p_hat, r_hat = losses.integrate_root(lin, ang, pos[:, 0], rot[:, 0], 1 / FPS)
    assert float(losses.rotation_consistency_loss(r_hat, rot, mask)) < 1e-10
    assert float(losses.trajectory_consistency_loss(p_hat, pos, mask)) < 1e-10


def test_integration_losses_grow_on_a_perturbed_prediction() -> None:
    pos, rot, lin, ang = ground_truth()
    mask = torch.ones(pos.shape[:2], dtype=torch.bool)
    ang_bad = ang.clone().requires_grad_(True)
    p_hat, r_hat = losses.integrate_root(lin + 0.1, ang_bad + 0.2, pos[:, 0], rot[:, 0], 1 / FPS)
    l_rot = losses.rotation_consistency_loss(r_hat, rot, mask)
    l_traj = losses.trajectory_consistency_loss(p_hat, pos, mask)
    assert l_rot.item() > 1e-4 and l_traj.item() > 1e-4
    (l_rot + l_traj).backward()
    assert torch.isfinite(ang_bad.grad).all() and ang_bad.grad.abs().sum() > 0


def test_teacher_forcing_uses_ground_truth_orientation() -> None:
    """With forcing, a wrong angular velocity no longer bends the position path."""
    pos, rot, lin, ang = ground_truth()
    mask = torch.ones(pos.shape[:2], dtype=torch.bool)
    forcing = torch.tensor([True, False, True])
    p_hat, _ = losses.integrate_root(lin, ang + 0.3, pos[:, 0], rot[:, 0], 1 / FPS, rot, forcing)
    per_window = [float(losses.trajectory_consistency_loss(p_hat[i:i + 1], pos[i:i + 1], mask[i:i + 1]))
                  for i in range(3)]
    assert per_window[0] < 1e-10 and per_window[2] < 1e-10 and per_window[1] > 1e-4


def test_gram_schmidt_stays_in_so3() -> None:
    mats = tgeo.gram_schmidt(torch.randn(100, 3), torch.randn(100, 3))
    eye = torch.eye(3, dtype=mats.dtype)
    assert torch.allclose(mats.transpose(-1, -2) @ mats, eye.expand_as(mats), atol=1e-5)
    assert torch.allclose(torch.linalg.det(mats), torch.ones(100), atol=1e-5)
    _, rot, _, ang = ground_truth(frames=300, windows=1)
    _, r_hat = losses.integrate_root(torch.zeros(1, 300, 3, dtype=torch.float64), ang * 3, rot[:, 0], rot[:, 0],
                                     1 / FPS)
    gram = r_hat.transpose(-1, -2) @ r_hat
    assert torch.allclose(gram, torch.eye(3, dtype=gram.dtype).expand_as(gram), atol=1e-9)


def test_instantaneous_loss_skips_padding() -> None:
    pred, target = torch.zeros(2, 5, 4), torch.zeros(2, 5, 4)
    target[:, 3:] = 100.0
    mask = torch.tensor([[True] * 3 + [False] * 2] * 2)
    assert float(losses.instantaneous_loss(pred, target, mask)) == 0.0
    assert float(losses.instantaneous_loss(pred, target, torch.ones(2, 5, dtype=torch.bool))) > 0


def test_schedules() -> None:
    assert losses.curriculum_weight(0, 100, 2.0) == 0.0
    assert losses.curriculum_weight(50, 100, 2.0) == 1.0 and losses.curriculum_weight(500, 100, 2.0) == 2.0
    assert losses.teacher_forcing_ratio(0, 100) == 1.0 and losses.teacher_forcing_ratio(100, 100) == 0.0
