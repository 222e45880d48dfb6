"""The kinematic tree of a MuJoCo model as plain arrays, shared by the NumPy and torch FK.

Conventions (same as MuJoCo's ``mj_kinematics``): bodies are in topological order (parent before
child); a body's frame is its parent's frame moved by ``body_pos``/``body_quat``, then each of its
joints is applied in order; hinge/slide angles are measured from ``qpos0`` (the joint ``ref``).
The generalised coordinates here are ``root_pos`` (3), ``root_quat_wxyz`` (4) and ``dof_pos`` (N):
the free root joint plus every hinge/slide joint in MuJoCo joint order.
"""

from __future__ import annotations

from adamorph.errors import InputError

from dataclasses import dataclass, fields

import mujoco
import numpy as np

HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
FREE = int(mujoco.mjtJoint.mjJNT_FREE)


class KinematicsError(InputError):
    """The model has a joint layout the FK does not support."""


@dataclass(frozen=True)
class KinematicTree:
    body_names: tuple[str, ...]
    parent: np.ndarray  # (nbody,) parent body id; -1 for the world
    body_pos: np.ndarray  # (nbody, 3) offset in the parent frame
    body_quat: np.ndarray  # (nbody, 4) wxyz rotation relative to the parent
    root_body: int  # the body carrying the free joint
    joint_names: tuple[str, ...]  # (N,) hinge/slide joints = the dof vector
    joint_type: np.ndarray  # (N,) HINGE or SLIDE
    joint_body: np.ndarray  # (N,) body id of each dof joint
    joint_axis: np.ndarray  # (N, 3) axis in the body frame
    joint_anchor: np.ndarray  # (N, 3) anchor in the body frame
    joint_ref: np.ndarray  # (N,) qpos0 of each dof joint (zero pose)
    joint_qposadr: np.ndarray  # (N,) address in MuJoCo's qpos, for tests and conversion
    body_joints: tuple[tuple[int, ...], ...]  # dof indices of each body's joints, in order
    ancestor: np.ndarray  # (nbody, N) bool: dof joint k moves body b
    under_root: np.ndarray  # (nbody,) bool: the free root joint moves body b

    @property
    def nbody(self) -> int:
        return len(self.body_names)

    @property
    def ndof(self) -> int:
        return len(self.joint_names)

    def body_id(self, name: str) -> int:
        return self.body_names.index(name)


def tree_from_model(model: mujoco.MjModel) -> KinematicTree:
    """Extract the tree; requires exactly one free joint (the root) and hinge/slide elsewhere."""
    free = [j for j in range(model.njnt) if model.jnt_type[j] == FREE]
    if len(free) != 1:
        raise KinematicsError(f"expected one free root joint, found {len(free)}")
    root_body = int(model.jnt_bodyid[free[0]])
    if model.body_parentid[root_body] != 0:
        raise KinematicsError("the free joint must be on a child of the world body")
    dof_joints = [j for j in range(model.njnt) if j != free[0]]
    for j in dof_joints:
        if model.jnt_type[j] not in (HINGE, SLIDE):
            raise KinematicsError(f"joint '{model.joint(j).name}' is not hinge/slide")
    body_joints: list[list[int]] = [[] for _ in range(model.nbody)]
    for k, j in enumerate(dof_joints):
        body_joints[model.jnt_bodyid[j]].append(k)
    parent = model.body_parentid.astype(np.int64).copy()
    parent[0] = -1
    ancestor = np.zeros((model.nbody, len(dof_joints)), dtype=bool)
    for b in range(1, model.nbody):
        ancestor[b] = ancestor[parent[b]]
        ancestor[b, body_joints[b]] = True
    under_root = np.zeros(model.nbody, dtype=bool)
    for b in range(1, model.nbody):
        under_root[b] = b == root_body or under_root[parent[b]]
    qposadr = model.jnt_qposadr[dof_joints]
    return KinematicTree(
        body_names=tuple(model.body(b).name for b in range(model.nbody)),
        parent=parent,
        body_pos=model.body_pos.copy(),
        body_quat=model.body_quat.copy(),
        root_body=root_body,
        joint_names=tuple(model.joint(j).name for j in dof_joints),
        joint_type=model.jnt_type[dof_joints].astype(np.int64),
        joint_body=model.jnt_bodyid[dof_joints].astype(np.int64),
        joint_axis=model.jnt_axis[dof_joints].copy(),
        joint_anchor=model.jnt_pos[dof_joints].copy(),
        joint_ref=model.qpos0[qposadr].copy(),
        joint_qposadr=qposadr.astype(np.int64),
        body_joints=tuple(tuple(b) for b in body_joints),
        ancestor=ancestor,
        under_root=under_root,
    )


def tree_to_arrays(tree: KinematicTree) -> dict[str, np.ndarray]:
    """The tree as plain arrays (``np.savez`` without pickles); ``tree_from_arrays`` inverts it."""
    arrays = {f.name: np.asarray(getattr(tree, f.name)) for f in fields(tree)
              if f.name not in ("body_names", "joint_names", "body_joints")}
    arrays["body_names"] = np.array(tree.body_names, dtype=np.str_)
    arrays["joint_names"] = np.array(tree.joint_names, dtype=np.str_)
    arrays["body_joints_flat"] = np.array([k for joints in tree.body_joints for k in joints], dtype=np.int64)
    arrays["body_joints_count"] = np.array([len(joints) for joints in tree.body_joints], dtype=np.int64)
    return arrays


def tree_from_arrays(arrays: dict[str, np.ndarray]) -> KinematicTree:
    counts = arrays["body_joints_count"]
    starts = np.concatenate([[0], np.cumsum(counts)])
    flat = arrays["body_joints_flat"]
    plain = {f.name: arrays[f.name] for f in fields(KinematicTree)
             if f.name not in ("body_names", "joint_names", "body_joints", "root_body")}
    return KinematicTree(body_names=tuple(str(n) for n in arrays["body_names"]),
                         joint_names=tuple(str(n) for n in arrays["joint_names"]),
                         body_joints=tuple(tuple(int(k) for k in flat[a:b]) for a, b in zip(starts[:-1], starts[1:])),
                         root_body=int(arrays["root_body"]), **plain)
