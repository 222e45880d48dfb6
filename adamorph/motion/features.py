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


# Dead reckoning with a predicted gravity (the model's output): an orientation whose projected
# gravity is g factors uniquely as R = Yaw(psi) Tilt(g), Tilt(g) the smallest rotation taking g
# onto the world's down. Roll and pitch then come from g every frame and cannot drift; only the
# heading psi is integrated, psi_t = psi_{t-1} + yaw(Tilt_{t-1} exp(w_t dt) Tilt_t^T), which
# depends on predictions alone, so the whole scan is a cumulative sum (no per-frame loop).

def tilt_of_gravity(gravity: np.ndarray) -> np.ndarray:
    """(..., 3, 3) Tilt(g): the smallest rotation with Tilt g = [0, 0, -1] (so Tilt^T down = g)."""
    gravity = np.asarray(gravity, dtype=np.float64)
    flat = gravity.reshape(-1, 3)
    return geo.rotation_between(flat, np.broadcast_to(GRAVITY_WORLD, flat.shape)).reshape(gravity.shape + (3,))


def yaw_matrix(heading: np.ndarray) -> np.ndarray:
    c, s = np.cos(heading), np.sin(heading)
    out = np.zeros(np.shape(heading) + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


def _yaw_angle(mats: np.ndarray) -> np.ndarray:
    """Angle of the rotation about z nearest to each matrix."""
    return np.arctan2(mats[..., 1, 0] - mats[..., 0, 1], mats[..., 0, 0] + mats[..., 1, 1])


def heading_of(rotation: np.ndarray, gravity: np.ndarray | None = None) -> np.ndarray:
    """psi with R ~ Yaw(psi) Tilt(g), g = R^T down unless given."""
    rotation = np.asarray(rotation, dtype=np.float64)
    if gravity is None:
        gravity = np.einsum("...ji,j->...i", rotation, GRAVITY_WORLD)
    return _yaw_angle(rotation @ np.swapaxes(tilt_of_gravity(gravity), -1, -2))


def heading_increments(previous_tilt: np.ndarray, angular_velocity: np.ndarray, tilt: np.ndarray,
                       fps: float) -> np.ndarray:
    """yaw(Tilt_{t-1} exp(w_t / fps) Tilt_t^T) for aligned stacks (..., 3, 3), (..., 3), (..., 3, 3)."""
    step = geo.so3_exp(np.asarray(angular_velocity, dtype=np.float64) / fps)
    return _yaw_angle(previous_tilt @ step @ np.swapaxes(tilt, -1, -2))


def dead_reckon_with_gravity(linear_velocity: np.ndarray, angular_velocity: np.ndarray, gravity: np.ndarray,
                             fps: float, start_position: np.ndarray, start_heading: float
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Positions (T, 3) and rotations (T, 3, 3) from base-frame v, w and a projected gravity per
    frame (see above); frame 0 is (start_position, Yaw(start_heading) Tilt(g_0))."""
    tilt = tilt_of_gravity(gravity)
    heading = np.empty(len(tilt))
    heading[0] = start_heading
    if len(tilt) > 1:
        heading[1:] = start_heading + np.cumsum(heading_increments(tilt[:-1], angular_velocity[1:], tilt[1:], fps))
    rotation = yaw_matrix(heading) @ tilt
    steps = np.einsum("tij,tj->ti", rotation, linear_velocity) / fps
    steps[0] = 0.0
    position = np.asarray(start_position, dtype=np.float64) + np.cumsum(steps, axis=0)
    return position, rotation
