"""The training objective (paper, Method E): one function per term.

Shapes: N windows, T frames; y = [v, w, g, q] per frame (``network.ROOT_DIM`` + N_k values).
``mask`` (N, T) marks real frames (short clips are padded at the end; a causal model never
looks at the padding, and the losses skip it).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from adamorph.geometry import torch as tgeo


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    weights = mask.to(values.dtype)
    return (values * weights).sum() / weights.sum().clamp_min(1.0)


def instantaneous_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """L_inst (paper eq. 6): squared error of the standardised outputs (gravity raw), summed over
    the output dimensions, averaged over frames; divided by the dimension count so robots with
    many joints do not dominate the round-robin."""
    return _masked_mean(((pred - target) ** 2).mean(dim=-1), mask)


def integrate_root(linear_velocity: torch.Tensor, angular_velocity: torch.Tensor, start_position: torch.Tensor,
                   start_rotation: torch.Tensor, dt: float, forced_rotation: torch.Tensor | None = None,
                   forcing: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Differentiable dead reckoning (paper eqs. 7-8), from the ground-truth (p_0, R_0):

        R_t = GS(R_{t-1} exp(w_t dt)),   p_t = p_{t-1} + R'_t v_t dt

    with Gram-Schmidt after every step. Teacher forcing: where ``forcing`` (N,) is true, R'_t is
    ``forced_rotation`` (the ground truth), elsewhere the integrated R_t. Velocities are in
    physical units (m/s, rad/s); frame 0's are never used (as in ``motion.features``).
    Returns positions (N, T, 3) and rotations (N, T, 3, 3)."""
    steps = tgeo.so3_exp(angular_velocity * dt)  # (N, T, 3, 3), all at once
    rotations, positions = [start_rotation], [start_position]
    for t in range(1, linear_velocity.shape[1]):
        rotation = tgeo.orthonormalize(rotations[-1] @ steps[:, t])
        used = rotation
        if forcing is not None and forced_rotation is not None:
            used = torch.where(forcing[:, None, None], forced_rotation[:, t], rotation)
        positions.append(positions[-1] + (used @ linear_velocity[:, t, :, None])[..., 0] * dt)
        rotations.append(rotation)
    return torch.stack(positions, dim=1), torch.stack(rotations, dim=1)


def rotation_consistency_loss(rotations: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """L_rot (paper eq. 9): mean of 1 - (tr(R^T R_gt) - 1) / 2 over the integrated frames."""
    return _masked_mean(tgeo.geodesic_trace_loss(rotations, target), mask)


def trajectory_consistency_loss(positions: torch.Tensor, target: torch.Tensor, mask: torch.Tensor,
                                huber_m: float = 0.05) -> torch.Tensor:
    """L_traj (paper eq. 10): robust (Huber, ``huber_m`` metres) error of the displacement from
    the window's first frame, p_t - p_0, against the ground truth's."""
    predicted, wanted = positions - positions[:, :1], target - target[:, :1]
    per_frame = F.huber_loss(predicted, wanted, delta=huber_m, reduction="none").sum(dim=-1)
    return _masked_mean(per_frame, mask)


def curriculum_weight(step: int, ramp_steps: int, lambda_max: float) -> float:
    """lambda(s) (paper eq. 11): linear from 0 to ``lambda_max`` over ``ramp_steps``."""
    return lambda_max * min(1.0, step / max(1, ramp_steps))


def teacher_forcing_ratio(step: int, total_steps: int) -> float:
    """alpha(s): linear decay from 1 (always the ground-truth orientation) to 0 at the end."""
    return max(0.0, 1.0 - step / max(1, total_steps))
