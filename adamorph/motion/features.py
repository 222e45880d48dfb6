"""Canonical base-frame features (paper, Preliminaries C / Method A) and their inverse.

For every frame t (dt = 1 / fps):

    v_t = R_t^T (p_t - p_{t-1}) / dt          base-frame linear velocity  (m/s)
    w_t = vee(log(R_{t-1}^T R_t)) / dt         base-frame angular velocity (rad/s)
    g_t = R_t^T [0, 0, -1]                     projected gravity (unit, unnormalised by design)
    J_t = 6D(local rotation) of joints 1..21   first two columns of each matrix

First frame: there is no p_{-1}; frame 0 repeats frame 1's v and w (so a clip does not start with
an artificial stop). Dead reckoning never reads frame 0's velocities: it starts from the given
(p_0, R_0) and integrates t = 1..T-1:

    R_t = GS(R_{t-1} exp(w_t dt)),  p_t = p_{t-1} + R_t v_t dt

where GS is Gram-Schmidt re-orthonormalisation (the paper's SO(3) projection).

For humans the base frame is the SMPL pelvis frame (x left, y up, z forward): a person standing
upright has g = (0, -1, 0) and walks along +z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adamorph import geometry as geo

GRAVITY_WORLD = np.array([0.0, 0.0, -1.0])


@dataclass
class CanonicalFeatures:
    linear_velocity: np.ndarray  # (T, 3) m/s, base frame
    angular_velocity: np.ndarray  # (T, 3) rad/s, base frame
    projected_gravity: np.ndarray  # (T, 3) unit vector, base frame
    joint_rot6d: np.ndarray  # (T, J, 6) local joint rotations in 6D

    def as_array(self) -> np.ndarray:
        """(T, 9 + 6J) model input x_t = [v_t, w_t, g_t, J_t] (paper eq. 2)."""
        num_frames = self.linear_velocity.shape[0]
        return np.concatenate(
            [self.linear_velocity, self.angular_velocity, self.projected_gravity,
             self.joint_rot6d.reshape(num_frames, -1)], axis=1)


def root_velocities(position: np.ndarray, rotation: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame (v_t, w_t) for a root track; frame 0 copies frame 1 (see module docstring)."""
    num_frames = position.shape[0]
    lin = np.zeros((num_frames, 3))
    ang = np.zeros((num_frames, 3))
    if num_frames >= 2:
        world_vel = np.diff(position, axis=0) * fps
        lin[1:] = np.einsum("tji,tj->ti", rotation[1:], world_vel)  # R_t^T v_world
        rel = np.swapaxes(rotation[:-1], -1, -2) @ rotation[1:]
        ang[1:] = geo.so3_log(rel) * fps
        lin[0], ang[0] = lin[1], ang[1]
    return lin, ang


def projected_gravity(rotation: np.ndarray) -> np.ndarray:
    return np.einsum("tji,j->ti", rotation, GRAVITY_WORLD)


def compute_features(root_position: np.ndarray, root_rotation: np.ndarray,
                     local_rotations: np.ndarray, fps: float) -> CanonicalFeatures:
    lin, ang = root_velocities(root_position, root_rotation, fps)
    return CanonicalFeatures(
        linear_velocity=lin,
        angular_velocity=ang,
        projected_gravity=projected_gravity(root_rotation),
        joint_rot6d=geo.matrix_to_rot6d(local_rotations),
    )


def dead_reckon(linear_velocity: np.ndarray, angular_velocity: np.ndarray, fps: float,
                start_position: np.ndarray, start_rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integrate base-frame velocities into a world trajectory (positions (T,3), rotations (T,3,3)).

    A sequential scan: each step depends on the previous orientation, so only time is looped.
    """
    num_frames = linear_velocity.shape[0]
    dt = 1.0 / fps
    steps = geo.so3_exp(angular_velocity * dt)  # all exp maps at once, outside the loop
    rotation = np.empty((num_frames, 3, 3))
    position = np.empty((num_frames, 3))
    rotation[0] = start_rotation
    position[0] = start_position
    for t in range(1, num_frames):
        rotation[t] = geo.orthonormalize(rotation[t - 1] @ steps[t])
        position[t] = position[t - 1] + rotation[t] @ linear_velocity[t] * dt
    return position, rotation


# Dead reckoning with a predicted gravity (the model's output): a complementary filter. The
# orientation is integrated from w as above (the path the training losses integrate), then tilted
# a fraction ``gain`` of the way towards the predicted gravity every frame, so roll and pitch
# cannot drift on long clips while the frame-to-frame motion stays that of w (holding the predicted
# gravity exactly lets its frame-to-frame noise turn the velocity; comparison in docs/model.md).
GRAVITY_GAIN = 0.05


def _filter(position: np.ndarray, rotation: np.ndarray, linear: np.ndarray, angular: np.ndarray,
            gravity: np.ndarray, fps: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Compiled: the scan is sequential in time, and numpy's per-call overhead on 3x3 arrays made
    it most of a retarget's time (docs/model.md, "Speed")."""
    def f64(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=np.float64)

    count, frames = linear.shape[:2]
    out_position, out_rotation = np.empty((count, frames, 3)), np.empty((count, frames, 3, 3))
    from adamorph.motion.filter_kernel import complementary_filter  # noqa: PLC0415 (numba on first use)

    complementary_filter(f64(position), f64(rotation), f64(linear), f64(angular), f64(gravity), float(fps),
                         float(gain), out_position, out_rotation)
    return out_position, out_rotation


def dead_reckon_step(position: np.ndarray, rotation: np.ndarray, linear_velocity: np.ndarray,
                     angular_velocity: np.ndarray, gravity: np.ndarray, fps: float,
                     gain: float = GRAVITY_GAIN) -> tuple[np.ndarray, np.ndarray]:
    """One frame of ``dead_reckon_with_gravity`` for a stack (..., 3) / (..., 3, 3) of roots."""
    lead = np.shape(position)[:-1]

    def rows(a: np.ndarray) -> np.ndarray:
        return np.asarray(a, dtype=np.float64).reshape(-1, 1, 3)

    new_position, new_rotation = _filter(np.reshape(position, (-1, 3)), np.reshape(rotation, (-1, 3, 3)),
                                         rows(linear_velocity), rows(angular_velocity), rows(gravity), fps, gain)
    return new_position.reshape(lead + (3,)), new_rotation.reshape(lead + (3, 3))


def dead_reckon_with_gravity(linear_velocity: np.ndarray, angular_velocity: np.ndarray, gravity: np.ndarray,
                             fps: float, start_position: np.ndarray, start_rotation: np.ndarray,
                             gain: float = GRAVITY_GAIN) -> tuple[np.ndarray, np.ndarray]:
    """Positions (T, 3) and rotations (T, 3, 3) from base-frame v, w and a projected gravity per
    frame (the complementary filter above); frame 0 is the start pose."""
    position = np.empty((linear_velocity.shape[0], 3))
    rotation = np.empty((linear_velocity.shape[0], 3, 3))
    position[0], rotation[0] = start_position, start_rotation
    if len(position) > 1:
        steps = _filter(np.reshape(start_position, (1, 3)), np.reshape(start_rotation, (1, 3, 3)),
                        linear_velocity[None, 1:], angular_velocity[None, 1:], gravity[None, 1:], fps, gain)
        position[1:], rotation[1:] = steps[0][0], steps[1][0]
    return position, rotation
