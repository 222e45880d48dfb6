"""Capture skeleton (BVH) -> SMPL body parameters, by aligning rest poses.

The idea: find, for every mapped capture joint c, the global orientation G_c^T it would have if
the capture skeleton stood in SMPL's rest T-pose. Then the SMPL joint j driven by c has the global
rotation

    R_j(t) = C G_c(t) (G_c^T)^T C^T          (C: capture world -> our Z-up world)

which is identity in the T-pose and turns SMPL's rest bone j -> child exactly onto the capture's
bone c -> child, whatever the rigs' local axis conventions. Local rotations follow as
L_j = R_parent^T R_j; SMPL joints the capture lacks get identity (and are reported).

Building the T-pose: joints are visited parent first. Each starts from a reference pose (the
map's standing pose, or zero rotation) under its already T-posed parent; a joint with one mapped
child is swung (smallest rotation) so the bone points along SMPL's rest bone, one with several
(pelvis: hips + spine; chest: neck + collars) gets the Wahba/Kabsch best fit. The swing keeps the
reference pose's twist, which is why a natural standing reference gives natural joint angles.

Betas: least squares on rest-pose distances between mapped joints (limbs, hip and shoulder width,
trunk, neck) against the body model's affine betas -> joints map, with a unit Gaussian prior.
"""

from __future__ import annotations

from adamorph.errors import InputError

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.optimize import least_squares

from adamorph import geometry as geo
from adamorph.motion.bvh import BVHMotion
from adamorph.motion.clip import HumanClip
from adamorph.motion.joint_maps import JointMap, strip_namespace
from adamorph.motion.skeleton import (
    JOINT_INDEX, NUM_BODY_JOINTS, SMPL_BODY_JOINTS, SMPL_BODY_PARENTS, BodyModel, body_runs, joint_positions,
)

# Y-up capture worlds turn into Z-up by +90 deg about x: (x, y, z) -> (x, -z, y).
UP_TO_WORLD = {"y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), "z": np.eye(3)}

# Rest distances used to fit betas (pairs of SMPL joints; used where both are mapped). Only
# segments whose end joints sit at the same anatomical places in capture rigs and in SMPL: limbs,
# hip width, trunk. Head and shoulder-width joints are placed differently by rigs (the Bandai
# head joint is at the skull base, its shoulders 10 cm narrower than SMPL's), so they would bias betas.
SHAPE_PAIRS = (
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"), ("left_hip", "right_hip"),
    ("pelvis", "neck"), ("left_ankle", "left_foot"), ("right_ankle", "right_foot"),
)  # fmt: skip
BETA_PRIOR_WEIGHT = 0.02  # one unit of beta costs as much as 2 cm of bone-length error
FOOT_JOINTS = ("left_ankle", "right_ankle", "left_foot", "right_foot")


class CaptureError(InputError):
    """The capture cannot be mapped onto the body model."""


def detect_up_axis(positions: np.ndarray, head: int, feet: list[int]) -> str:
    """'y' or 'z': the axis along which the head sits above the feet for most of the clip."""
    lift = positions[:, head] - positions[:, feet].mean(axis=1)
    axis = int(np.argmax(np.abs(lift).mean(axis=0)))
    if axis == 1 and np.median(lift[:, 1]) > 0:
        return "y"
    if axis == 2 and np.median(lift[:, 2]) > 0:
        return "z"
    raise CaptureError("cannot tell the up axis (head is not above the feet along +y or +z); pass --up-axis")


_MAP_KEYS: dict[int, tuple[JointMap, dict, dict, tuple]] = {}
_MAPPINGS: dict[tuple, _MappedJoints] = {}


def _joint_map_key(joint_map: JointMap) -> tuple:
    """Everything of a joint map the alignment depends on, as a hashable key. Kept per map object
    (re-derived if the map was edited): sorting and printing it was ~30 us per file."""
    entry = _MAP_KEYS.get(id(joint_map))
    if entry is None or entry[0] is not joint_map or entry[1] != joint_map.joints \
            or entry[2] != joint_map.reference_pose:
        key = (joint_map.source, joint_map.name, repr(sorted(joint_map.joints.items())),
               repr(sorted(joint_map.reference_pose.items())), joint_map.metres_per_unit, joint_map.up_axis)
        entry = (joint_map, dict(joint_map.joints), {k: list(v) for k, v in joint_map.reference_pose.items()}, key)
        if len(_MAP_KEYS) >= 64:
            _MAP_KEYS.clear()
        _MAP_KEYS[id(joint_map)] = entry
    return entry[3]


class _MappedJoints:
    """A mapping (SMPL joint -> capture joint index) and the joint lists ``bvh_to_clip`` derives
    from it, built once per (rig joint names, map): a corpus repeats a few rigs. Read-only."""

    def __init__(self, capture_of: dict[int, int]) -> None:
        self.capture_of = capture_of
        self.mapped = sorted(capture_of)  # SMPL joints driven by a capture joint ...
        self.columns = [capture_of[j] for j in self.mapped]  # ... and those capture joints
        self.unmapped = [j for j in range(NUM_BODY_JOINTS) if j not in capture_of]  # parents first
        self.identity_locals = [j - 1 for j in range(1, NUM_BODY_JOINTS) if j not in capture_of]
        self.foot_smpl = [JOINT_INDEX[n] for n in FOOT_JOINTS if JOINT_INDEX[n] in capture_of]
        self.feet = [capture_of[j] for j in self.foot_smpl]
        self.missing = [SMPL_BODY_JOINTS[j] for j in self.unmapped]


def _joint_mapping(names: tuple[str, ...], joint_map: JointMap) -> _MappedJoints:
    """SMPL joint -> capture joint index, once per (rig joint names, map); callers copy the dict."""
    key = (names, _joint_map_key(joint_map))
    mapping = _MAPPINGS.get(key)
    if mapping is None:
        by_plain = {strip_namespace(n): i for i, n in enumerate(names)}
        capture_of = {}
        for smpl_name, capture_name in joint_map.joints.items():
            if strip_namespace(capture_name) in by_plain:
                capture_of[JOINT_INDEX[smpl_name]] = by_plain[strip_namespace(capture_name)]
        mapping = _MappedJoints(capture_of)
        if len(_MAPPINGS) >= 256:
            _MAPPINGS.clear()
        _MAPPINGS[key] = mapping
    return mapping


class CaptureAligner:
    """Rest-pose alignment of one capture skeleton to the SMPL body (static; per file)."""

    def __init__(self, motion: BVHMotion, joint_map: JointMap):
        self.motion = motion
        self.joint_map = joint_map
        self.joints = _joint_mapping(tuple(motion.skeleton.names), joint_map)
        self.capture_of: dict[int, int] = dict(self.joints.capture_of)  # SMPL joint -> capture joint index
        self.smpl_of = {c: j for j, c in self.capture_of.items()}
        self.missing = list(self.joints.missing)

    # Built only when the T-pose is (re)computed, i.e. on an alignment-cache miss.
    @cached_property
    def mapped_descendants(self) -> dict[int, list[list[int]]]:
        return {c: self._nearest_mapped_descendants(c) for c in self.smpl_of}

    @cached_property
    def reference_local(self) -> np.ndarray:
        skel = self.motion.skeleton
        local = np.broadcast_to(np.eye(3), (len(skel.names), 3, 3)).copy()
        by_plain = {strip_namespace(n): i for i, n in enumerate(skel.names)}
        for name, angles in self.joint_map.reference_pose.items():
            joint = by_plain.get(strip_namespace(name))
            if joint is None:
                continue
            order = "".join(c[0].upper() for c in skel.channels[joint] if c.endswith("rotation"))
            if len(order) != len(angles) or not order:
                raise CaptureError(f"reference_pose.{name} has {len(angles)} angles, joint has "
                                   f"rotation channels {order or 'none'}")
            padded = order + "".join(a for a in "XYZ" if a not in order)[: 3 - len(order)]
            local[joint] = geo.euler_to_matrix(np.asarray(angles + [0.0] * (3 - len(angles))), padded)
        return local

    def _nearest_mapped_descendants(self, joint: int) -> list[list[int]]:
        """Paths (capture joints after ``joint`` down to a mapped one) to nearest mapped descendants.

        A mapped joint at zero offset from ``joint`` (CMU's LowerBack on Hips, its Neck and
        shoulders on Spine1) gives no bone direction, so the path goes on through it to the next
        mapped joints that do; without this CMU's pelvis is fitted to the two hips alone.
        """
        skel = self.motion.skeleton
        paths, stack = [], [[c] for c in skel.children(joint)]
        while stack:
            path = stack.pop()
            if path[-1] in self.smpl_of and np.abs(skel.offsets[path]).max() > 1e-9:
                paths.append(path)
            else:
                stack.extend(path + [c] for c in skel.children(path[-1]))
        return paths

    def tpose_orientations(self, rest_joints: np.ndarray, world: np.ndarray) -> np.ndarray:
        """(J, 3, 3) capture-world global orientation of each capture joint in SMPL's T-pose."""
        skel = self.motion.skeleton
        offsets = skel.offsets
        tpose = np.empty((len(skel.names), 3, 3))
        for joint, parent in enumerate(skel.parents):
            parent_rot = np.eye(3) if parent < 0 else tpose[parent]
            reference = parent_rot @ self.reference_local[joint]
            tpose[joint] = reference
            if joint not in self.smpl_of:
                continue
            smpl_joint = self.smpl_of[joint]
            sources, targets = [], []
            for path in self.mapped_descendants[joint]:
                rot, vec = reference, np.zeros(3)
                for k in path:
                    vec = vec + rot @ offsets[k]
                    rot = rot @ self.reference_local[k]
                target = world.T @ (rest_joints[self.smpl_of[path[-1]]] - rest_joints[smpl_joint])
                if np.linalg.norm(vec) > 1e-9 and np.linalg.norm(target) > 1e-9:
                    sources.append(vec / np.linalg.norm(vec))
                    targets.append(target / np.linalg.norm(target))
            if len(sources) == 1:
                tpose[joint] = geo.rotation_between(sources[0], targets[0]) @ reference
            elif len(sources) >= 2:
                tpose[joint] = geo.wahba(np.asarray(sources), np.asarray(targets)) @ reference
        return tpose

    def tpose_positions(self, tpose: np.ndarray) -> np.ndarray:
        """(J, 3) capture joint positions (file units) in the T-pose, root at the origin."""
        skel = self.motion.skeleton
        positions = np.zeros((len(skel.names), 3))
        for joint, parent in enumerate(skel.parents):
            if parent >= 0:
                positions[joint] = positions[parent] + tpose[parent] @ skel.offsets[joint]
        return positions


def fit_betas(body: BodyModel, capture_distances: dict[tuple[int, int], float]) -> np.ndarray:
    """Betas whose rest-joint distances best match the capture's (metres), with a unit prior."""
    pairs = list(capture_distances)
    if not pairs:
        return np.zeros(body.num_betas)
    first = np.array([a for a, _ in pairs])
    second = np.array([b for _, b in pairs])
    measured = np.array([capture_distances[p] for p in pairs])

    def residuals(betas: np.ndarray) -> np.ndarray:
        joints = body.rest_joints(betas)
        lengths = np.linalg.norm(joints[first] - joints[second], axis=1)
        return np.concatenate([lengths - measured, BETA_PRIOR_WEIGHT * betas])

    return least_squares(residuals, np.zeros(body.num_betas), method="lm").x


@dataclass(frozen=True)
class _Alignment:
    betas: np.ndarray
    tpose: np.ndarray  # (J, 3, 3) capture-world orientation of each capture joint in the T-pose
    tpose_right: np.ndarray  # (K, 3, 3) (G_c^T)^T C^T for the mapped capture joints (``columns``)
    rest_offsets: np.ndarray  # body.rest_offsets(betas); clips get a copy
    stature_m: float


_ALIGNMENT_CACHE: dict[tuple, _Alignment] = {}
_ALIGNMENT_CACHE_SIZE = 256


def _fitted_alignment(aligner: CaptureAligner, body: BodyModel, scale: float, world: np.ndarray, up: str,
                      betas: np.ndarray | None) -> _Alignment:
    """Betas, T-pose orientations and what follows from them alone, for this skeleton; cached by
    everything they depend on.

    Both are pure functions of the rig (names, offsets, channel layout), the joint map, the body
    model and the units/up axis, never of the motion. A capture corpus reuses a handful of actor
    skeletons over thousands of clips, so the cache removes the per-file betas fit and T-pose
    build (measured: ~60% of the time per short Bandai clip).
    """
    skel = aligner.motion.skeleton
    key = (tuple(skel.names), skel.offsets.tobytes(), tuple(map(tuple, skel.channels)),
           _joint_map_key(aligner.joint_map), body.description, scale, up,
           None if betas is None else np.asarray(betas, dtype=np.float64).tobytes())
    cached = _ALIGNMENT_CACHE.get(key)
    if cached is not None:
        return cached
    cap = aligner.capture_of
    if betas is None:
        tpose = aligner.tpose_orientations(body.rest_joints(np.zeros(body.num_betas)), world)
        tpose_pos = aligner.tpose_positions(tpose) * scale
        # A mapped joint at zero offset from its parent is a placeholder at the parent's place, not
        # at its anatomical one (CMU's Neck sits on Spine1, mid-chest): its distances would bias betas.
        placed = {j for j, c in cap.items() if skel.parents[c] < 0 or np.abs(skel.offsets[c]).max() > 1e-9}
        distances = {
            (JOINT_INDEX[a], JOINT_INDEX[b]): float(np.linalg.norm(
                tpose_pos[cap[JOINT_INDEX[a]]] - tpose_pos[cap[JOINT_INDEX[b]]]))
            for a, b in SHAPE_PAIRS if JOINT_INDEX[a] in placed and JOINT_INDEX[b] in placed
        }
        betas = fit_betas(body, distances)
    betas = np.asarray(betas, dtype=np.float64)
    tpose = aligner.tpose_orientations(body.rest_joints(betas), world)
    result = _Alignment(betas, tpose, np.swapaxes(tpose[aligner.joints.columns], -1, -2) @ world.T,
                        body.rest_offsets(betas), body.stature(betas))
    if len(_ALIGNMENT_CACHE) >= _ALIGNMENT_CACHE_SIZE:
        _ALIGNMENT_CACHE.pop(next(iter(_ALIGNMENT_CACHE)))
    _ALIGNMENT_CACHE[key] = result
    return result


_LOCAL_RUNS = body_runs(range(1, NUM_BODY_JOINTS))  # L_j = R_parent^T R_j for every body joint
MAX_BONE_M = 10.0  # one bone of a human skeleton, generously; beyond this the units or OFFSETs are wrong


_LONGEST_BONES: dict[tuple, float | None] = {}  # (parents, offsets bytes) -> longest bone, file units


def _check_bone_lengths(motion: BVHMotion, scale: float) -> None:
    """Refuse a rest skeleton no body can be fitted to (the fit would overflow, not fail)."""
    skel = motion.skeleton
    key = (tuple(skel.parents), skel.offsets.tobytes())  # kept per rig: a corpus repeats a few
    if key not in _LONGEST_BONES:
        bones = [j for j, parent in enumerate(skel.parents) if parent >= 0]
        longest_units = float(np.abs(skel.offsets[bones]).max()) if bones else None
        if len(_LONGEST_BONES) >= 256:
            _LONGEST_BONES.clear()
        _LONGEST_BONES[key] = longest_units
    longest_units = _LONGEST_BONES[key]
    longest = longest_units * scale if longest_units is not None else 0.0
    if not math.isfinite(longest) or longest > MAX_BONE_M:
        raise CaptureError(f"{motion.path}: a bone of the skeleton is {longest:.3g} m long, not a human "
                           f"(corrupt OFFSET, or wrong --units?)")


def bvh_to_clip(
    motion: BVHMotion,
    joint_map: JointMap,
    body: BodyModel,
    metres_per_unit: float | None = None,
    up_axis: str | None = None,
    betas: np.ndarray | None = None,
) -> HumanClip:
    """Map a BVH capture onto SMPL body parameters (see module docstring)."""
    aligner = CaptureAligner(motion, joint_map)
    scale = metres_per_unit or joint_map.metres_per_unit
    if scale is None:
        raise CaptureError(f"{motion.path}: file units unknown (joint map {joint_map.name!r} has no 'units'); pass --units")
    _check_bone_lengths(motion, scale)
    cap = aligner.capture_of
    joints = aligner.joints
    feet = joints.feet
    head = cap.get(JOINT_INDEX["head"], cap.get(JOINT_INDEX["neck"], cap[JOINT_INDEX["left_shoulder"]]))
    up = up_axis or joint_map.up_axis
    # Capture positions are read only at the root, the feet and (to detect the up axis) the head.
    # Joint-major arrays (J, T, ...) throughout: every product below is the same per-frame 3x3
    # matmul as in a (T, J, ...) layout, but on contiguous blocks, with no gathers across joints.
    capture_rot, capture_pos = motion.forward_kinematics_by_joint([cap[0], *feet, *([] if up else [head])])
    up = up or detect_up_axis(capture_pos.transpose(1, 0, 2), head, feet)
    world = UP_TO_WORLD[up]

    alignment = _fitted_alignment(aligner, body, scale, world, up, betas)
    betas = alignment.betas
    num_frames = motion.num_frames
    global_rot = np.empty((NUM_BODY_JOINTS, num_frames, 3, 3))
    # R_j = C G_c (G_c^T)^T C^T for all mapped joints. The right factor is one matrix per joint, so
    # that product is a single (3T, 3) @ (3, 3) BLAS call per joint rather than T 3x3 ones (the
    # same dot products, so the same bits: checked over the whole corpus), all joints in one
    # stacked numpy call (the same BLAS call per joint as a loop over them, ~30 us less per file).
    rotated = np.matmul(world, capture_rot[joints.columns])
    global_rot[joints.mapped] = np.matmul(rotated.reshape(len(joints.columns), 3 * num_frames, 3),
                                          alignment.tpose_right).reshape(-1, num_frames, 3, 3)
    for j in joints.unmapped:  # parents come first in SMPL order, so the parent is already set
        global_rot[j] = global_rot[SMPL_BODY_PARENTS[j]]
    # L_j = R_parent^T R_j, over runs of joints whose parents are consecutive too (no gather).
    local = np.empty((NUM_BODY_JOINTS - 1, num_frames, 3, 3))
    for child, count, parent, shared in _LOCAL_RUNS:
        parent_rot = global_rot[parent : parent + 1] if shared else global_rot[parent : parent + count]
        np.matmul(np.swapaxes(parent_rot, -1, -2), global_rot[child : child + count],
                  out=local[child - 1 : child - 1 + count])
    if joints.identity_locals:
        local[joints.identity_locals] = np.eye(3)  # exact, not R^T R

    root_position = capture_pos[cap[0]] @ world.T * scale
    rest_offsets = alignment.rest_offsets.copy()
    # Ground match: the body model's limbs differ from the capture's by millimetres to centimetres;
    # shift the pelvis so the lowest body-model foot joint over the clip sits where the capture's is.
    smpl_feet = joint_positions(root_position, global_rot[0], local, rest_offsets, joints.foot_smpl,
                                joint_major=True)
    feet_pos = np.ascontiguousarray(capture_pos[feet].transpose(1, 0, 2))  # (T, feet, 3), as it always was
    capture_floor = (feet_pos @ world.T)[..., 2].min() * scale
    root_position[:, 2] += capture_floor - smpl_feet[..., 2].min()

    return HumanClip(
        name="",
        fps=motion.fps,
        root_position=root_position,
        root_rotation=global_rot[0],
        local_rotations=np.ascontiguousarray(local.transpose(1, 0, 2, 3)),
        betas=betas,
        rest_offsets=rest_offsets,
        body_model=body.description,
        source_file=motion.path,
        source_format="bvh",
        source_fps=motion.fps,
        missing_joints=aligner.missing,
        stature_m=alignment.stature_m,
    )
