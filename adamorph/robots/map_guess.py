"""Guess which robot bodies stand for the human's keypoints, from the kinematic tree's shape.

Structure and geometry at the zero pose decide; names only pick among candidates that the
structure allows (which of several joints is the elbow) and say which leg is the left one:

- legs: the two lowest joint chains whose common body lies well above the feet; that body (or
  the top of the rigid group it belongs to) is the pelvis;
- arms: the two chains that reach furthest to either side of the midline; the body where they
  branch is the chest (spine3), the highest remaining chain above it is the head;
- along a limb: the middle joint (knee, elbow) is the hinge furthest from both the pivot of the
  joints above it and the limb's end; the root body (hip, shoulder) is the first link whose
  origin sits near that pivot; the end (foot, wrist, head) is where the chain ends or branches
  into fingers;
- bodies without joints (sensor and tool frames) are never a limb part; a foot or hand is
  swapped only for a jointless body at its own origin that is heavier or, for a foot, has its
  z axis up.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np

from adamorph.robots.measure import geom_corners, subtree, zero_pose
from adamorph.robots.spec import RobotSpecError
from adamorph.robots.tree import HINGE, KinematicTree

UP = np.array([0.0, 0.0, 1.0])
# Keywords that name a limb's middle joint, matched against joint and body names.
MIDDLE_KEYWORDS = {
    "legs": ("knee", "shank", "shin", "calf", "kfe", "lower_leg"),
    "arms": ("elbow", "el", "forearm", "lower_arm"),
}
SAME_SITE_M = 0.01  # joints (or bodies) closer than this share one site
ROOT_REACH = 0.55  # a limb's root body lies within this many segment lengths of the pivot ...
ROOT_FORE_AFT = 0.25  # ... and within this many along the forward direction


def name_tokens(name: str) -> list[str]:
    """Lower-case words of a body/joint name, split at separators, digits and camel case
    (``LHipYawLink`` -> l, hip, yaw, link)."""
    words = re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+", name)
    return [w.lower() for w in words]


def body_side(name: str) -> str | None:
    """'left'/'right' from markers such as left_, l_, _L, Left, LHip, or None for none."""
    tokens = name_tokens(name)
    if "left" in tokens or "l" in tokens:
        return "left"
    if "right" in tokens or "r" in tokens:
        return "right"
    return None


def _name_matches(name: str, keywords: tuple[str, ...]) -> bool:
    tokens, low = name_tokens(name), name.lower()
    return any((kw in tokens) if len(kw) <= 3 else (kw in low) for kw in keywords)


@dataclass(frozen=True)
class Limb:
    """One leg or arm: its bodies from the trunk outwards and the hinge joints along them."""

    bodies: list[int]  # trunk (exclusive) -> end body (inclusive)
    joints: list[int]  # dof indices of the hinges on ``bodies``, proximal first
    end: int  # the end body: foot, or the hand where the fingers branch


class _Shape:
    """Zero-pose geometry of a compiled model and its tree."""

    def __init__(self, model: mujoco.MjModel, tree: KinematicTree) -> None:
        self.model, self.tree = model, tree
        self.pos, self.rot = zero_pose(tree)
        body = tree.joint_body
        self.anchor = self.pos[body] + np.einsum("kij,kj->ki", self.rot[body], tree.joint_anchor)
        axis = np.einsum("kij,kj->ki", self.rot[body], tree.joint_axis)
        self.axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
        self.children: list[list[int]] = [[] for _ in range(tree.nbody)]
        for b in range(1, tree.nbody):
            if tree.parent[b] > 0:
                self.children[tree.parent[b]].append(b)
        moving = np.array([len(j) > 0 for j in tree.body_joints])
        self.moving = moving
        self.moving_below = np.zeros(tree.nbody, dtype=bool)  # a hinge in the subtree below b
        for b in range(tree.nbody - 1, 0, -1):
            if tree.parent[b] > 0 and (moving[b] or self.moving_below[b]):
                self.moving_below[tree.parent[b]] = True

    def path(self, top: int, bottom: int) -> list[int]:
        """Bodies from ``top`` (exclusive) down to ``bottom`` (inclusive)."""
        chain = []
        while bottom not in (top, -1, 0):
            chain.append(bottom)
            bottom = int(self.tree.parent[bottom])
        return chain[::-1]

    def ancestors(self, body: int) -> list[int]:
        chain = [body]
        while self.tree.parent[chain[-1]] > 0:
            chain.append(int(self.tree.parent[chain[-1]]))
        return chain

    def common_ancestor(self, a: int, b: int) -> int:
        above = set(self.ancestors(a))
        return next(x for x in self.ancestors(b) if x in above)

    def rigid_top(self, body: int) -> int:
        """The body that carries ``body``'s rigid group: itself if it has a joint, else the first
        jointed ancestor or the root."""
        while not self.moving[body] and self.tree.parent[body] > 0:
            body = int(self.tree.parent[body])
        return body

    def moving_leaves(self) -> list[int]:
        return [b for b in range(1, self.tree.nbody) if self.moving[b] and not self.moving_below[b]]

    def limb(self, top: int, leaf: int) -> Limb:
        """The limb from ``top`` towards ``leaf``, ending where it branches (fingers) or at the leaf."""
        bodies = []
        for b in self.path(top, leaf):
            bodies.append(b)
            if sum(self.moving[c] or self.moving_below[c] for c in self.children[b]) > 1:
                break  # a hand whose fingers branch here
        joints = [k for b in bodies for k in self.tree.body_joints[b] if self.tree.joint_type[k] == HINGE]
        end = max((b for b in bodies if self.moving[b]), key=bodies.index)
        return Limb(bodies=bodies, joints=joints, end=end)

    def end_point(self, limb: Limb) -> np.ndarray:
        """The point of the limb's end (its subtree's bodies and geoms) furthest from its first joint."""
        inside = subtree(self.tree, limb.end)
        points = np.concatenate([self.pos[inside], geom_corners(self.model, self.tree, inside)])
        start = self.anchor[limb.joints[0]]
        return points[np.argmax(np.linalg.norm(points - start, axis=1))]

    def pivot(self, joints: list[int], lateral: np.ndarray) -> np.ndarray:
        """Where the joints' axes (nearly) meet: on the most sideways axis when one is sideways
        (a hip or shoulder flexion), else the least-squares point of all axes."""
        if not joints:
            raise ValueError("no joints")
        projectors = [np.eye(3) - np.outer(self.axis[k], self.axis[k]) for k in joints]
        sideways = max(joints, key=lambda k: abs(self.axis[k] @ lateral))
        if abs(self.axis[sideways] @ lateral) > 0.7:
            origin, direction = self.anchor[sideways], self.axis[sideways]
            a = sum(float((m @ direction) @ (m @ direction)) for m in projectors)
            b = sum(float((m @ direction) @ (m @ (origin - self.anchor[k]))) for k, m in zip(joints, projectors))
            return origin - direction * (b / a if a > 1e-9 else 0.0)
        lhs = sum(projectors)
        rhs = sum(m @ self.anchor[k] for k, m in zip(joints, projectors))
        if np.linalg.matrix_rank(lhs, tol=1e-6) < 3:
            return self.anchor[joints[0]].copy()
        return np.linalg.solve(lhs, rhs)

    def same_origin_swap(self, body: int, prefer_up: bool) -> int:
        """``body`` or a jointless body fixed below it at the same origin that is heavier (a
        foot below an ankle link) or, with ``prefer_up``, whose z axis is up where ``body``'s is not."""
        group, stack = [body], list(self.children[body])
        while stack:
            b = stack.pop()
            if not self.moving[b]:
                group.append(b)
                stack.extend(self.children[b])
        here = [b for b in group if np.linalg.norm(self.pos[b] - self.pos[body]) < SAME_SITE_M]
        upright = lambda b: bool(prefer_up and self.rot[b][2, 2] > 0.5)  # noqa: E731
        return max(here, key=lambda b: (upright(b), self.model.body_mass[b], b == body))


def _middle_joint(shape: _Shape, limb: Limb, kind: str, lateral: np.ndarray) -> tuple[int, int]:
    """Indices into ``limb.joints`` (two or more) of the knee or elbow and of the first joint at its site."""
    joints, end = limb.joints, shape.end_point(limb)
    scores = {}
    for i in range(1, len(joints)):
        centre = shape.pivot(joints[:i], lateral)
        here = shape.anchor[joints[i]]
        scores[i] = min(np.linalg.norm(here - centre), np.linalg.norm(end - here))
    named = [i for i in scores if any(_name_matches(n, MIDDLE_KEYWORDS[kind]) for n in
                                      (shape.tree.joint_names[joints[i]], shape.tree.body_names[shape.tree.joint_body[joints[i]]]))]
    reach = np.linalg.norm(end - shape.anchor[joints[0]])
    named = [i for i in named if scores[i] > 0.1 * reach]  # a name far from the middle is not trusted
    first = min(named) if named else max(scores, key=scores.__getitem__)
    site = [i for i in scores if np.linalg.norm(shape.anchor[joints[i]] - shape.anchor[joints[first]]) < SAME_SITE_M]
    # Of joints at one site, the one that bends the limb: its axis across the segment above it.
    upper = shape.anchor[joints[first]] - shape.pivot(joints[: min(site)], lateral)
    upper = upper / max(np.linalg.norm(upper), 1e-9)
    return min(site, key=lambda i: (abs(shape.axis[joints[i]] @ upper), i)), min(site)


def _limb_parts(shape: _Shape, limb: Limb, kind: str, lateral: np.ndarray) -> dict[str, int]:
    """Root, middle and end body of a limb ('hip'/'knee'/'ankle' or 'shoulder'/'elbow'/'wrist')."""
    names = ("hip", "knee", "ankle") if kind == "legs" else ("shoulder", "elbow", "wrist")
    middle, site = _middle_joint(shape, limb, kind, lateral)
    joints = limb.joints
    centre = shape.pivot(joints[:site], lateral)
    # A middle joint close to the root (T1's elbow pitch, 6 cm out) must not make every link look far.
    segment = max(np.linalg.norm(shape.anchor[joints[middle]] - centre),
                  np.linalg.norm(shape.end_point(limb) - centre) / 3)
    forward = np.cross(lateral, UP)
    middle_body = int(shape.tree.joint_body[joints[middle]])
    above = limb.bodies[: limb.bodies.index(middle_body)]
    candidates = [b for b in above if shape.moving[b]] or [middle_body]  # all on one multi-joint body
    end = middle_body
    for b in limb.bodies[limb.bodies.index(middle_body) + 1:]:
        if not shape.moving[b] and (shape.model.body_mass[b] > 1e-3 or shape.model.body_geomnum[b] > 0):
            break  # a rigid tool or sensor (TALOS's wrist force sensor): joints below it are the gripper's
        end = b if shape.moving[b] else end
    near = [b for b in candidates
            if np.linalg.norm(shape.pos[b] - centre) <= ROOT_REACH * segment
            and abs((shape.pos[b] - centre) @ forward) <= ROOT_FORE_AFT * segment]
    root = near[0] if near else min(candidates, key=lambda b: np.linalg.norm(shape.pos[b] - centre))
    parts = {names[0]: root, names[1]: middle_body}
    if end != middle_body:  # a joint below the middle one: the limb has an ankle/wrist
        parts[names[2]] = shape.same_origin_swap(end, prefer_up=kind == "legs")
    return parts


def _sides(shape: _Shape, a: Limb, b: Limb, reference: np.ndarray | None) -> tuple[Limb, Limb]:
    """(left, right) of two limbs: by name markers on their bodies and joints, else by geometry
    (``reference``: a known leftward direction; without one, +y, the URDF/MJCF convention)."""

    def votes(limb: Limb) -> int:
        names = [shape.tree.body_names[x] for x in limb.bodies]
        names += [shape.tree.joint_names[k] for k in limb.joints]
        sides = [body_side(n) for n in names]
        return sides.count("left") - sides.count("right")

    va, vb = votes(a), votes(b)
    if va != vb:
        return (a, b) if va > vb else (b, a)
    left = reference if reference is not None else np.array([0.0, 1.0, 0.0])
    return (a, b) if shape.pos[a.end] @ left >= shape.pos[b.end] @ left else (b, a)


def guess_body_map(model: mujoco.MjModel, tree: KinematicTree) -> tuple[dict[str, str], dict[str, str]]:
    """(SMPL joint -> body, side -> foot body) for a humanoid model at its zero pose."""
    shape = _Shape(model, tree)
    names = tree.body_names
    leaves = shape.moving_leaves()
    if len(leaves) < 2:
        raise RobotSpecError("cannot guess a foot body: the model has fewer than two jointed chains (legs)")
    low = sorted(leaves, key=lambda b: shape.pos[b][2])
    first = low[0]
    top = max(shape.pos[b][2] for b in range(1, tree.nbody))
    span = top - shape.pos[first][2]

    def leg_partner(b: int) -> bool:  # its chain meets the first leg's well above the feet
        meet = shape.common_ancestor(first, b)
        return meet not in (first, b) and shape.pos[meet][2] - shape.pos[first][2] > 0.25 * span

    second = next((b for b in low[1:] if leg_partner(b)), None)
    if second is None:
        raise RobotSpecError("cannot guess a foot body: no two low jointed chains (legs) meet well above the feet")
    hub = shape.common_ancestor(first, second)
    pelvis = shape.rigid_top(hub)
    legs = _sides(shape, shape.limb(hub, first), shape.limb(hub, second), None)
    hips = [shape.anchor[leg.joints[0]] for leg in legs]
    lateral = hips[0] - hips[1]
    lateral[2] = 0.0
    lateral /= max(np.linalg.norm(lateral), 1e-9)
    body_map = {"pelvis": names[pelvis]}
    feet = {}
    for side, leg in zip(("left", "right"), legs):
        if len(leg.joints) < 3:
            raise RobotSpecError(f"the {side} leg has {len(leg.joints)} hinge joints: cannot tell hip, knee and ankle")
        parts = _limb_parts(shape, leg, "legs", lateral)
        body_map.update({f"{side}_{p}": names[b] for p, b in parts.items()})
        if "ankle" not in parts:
            raise RobotSpecError(f"the {side} leg has no joint below the knee: cannot find its foot")
        feet[side] = names[parts["ankle"]]

    in_legs = set(subtree(tree, legs[0].bodies[0])) | set(subtree(tree, legs[1].bodies[0]))
    upper = [b for b in leaves if b not in in_legs]
    midline = lambda b: float((shape.pos[b] - shape.pos[hub]) @ lateral)  # noqa: E731
    width = abs(midline(legs[0].bodies[0]) - midline(legs[1].bodies[0])) / 2
    left_hand = max(upper, key=midline, default=None)
    right_hand = min(upper, key=midline, default=None)
    arms = None
    if left_hand is not None and midline(left_hand) > 0.5 * width and midline(right_hand) < -0.5 * width:
        chest = shape.common_ancestor(left_hand, right_hand)
        pair = (shape.limb(chest, left_hand), shape.limb(chest, right_hand))
        if all(len(arm.joints) >= 2 for arm in pair):
            arms = chest, _sides(shape, *pair, lateral)
    if arms is not None:
        chest, (left_arm, right_arm) = arms
        if shape.rigid_top(chest) != pelvis:
            body_map["spine3"] = names[chest]
        for side, arm in (("left", left_arm), ("right", right_arm)):
            parts = _limb_parts(shape, arm, "arms", lateral)
            body_map.update({f"{side}_{p}": names[b] for p, b in parts.items()})
        in_arms = set(subtree(tree, left_arm.bodies[0])) | set(subtree(tree, right_arm.bodies[0]))
        heads = [b for b in upper if b not in in_arms and chest in shape.ancestors(b)
                 and shape.pos[b][2] > shape.pos[chest][2]]
        if heads:
            head = shape.limb(chest, max(heads, key=lambda b: shape.pos[b][2]))
            body_map["head"] = names[head.end]
    else:  # no arms: the spine is the chain rising from the pelvis
        rising = [b for b in upper if pelvis in shape.ancestors(b) and shape.pos[b][2] > shape.pos[pelvis][2]]
        if rising:
            body_map["spine3"] = names[shape.limb(pelvis, max(rising, key=lambda b: shape.pos[b][2])).end]
    return body_map, feet
