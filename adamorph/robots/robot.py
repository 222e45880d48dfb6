"""A loaded robot: static MuJoCo model, dof layout, limits, size and the checked human->robot map."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property, partial
from pathlib import Path

import mujoco
import numpy as np

from adamorph.robots.assets import AssetError, fetch_network_model, locate_asset
from adamorph.robots.kinematics import FKResult, forward_kinematics_full, jacobians
from adamorph.robots.measure import standing_height
from adamorph.robots.model_cache import cached_arrays, cached_compile
from adamorph.robots.spec import NETWORK_SOURCES, RobotSpec
from adamorph.robots.tree import KinematicsError, KinematicTree, tree_from_arrays, tree_from_model, tree_to_arrays


@dataclass(frozen=True, eq=False)
class Robot:
    """A robot file checked against its model. Kinematics (``tree``, ranges, size) come from a
    small cached summary; the MuJoCo model itself (``model``: meshes, geoms, for collisions,
    rendering and MuJoCo's FK) is loaded on first use."""

    spec: RobotSpec
    load_model: Callable[[], mujoco.MjModel] = field(repr=False)
    tree: KinematicTree
    joint_ranges: np.ndarray  # (N, 2): the model's, narrowed by the file's joint_limits; unlimited: (-inf, inf)
    height: float  # metres, zero pose: top of the model minus the lowest foot contact point
    mass: float  # kg, all bodies
    map_body_ids: np.ndarray = field(repr=False)  # (M,) body ids for spec.body_map order
    foot_body_ids: np.ndarray = field(repr=False)  # (2,) left, right
    qpos0: np.ndarray = field(repr=False)  # MuJoCo's qpos0 (the free root's entries included)
    root_qpos_adr: int = 0  # where the free root joint's 7 values start in qpos

    @cached_property
    def model(self) -> mujoco.MjModel:
        """The static MuJoCo model (make your own MjData); loaded from the model cache on first use."""
        return self.load_model()

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.tree.joint_names

    @property
    def dof(self) -> int:
        return self.tree.ndof

    @property
    def mapped_smpl_joints(self) -> tuple[str, ...]:
        return tuple(t.smpl_joint for t in self.spec.body_map)

    @property
    def position_weights(self) -> np.ndarray:
        return np.array([t.position_weight for t in self.spec.body_map])

    @property
    def orientation_weights(self) -> np.ndarray:
        return np.array([t.orientation_weight for t in self.spec.body_map])

    @property
    def tracked_points(self) -> np.ndarray:
        """(M, 3) body-frame point of each mapped body that tracks its SMPL joint."""
        return np.array([t.point_m for t in self.spec.body_map], dtype=np.float64)

    @property
    def rest_offsets_wxyz(self) -> np.ndarray:
        return np.array([t.rest_offset_wxyz for t in self.spec.body_map])

    @property
    def foot_points(self) -> np.ndarray:
        """(2, 2, 3): [left, right] x [toe, heel] in the foot body frames."""
        return np.array([[f.toe, f.heel] for f in self.spec.feet])

    @cached_property
    def default_dof_pos(self) -> np.ndarray:
        """(N,) nominal pose: the model's zero pose with the file's ``default_dof`` applied, moved
        into the joint ranges (iCub's elbows cannot straighten to zero)."""
        q = self.tree.joint_ref.copy()
        for joint, value in self.spec.default_dof.items():
            q[self.joint_names.index(joint)] = value
        return np.clip(q, self.joint_ranges[:, 0], self.joint_ranges[:, 1])

    @cached_property
    def sole_frames(self) -> np.ndarray:
        """(2, 3, 3) [left, right] sole axes in each foot body's frame, as columns: forward (heel
        -> toe), left, and the sole normal (world up in the default posture, in which the robot
        stands with its feet flat)."""
        fk = forward_kinematics_full(self.tree, np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0, 0.0]]),
                                     self.default_dof_pos[None])
        normal = np.einsum("kji,j->ki", fk.body_rot[0, self.foot_body_ids], np.array([0.0, 0.0, 1.0]))
        forward = self.foot_points[:, 0] - self.foot_points[:, 1]
        forward -= np.sum(forward * normal, axis=1, keepdims=True) * normal
        forward /= np.linalg.norm(forward, axis=1, keepdims=True)
        return np.stack([forward, np.cross(normal, forward), normal], axis=-1)

    def fk(
        self, root_pos: np.ndarray, root_quat_wxyz: np.ndarray, dof_pos: np.ndarray, all_bodies: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mapped-body (or all-body) world positions (T,B,3) and rotations (T,B,3,3)."""
        fk = forward_kinematics_full(self.tree, root_pos, root_quat_wxyz, dof_pos)
        ids = slice(None) if all_bodies else self.map_body_ids
        return fk.body_pos[:, ids], fk.body_rot[:, ids]

    def fk_full(self, root_pos: np.ndarray, root_quat_wxyz: np.ndarray, dof_pos: np.ndarray) -> FKResult:
        return forward_kinematics_full(self.tree, root_pos, root_quat_wxyz, dof_pos)

    def mapped_jacobians(self, fk: FKResult) -> tuple[np.ndarray, np.ndarray]:
        """Position/rotation Jacobians (T,M,3,6+N) of the mapped bodies (see kinematics.jacobians)."""
        return jacobians(self.tree, fk, self.map_body_ids)

    def torch_fk(self, dtype=None):  # -> TorchFK; torch imported lazily (numpy users skip it)
        import torch

        from adamorph.robots.kinematics_torch import TorchFK

        return TorchFK(self.tree, dtype=dtype or torch.float64)

    def qpos(self, root_pos: np.ndarray, root_quat_wxyz: np.ndarray, dof_pos: np.ndarray) -> np.ndarray:
        """MuJoCo qpos for one frame (for mj_kinematics, rendering, export)."""
        q = self.qpos0.copy()
        adr = self.root_qpos_adr
        q[adr : adr + 3] = root_pos
        q[adr + 3 : adr + 7] = root_quat_wxyz
        q[self.tree.joint_qposadr] = dof_pos
        return q


def asset_path(spec: RobotSpec) -> tuple[Path, Path]:
    """The model file and the folder its ``package_dirs`` are relative to."""
    if spec.asset.kind in NETWORK_SOURCES:
        return fetch_network_model(spec.asset.kind, spec.asset.remote_name, spec.asset.remote_entry, spec.asset.format)
    if not spec.asset.package:  # a user's own file, e.g. from `robots add`
        path = (spec.source.parent / spec.asset.path).resolve()
        if not path.is_file():
            raise AssetError(f"asset file '{path}' not found")
        return path, path.parent
    path = locate_asset(spec.asset.package, spec.asset.path)
    root = path
    for _ in Path(spec.asset.path).parts:
        root = root.parent
    return path, root


def _summarise(model: mujoco.MjModel, spec: RobotSpec) -> dict[str, np.ndarray]:
    """What a robot needs of its compiled model, as plain arrays for the model cache."""
    tree = tree_from_model(model)
    dof_joint_ids = [model.joint(n).id for n in tree.joint_names]
    limited = model.jnt_limited[dof_joint_ids].astype(bool)
    free = int(model.body_jntadr[tree.root_body])
    arrays = {f"tree_{k}": v for k, v in tree_to_arrays(tree).items()}
    arrays.update(model_ranges=np.where(limited[:, None], model.jnt_range[dof_joint_ids], [-np.inf, np.inf]),
                  mass=np.array(float(model.body_mass.sum())), qpos0=model.qpos0.copy(),
                  root_qpos_adr=np.array(int(model.jnt_qposadr[free])))
    names = tree.body_names
    if all(f.body in names for f in spec.feet):  # else build_robot reports the missing body
        foot_ids = np.array([names.index(f.body) for f in spec.feet])
        arrays["height"] = np.array(standing_height(model, tree, foot_ids, np.array([[f.toe, f.heel] for f in spec.feet])))
    return arrays


def build_robot(spec: RobotSpec) -> Robot:
    """Check every name in the robot file against its model; kinematics from the cached summary."""
    try:
        path, base = asset_path(spec)
        package_dirs = {k: base / v for k, v in spec.asset.package_dirs.items()}
        compile_args = (path, spec.asset.format, spec.root_body, package_dirs, spec.asset.add_free_joint, spec.source,
                        spec.asset.edits)
        summary, compiled = cached_arrays(*compile_args, summarise=partial(_summarise, spec=spec))
        tree = tree_from_arrays({k[len("tree_"):]: v for k, v in summary.items() if k.startswith("tree_")})
    except (AssetError, KinematicsError) as exc:
        raise spec.error(str(exc)) from exc
    if tree.body_names[tree.root_body] != spec.root_body:
        raise spec.error(f"root_body '{spec.root_body}' is not the floating body '{tree.body_names[tree.root_body]}'")

    def body_id(name: str, where: str) -> int:
        if name not in tree.body_names:
            raise spec.error(f"{where}: body '{name}' not in model")
        return tree.body_id(name)

    map_ids = np.array([body_id(t.body, f"map.{t.smpl_joint}") for t in spec.body_map])
    foot_ids = np.array([body_id(f.body, f"feet.{f.side}") for f in spec.feet])
    for joint in spec.default_dof:
        if joint not in tree.joint_names:
            raise spec.error(f"default_dof: joint '{joint}' is not a hinge/slide joint of the model")
    ranges = summary["model_ranges"].copy()
    for joint, (lo, hi) in spec.joint_limits.items():
        # Narrowing only: the file keeps a retarget human-like (one bending direction for an
        # elbow the hardware can bend both ways) or gives limits to a model without any; it
        # never allows what the robot cannot do.
        if joint not in tree.joint_names:
            raise spec.error(f"joint_limits: joint '{joint}' is not a hinge/slide joint of the model")
        k = tree.joint_names.index(joint)
        model_lo, model_hi = ranges[k]
        if lo < model_lo - 1e-9 or hi > model_hi + 1e-9:
            raise spec.error(f"joint_limits: {joint} = [{lo}, {hi}] is wider than the model's range "
                             f"[{model_lo:.4g}, {model_hi:.4g}] (it may only narrow it)")
        ranges[k] = (lo, hi)
    for joint, value in spec.default_dof.items():
        lo, hi = ranges[tree.joint_names.index(joint)]
        if not lo <= value <= hi:
            raise spec.error(f"default_dof: {joint} = {value} outside its range [{lo}, {hi}]")
    return Robot(
        spec=spec,
        load_model=partial(cached_compile, *compile_args) if compiled is None else (lambda: compiled),
        tree=tree,
        joint_ranges=ranges,
        height=float(summary["height"]),
        mass=float(summary["mass"]),
        map_body_ids=map_ids,
        foot_body_ids=foot_ids,
        qpos0=summary["qpos0"],
        root_qpos_adr=int(summary["root_qpos_adr"]),
    )
