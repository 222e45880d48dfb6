"""Batched forward kinematics (compiled: ``fk_kernel``) and Jacobians in NumPy, over whole clips.

The Jacobians are closed-form NumPy expressions over all frames, bodies and joints at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adamorph import geometry as geo
from adamorph.robots.tree import HINGE, KinematicTree


@dataclass(frozen=True)
class FKResult:
    body_pos: np.ndarray  # (T, nbody, 3) world positions of all bodies
    body_rot: np.ndarray  # (T, nbody, 3, 3) world rotations
    joint_axis: np.ndarray  # (T, N, 3) world axis of each dof joint
    joint_anchor: np.ndarray  # (T, N, 3) world anchor of each dof joint


def _skew3(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _times_const(m: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(T,3,3) @ constant (3,) or (3,3) as one BLAS call (batched matmul is much slower)."""
    return (m.reshape(-1, 3) @ c).reshape(m.shape[:-1] + c.shape[1:])


def forward_kinematics_full(
    tree: KinematicTree, root_pos: np.ndarray, root_quat_wxyz: np.ndarray, dof_pos: np.ndarray
) -> FKResult:
    """FK of every body for T frames: root_pos (T,3), root_quat_wxyz (T,4), dof_pos (T,N)."""
    from adamorph.robots.fk_kernel import body_frames  # noqa: PLC0415 (numba on first use)

    root_pos = np.ascontiguousarray(root_pos, dtype=np.float64).reshape(-1, 3)
    frames = root_pos.shape[0]
    root_rot = geo.quat_wxyz_to_matrix(np.asarray(root_quat_wxyz, dtype=np.float64).reshape(frames, 4))
    q = np.asarray(dof_pos, dtype=np.float64).reshape(frames, tree.ndof) - tree.joint_ref
    nb, nj = tree.nbody, tree.ndof
    pos, rot = np.empty((frames, nb, 3)), np.empty((frames, nb, 3, 3))
    axes, anchors = np.zeros((frames, nj, 3)), np.zeros((frames, nj, 3))
    body_frames(*_kernel_layout(tree), root_pos, np.ascontiguousarray(root_rot), np.ascontiguousarray(q),
                pos, rot, axes, anchors)
    return FKResult(pos, rot, axes, anchors)


def _kernel_layout(tree: KinematicTree) -> tuple:
    """The tree as the flat arrays ``fk_kernel.body_frames`` takes (kept per tree object)."""
    cached = _LAYOUTS.get(id(tree))
    if cached is not None and cached[0] is tree:
        return cached[1]
    counts = np.array([len(j) for j in tree.body_joints], dtype=np.int64)
    skew = np.array([_skew3(a) for a in tree.joint_axis]).reshape(-1, 3, 3)

    def f64(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=np.float64)

    layout = (np.ascontiguousarray(tree.parent, dtype=np.int64), f64(tree.body_pos),
              f64(geo.quat_wxyz_to_matrix(tree.body_quat)), int(tree.root_body),
              np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
              np.array([k for j in tree.body_joints for k in j], dtype=np.int64),
              np.ascontiguousarray(tree.joint_type == HINGE), f64(tree.joint_axis), f64(tree.joint_anchor),
              f64(skew), f64(skew @ skew))
    if len(_LAYOUTS) > 256:  # trees are few per process; this only bounds a pathological caller
        _LAYOUTS.clear()
    _LAYOUTS[id(tree)] = (tree, layout)
    return layout


_LAYOUTS: dict[int, tuple] = {}  # id(tree) -> (tree, layout); the tree is kept so the id stays its own


def forward_kinematics(
    tree: KinematicTree,
    root_pos: np.ndarray,
    root_quat_wxyz: np.ndarray,
    dof_pos: np.ndarray,
    body_ids: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T,B,3) and rotations (T,B,3,3) of ``body_ids`` (all bodies if None)."""
    fk = forward_kinematics_full(tree, root_pos, root_quat_wxyz, dof_pos)
    if body_ids is None:
        return fk.body_pos, fk.body_rot
    return fk.body_pos[:, body_ids], fk.body_rot[:, body_ids]


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def jacobians(
    tree: KinematicTree, fk: FKResult, body_ids: np.ndarray, points: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic Jacobians of mapped bodies w.r.t. the velocity ``[v_root, w_root, dof_vel]``.

    ``v_root`` is the root's linear velocity and ``w_root`` its angular velocity, both in the
    world frame (MuJoCo's free joint uses a body-frame angular velocity instead: multiply our
    columns 3:6 by the root rotation to compare). ``points`` (B,3) are body-frame offsets of the
    tracked points (default: body origins). Returns position (T,B,3,6+N) and rotation
    (T,B,3,6+N) Jacobians.
    """
    body_ids = np.asarray(body_ids)
    x = fk.body_pos[:, body_ids]  # (T,B,3)
    if points is not None:
        x = x + np.einsum("tbij,bj->tbi", fk.body_rot[:, body_ids], np.asarray(points, dtype=np.float64))
    frames, nb = x.shape[:2]
    mask = tree.ancestor[body_ids]  # (B,N)
    hinge = tree.joint_type == HINGE
    diff = x[:, :, None, :] - fk.joint_anchor[:, None, :, :]  # (T,B,N,3)
    axis = np.broadcast_to(fk.joint_axis[:, None], diff.shape)
    jp_dof = np.where(hinge[None, None, :, None], np.cross(axis, diff), axis) * mask[None, :, :, None]
    jr_dof = axis * (hinge[None, None, :, None] & mask[None, :, :, None])
    root = fk.body_pos[:, tree.root_body]
    jp = np.empty((frames, nb, 3, 6 + tree.ndof))
    jr = np.zeros_like(jp)
    jp[..., :3] = np.eye(3)
    jp[..., 3:6] = -_skew(x - root[:, None])  # w x r = -[r]x w
    jp[..., 6:] = np.swapaxes(jp_dof, -1, -2)
    jr[..., 3:6] = np.eye(3)
    jr[..., 6:] = np.swapaxes(jr_dof, -1, -2)
    # Static bodies hanging off the world (not under the root) do not move with it.
    static = ~tree.under_root[body_ids]
    jp[:, static, :, :6] = 0.0
    jr[:, static, :, :6] = 0.0
    return jp, jr
