"""Compose a robot file from a compiled model and a chosen body map.

Everything numeric (rest offsets, segment scales, toe/heel points) is measured from the model's
zero pose, so hand-written maps and guessed starter maps get the same treatment.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np

from adamorph.motion.skeleton import JOINT_INDEX, SMPL_BODY_JOINTS, load_embedded_body_model
from adamorph.robots.measure import ARM_SEGMENTS, arm_rest_offset, facing_frame, foot_contacts, rest_offset, zero_pose
from adamorph.robots.spec import AssetSpec
from adamorph.robots.tree import KinematicTree, tree_from_model

# (position weight, orientation weight): end effectors and the pelvis matter most for position,
# the pelvis/torso/feet for orientation (balance and facing).
DEFAULT_WEIGHTS: dict[str, tuple[float, float]] = {
    "pelvis": (1.0, 1.0), "spine1": (0.3, 0.3), "spine2": (0.3, 0.3), "spine3": (0.5, 0.5),
    "neck": (0.3, 0.1), "head": (0.5, 0.2),
    "left_hip": (0.5, 0.1), "right_hip": (0.5, 0.1), "left_knee": (1.0, 0.1), "right_knee": (1.0, 0.1),
    "left_ankle": (1.0, 0.5), "right_ankle": (1.0, 0.5), "left_foot": (1.0, 0.5), "right_foot": (1.0, 0.5),
    "left_collar": (0.2, 0.1), "right_collar": (0.2, 0.1),
    "left_shoulder": (0.5, 0.1), "right_shoulder": (0.5, 0.1), "left_elbow": (1.0, 0.1),
    "right_elbow": (1.0, 0.1), "left_wrist": (1.0, 0.3), "right_wrist": (1.0, 0.3),
}  # fmt: skip


def _length(points: dict[str, np.ndarray], chain: tuple[str, ...]) -> float | None:
    """Length of the polyline through ``chain``; None if a joint is missing or two coincide
    (H1's wrist mapped onto its elbow link)."""
    if not all(c in points for c in chain):
        return None
    parts = [float(np.linalg.norm(points[a] - points[b])) for a, b in zip(chain, chain[1:])]
    return sum(parts) if min(parts) > 1e-6 else None


def joint_centre(tree: KinematicTree, body_pos: np.ndarray, body_rot: np.ndarray, body: int) -> np.ndarray:
    """World point (zero pose) where ``body``'s own joint sits, or its origin if it has none."""
    joints = tree.body_joints[body]
    if not joints:
        return body_pos[body]
    return body_pos[body] + body_rot[body] @ tree.joint_anchor[joints[0]]


def segment_length_ratios(centres: dict[str, np.ndarray]) -> dict[str, float]:
    """Robot/SMPL-neutral length ratios for legs (hip-knee-ankle), arms (shoulder-elbow-wrist)
    and torso (hip joints -> shoulder joints, height), from the joint centres of mapped joints.

    Joint centres, not body origins: a link origin can sit far from its joint (TALOS's base_link
    27 cm above the hips, Alexander's hip-roll link 16 cm behind the hip). A segment the robot
    lacks takes the mean of the limbs' ratios."""
    rest = load_embedded_body_model().rest_joints(np.zeros(10))
    human = {j: rest[JOINT_INDEX[j]] for j in SMPL_BODY_JOINTS}
    ratios: dict[str, list[float]] = {"legs": [], "torso": [], "arms": []}
    for side in ("left", "right"):
        for seg, chain in (("legs", ("hip", "knee", "ankle")), ("arms", ("shoulder", "elbow", "wrist"))):
            names = tuple(f"{side}_{c}" for c in chain)
            r, h = _length(centres, names), _length(human, names)
            if r and h:
                ratios[seg].append(r / h)
    hips, shoulders = ("left_hip", "right_hip"), ("left_shoulder", "right_shoulder")
    if all(j in centres for j in hips + shoulders):
        height = lambda points, joints, up: float(np.mean([points[j][up] for j in joints]))  # noqa: E731
        robot_torso = height(centres, shoulders, 2) - height(centres, hips, 2)
        ratios["torso"].append(robot_torso / (height(human, shoulders, 1) - height(human, hips, 1)))  # SMPL y is up
    measured = ratios["legs"] + ratios["arms"]
    fallback = float(np.mean(measured)) if measured else 1.0
    return {k: round(float(np.mean(v)) if v else fallback, 4) for k, v in ratios.items()}


def _fmt(v: np.ndarray | list[float]) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"


def _asset_lines(asset: AssetSpec) -> list[str]:
    if asset.kind == "mujoco_menagerie":
        lines = ['source = "mujoco_menagerie"  # downloaded on first use (needs a network once)',
                 f"robot = {json.dumps(asset.remote_name)}"]
        return lines + ([f"entry = {json.dumps(asset.remote_entry)}"] if asset.remote_entry else [])
    if asset.kind == "robot_descriptions":
        lines = ['source = "robot_descriptions"  # cloned on first use (needs a network once)',
                 f"description = {json.dumps(asset.remote_name)}"]
        return lines + ([f"attribute = {json.dumps(asset.remote_entry)}"] if asset.remote_entry else [])
    return [f"package = {json.dumps(asset.package)}", f"path = {json.dumps(asset.path)}"]


def compose_robot_toml(
    name: str,
    model: mujoco.MjModel,
    asset: AssetSpec,
    root_body: str,
    body_map: dict[str, str],
    feet: dict[str, str],
    maker: str,
    licence: str,
    description: str = "",
    default_dof: dict[str, float] | None = None,
) -> str:
    """TOML text of a robot file; ``body_map`` maps SMPL joint -> robot body, ``feet`` side -> body."""
    tree = tree_from_model(model)
    missing = sorted((set(body_map.values()) | set(feet.values())) - set(tree.body_names))
    if missing:
        raise ValueError(f"{name}: bodies not in model: {', '.join(missing)}")
    pos, rot = zero_pose(tree)
    points = {j: pos[tree.body_id(b)] for j, b in body_map.items()}
    centres = {j: joint_centre(tree, pos, rot, tree.body_id(b)) for j, b in body_map.items()}
    dof_ids = [model.joint(n).id for n in tree.joint_names]
    ranges = np.where(model.jnt_limited[dof_ids].astype(bool)[:, None], model.jnt_range[dof_ids], [-np.inf, np.inf])
    if "left_hip" in points and "right_hip" in points:
        facing = facing_frame(points["left_hip"], points["right_hip"])
    else:
        facing = facing_frame(pos[tree.body_id(feet["left"])], pos[tree.body_id(feet["right"])])
    forward, left = facing[:, 0], facing[:, 1]
    lines = [
        "# Robot file for adamorph (see robots/README.md). Offsets/scales/contacts measured from the model.",
        f"name = {json.dumps(name)}",
        f"maker = {json.dumps(maker)}",
        f"licence = {json.dumps(licence)}",
        f"description = {json.dumps(description)}",
        f"root_body = {json.dumps(root_body)}",
        "",
        "[asset]",
        *_asset_lines(asset),
        f"format = {json.dumps(asset.format)}",
        f"add_free_joint = {'true' if asset.add_free_joint else 'false'}",
    ]
    if asset.edits.min_mass_kg or asset.edits.min_inertia_kg_m2:
        lines += ["min_mass_kg = %g  # some moving links have no mass or a degenerate inertia" % asset.edits.min_mass_kg,
                  "min_inertia_kg_m2 = %g" % asset.edits.min_inertia_kg_m2]
    if asset.package_dirs:
        dirs = ", ".join(f"{json.dumps(k)} = {json.dumps(v)}" for k, v in asset.package_dirs.items())
        lines.append(f"package_dirs = {{ {dirs} }}")
    scale = segment_length_ratios(centres)
    lines += ["", "[scale]  # robot / SMPL-neutral segment length"]
    lines += [f"{k} = {v}" for k, v in scale.items()]
    for side in ("left", "right"):
        fid = tree.body_id(feet[side])
        toe, heel = foot_contacts(model, tree, fid, forward)
        lines += ["", "[[feet]]", f'side = "{side}"', f"body = {json.dumps(feet[side])}"]
        lines += [f"toe = {_fmt(toe)}", f"heel = {_fmt(heel)}"]
    if default_dof:
        lines += ["", "[default_dof]"] + [f"{json.dumps(k)} = {v}" for k, v in default_dof.items()]
    for joint in SMPL_BODY_JOINTS:
        if joint not in body_map:
            continue
        bid = tree.body_id(body_map[joint])
        side, _, part = joint.partition("_")
        offset = None
        if part in ARM_SEGMENTS and side in ("left", "right"):
            arm = {p: (tree.body_id(body_map[f"{side}_{p}"]), np.zeros(3))
                   for p in ("shoulder", "elbow", "wrist") if f"{side}_{p}" in body_map}
            offset = arm_rest_offset(tree, ranges, facing, side, part, arm)
        if offset is None:
            offset = rest_offset(rot[bid], facing)
        pw, ow = DEFAULT_WEIGHTS[joint]
        lines += [
            "",
            f"[map.{joint}]",
            f"body = {json.dumps(body_map[joint])}",
            f"position_weight = {pw}",
            f"orientation_weight = {ow}",
            f"rest_offset_wxyz = {_fmt(offset)}",
        ]
    return "\n".join(lines) + "\n"
