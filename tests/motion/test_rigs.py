"""The shipped CMU, LAFAN1 and Mixamo joint maps on files in those rigs' own conventions.

No such captures ship here, so each test file is synthesised from a real Bandai Namco clip: a
skeleton in the target rig's naming, bone layout, zero pose, channel orders, units and up axis,
whose local Euler angles are solved per frame so that every bone points where the Bandai
actor's corresponding bone points. Loading it must then give the Bandai actor's motion.

Rig facts used (from the public files of each rig):

* CMU (the cgspeed BVH conversion): Hips, LHipJoint/RHipJoint and LowerBack at zero offset from
  Hips, Spine, Spine1 with Neck and both shoulders at zero offset from Spine1, Neck1, Head;
  zero rotation is a T-pose; root ``Xposition Yposition Zposition Zrotation Yrotation Xrotation``,
  joints ``Zrotation Yrotation Xrotation``; 0.056444 m per unit; Y-up.
* LAFAN1: zero rotation is *not* a T-pose: every bone lies along its parent's local +x (as in
  ``OFFSET 43.5 0 0`` for LeftLeg); ``Zrotation Yrotation Xrotation`` everywhere; cm; Y-up.
* Mixamo: ``mixamorig:`` namespace, T-pose at zero, ``Zrotation Xrotation Yrotation``; cm; Y-up.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adamorph.motion.bvh import read_bvh
from adamorph.motion.features import compute_features
from adamorph.motion.joint_maps import JointMapError, select_joint_map
from adamorph.motion.load import LoadOptions, load_motion
from adamorph.motion.skeleton import JOINT_INDEX
from tests.conftest import WALK_NORMAL

Y_UP_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # (x, y, z) -> (x, -z, y)
CMU_UNIT_M = 0.056444
FRAME_TIME = 0.0333333  # as the Bandai file (30 Hz)
JOINT_MAPS = Path(__file__).resolve().parents[2] / "adamorph" / "motion" / "joint_maps"


@dataclass(frozen=True)
class RigJoint:
    name: str
    parent: str | None
    source: str | tuple[str, str, float]  # Bandai joint, or (a, b, w): (1 - w) * a + w * b
    direction: tuple[float, float, float] = (0.0, 0.0, 0.0)  # zero-pose bone from parent, parent frame


def _cmu_side(side: str, s: float) -> list[RigJoint]:
    """CMU leg and arm chains (real cgspeed offsets' directions; x is the subject's left)."""
    S, b = side, "L" if side == "Left" else "R"
    return [
        RigJoint(f"{b}HipJoint", "Hips", "Hips"),
        RigJoint(f"{S}UpLeg", f"{b}HipJoint", f"UpperLeg_{b}", (s * 1.65, -1.71, 0.85)),
        RigJoint(f"{S}Leg", f"{S}UpLeg", f"LowerLeg_{b}", (s * 2.25, -6.18, 0.0)),
        RigJoint(f"{S}Foot", f"{S}Leg", f"Foot_{b}", (s * 2.72, -7.47, 0.0)),
        RigJoint(f"{S}ToeBase", f"{S}Foot", f"Toes_{b}", (s * 0.19, -0.52, 2.25)),
        RigJoint(f"{S}Shoulder", "Spine1", "Chest"),
        RigJoint(f"{S}Arm", f"{S}Shoulder", f"UpperArm_{b}", (s * 3.45, 0.50, 0.22)),
        RigJoint(f"{S}ForeArm", f"{S}Arm", f"LowerArm_{b}", (s * 1.0, 0.0, 0.0)),
        RigJoint(f"{S}Hand", f"{S}ForeArm", f"Hand_{b}", (s * 1.0, 0.0, 0.0)),
    ]


CMU = [
    RigJoint("Hips", None, "Hips"),
    *_cmu_side("Left", 1.0), *_cmu_side("Right", -1.0),
    RigJoint("LowerBack", "Hips", "Hips"),
    RigJoint("Spine", "LowerBack", "Spine", (0.03, 2.10, -0.11)),
    RigJoint("Spine1", "Spine", "Chest", (-0.02, 2.11, -0.07)),
    RigJoint("Neck", "Spine1", "Chest"),
    RigJoint("Neck1", "Neck", ("Chest", "Neck", 0.6), (-0.02, 1.73, 0.0)),
    RigJoint("Head", "Neck1", "Head", (-0.06, 1.55, -0.3)),
]


def _t_pose_side(side: str, s: float, toe: str, prefix: str = "") -> list[RigJoint]:
    S, b = side, "L" if side == "Left" else "R"
    p = prefix
    return [
        RigJoint(f"{p}{S}UpLeg", f"{p}Hips", f"UpperLeg_{b}", (s * 8.0, -6.0, 0.0)),
        RigJoint(f"{p}{S}Leg", f"{p}{S}UpLeg", f"LowerLeg_{b}", (0.0, -1.0, 0.0)),
        RigJoint(f"{p}{S}Foot", f"{p}{S}Leg", f"Foot_{b}", (0.0, -1.0, 0.0)),
        RigJoint(f"{p}{S}{toe}", f"{p}{S}Foot", f"Toes_{b}", (0.0, -0.6, 1.0)),
        RigJoint(f"{p}{S}Shoulder", f"{p}Spine2", f"Shoulder_{b}", (s * 6.0, 9.0, 0.0)),
        RigJoint(f"{p}{S}Arm", f"{p}{S}Shoulder", f"UpperArm_{b}", (s * 1.0, 0.0, 0.0)),
        RigJoint(f"{p}{S}ForeArm", f"{p}{S}Arm", f"LowerArm_{b}", (s * 1.0, 0.0, 0.0)),
        RigJoint(f"{p}{S}Hand", f"{p}{S}ForeArm", f"Hand_{b}", (s * 1.0, 0.0, 0.0)),
    ]


def _t_pose_trunk(prefix: str = "") -> list[RigJoint]:
    p = prefix
    return [
        RigJoint(f"{p}Hips", None, "Hips"),
        RigJoint(f"{p}Spine", f"{p}Hips", "Spine", (0.0, 1.0, 0.05)),
        RigJoint(f"{p}Spine1", f"{p}Spine", ("Spine", "Chest", 0.5), (0.0, 1.0, 0.0)),
        RigJoint(f"{p}Spine2", f"{p}Spine1", "Chest", (0.0, 1.0, -0.05)),
        RigJoint(f"{p}Neck", f"{p}Spine2", "Neck", (0.0, 1.0, 0.1)),
        RigJoint(f"{p}Head", f"{p}Neck", "Head", (0.0, 1.0, 0.15)),
    ]


MIXAMO = [*_t_pose_trunk("mixamorig:"), *_t_pose_side("Left", 1.0, "ToeBase", "mixamorig:"),
          *_t_pose_side("Right", -1.0, "ToeBase", "mixamorig:")]


def _along_x(joints: list[RigJoint]) -> list[RigJoint]:
    """LAFAN1's zero pose: chain bones along the parent's +x; the hips branch along +-z."""
    out = []
    for j in joints:
        if j.parent is None:
            out.append(j)
        elif j.name.endswith("UpLeg"):
            out.append(RigJoint(j.name, j.parent, j.source, (0.1, 1.86, 10.5 if "Left" in j.name else -10.5)))
        elif j.name.endswith("Spine"):
            out.append(RigJoint(j.name, j.parent, j.source, (6.9, -2.6, 0.0)))
        elif j.name.endswith("Shoulder"):
            out.append(RigJoint(j.name, j.parent, j.source, (11.0, 0.5, 3.8 if "Left" in j.name else -3.8)))
        else:
            out.append(RigJoint(j.name, j.parent, j.source, (1.0, 0.0, 0.0)))
    return out


LAFAN1 = _along_x([*_t_pose_trunk(), *_t_pose_side("Left", 1.0, "Toe"), *_t_pose_side("Right", -1.0, "Toe")])


# -- building a BVH from the Bandai motion ------------------------------------------------------


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _swing(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(T, 3, 3) smallest rotations taking unit vectors src (T, 3) onto dst (T, 3) (Rodrigues)."""
    axis = np.cross(src, dst)
    sin = np.linalg.norm(axis, axis=-1)
    angle = np.arctan2(sin, np.sum(src * dst, axis=-1))
    axis = axis / np.maximum(sin, 1e-12)[:, None]
    return Rotation.from_rotvec(axis * angle[:, None]).as_matrix()


def _kabsch(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations R minimising sum_k |R src_k - dst_k|^2; src (K, 3), dst (T, K, 3)."""
    cov = np.einsum("tki,kj->tij", dst, src)
    u, _, vt = np.linalg.svd(cov)
    fix = np.ones((len(cov), 3))
    fix[:, 2] = np.sign(np.linalg.det(u @ vt))
    return u @ (fix[:, :, None] * vt)


def bandai_positions() -> tuple[dict[str, np.ndarray], float]:
    motion = read_bvh(WALK_NORMAL)
    _, positions = motion.forward_kinematics()  # cm, Y-up
    return {n: positions[:, i] for i, n in enumerate(motion.skeleton.names)}, motion.frame_time


def synthesise_bvh(rig: list[RigJoint], path, units_per_cm: float, root_channels: str, joint_channels: str,
                   up: str = "y", frames: slice = slice(None)) -> dict[str, np.ndarray]:
    """Write ``rig`` moving like the Bandai walk to ``path``; returns its source points (cm, Y-up)."""
    bandai, _ = bandai_positions()

    def point(source):
        if isinstance(source, str):
            return bandai[source][frames]
        a, b, w = source
        return (1 - w) * bandai[a][frames] + w * bandai[b][frames]

    names = [j.name for j in rig]
    parents = [names.index(j.parent) if j.parent else -1 for j in rig]
    children = [[k for k, p in enumerate(parents) if p == j] for j in range(len(rig))]
    src = [point(j.source) for j in rig]
    offsets = np.zeros((len(rig), 3))
    for j, joint in enumerate(rig):
        if parents[j] >= 0:
            length = np.linalg.norm(src[j] - src[parents[j]], axis=1).mean()
            if length > 1e-6:
                offsets[j] = length * _unit(np.asarray(joint.direction, dtype=float))

    def constraints(j: int, k: int, carried: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """(joint, offset in j's frame, world bone) to j's nearest descendants away from j's spot."""
        vec = carried + offsets[k]
        if np.linalg.norm(vec) > 1e-9:
            return [(k, vec, src[k] - src[j])]
        return [c for kk in children[k] for c in constraints(j, kk, vec)]

    # A branching joint (pelvis, chest) is rigid in a real rig: give its branches the Bandai
    # actor's shape (nominal rig directions turned by one best-fit rotation at frame 0), so the
    # synthetic file is a consistent rig and its expected motion is exactly the actor's.
    for j in range(len(rig)):
        pairs = [c for k in children[j] for c in constraints(j, k, np.zeros(3))]
        if len(pairs) >= 2:
            nominal = np.stack([_unit(v) for _, v, _ in pairs])
            start = _kabsch(nominal, np.stack([_unit(w[:1]) for _, _, w in pairs], axis=1))[0]
            for k, _, w in pairs:
                offsets[k] = start.T @ w[0]

    num_frames = len(src[0])
    global_rot = np.empty((len(rig), num_frames, 3, 3))
    local_rot = np.empty_like(global_rot)
    order, stack = [], [0]
    while stack:  # parents before children, whatever order the rig lists its joints in
        order.append(stack.pop())
        stack.extend(children[order[-1]])
    for j in order:
        identity = np.broadcast_to(np.eye(3), (num_frames, 3, 3))
        parent_rot = global_rot[parents[j]] if parents[j] >= 0 else identity
        pairs = [c for k in children[j] for c in constraints(j, k, np.zeros(3))]
        if len(pairs) == 1:
            start = np.einsum("tij,j->ti", parent_rot, _unit(pairs[0][1]))
            global_rot[j] = _swing(start, _unit(pairs[0][2])) @ parent_rot
        elif len(pairs) >= 2:
            global_rot[j] = _kabsch(np.stack([_unit(v) for _, v, _ in pairs]),
                                    np.stack([_unit(w) for _, _, w in pairs], axis=1))
        else:
            global_rot[j] = parent_rot  # leaf: zero local rotation
        local_rot[j] = np.swapaxes(parent_rot, -1, -2) @ global_rot[j]

    root_pos = src[0] * units_per_cm
    if up == "z":
        root_pos = root_pos @ Y_UP_TO_Z_UP.T
        local_rot[0] = Y_UP_TO_Z_UP @ local_rot[0]
    columns = []
    lines = ["HIERARCHY"]
    depth = 0

    def order_of(channels: str) -> str:
        return "".join(c[0].upper() for c in channels.split() if c.endswith("rotation"))

    def euler(j: int, channels: str) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # gimbal-lock warnings: the angles are still exact
            return Rotation.from_matrix(local_rot[j]).as_euler(order_of(channels), degrees=True)

    def write(j: int) -> None:
        nonlocal depth
        pad = "\t" * depth
        channels = root_channels if parents[j] < 0 else joint_channels
        lines.append(f"{pad}{'ROOT' if parents[j] < 0 else 'JOINT'} {names[j]}")
        lines.append(f"{pad}{{")
        off = offsets[j] * units_per_cm
        lines.append(f"{pad}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        lines.append(f"{pad}\tCHANNELS {len(channels.split())} {channels}")
        cols = [root_pos] if parents[j] < 0 else []
        cols.append(euler(j, channels))
        columns.extend(cols)
        if not children[j]:
            tip = 5.0 * units_per_cm * _unit(np.asarray(rig[j].direction, dtype=float))
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{",
                          f"{pad}\t\tOFFSET {tip[0]:.6f} {tip[1]:.6f} {tip[2]:.6f}", f"{pad}\t}}"])
        depth += 1
        for k in children[j]:
            write(k)
        depth -= 1
        lines.append(f"{pad}}}")

    write(0)
    values = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {num_frames}", f"Frame Time: {FRAME_TIME}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    path.write_text("\n".join(lines) + "\n")
    return dict(zip(names, src))


# -- checks --------------------------------------------------------------------------------------

LIMBS = [  # (SMPL joint, SMPL child, Bandai joint, Bandai child)
    ("left_hip", "left_knee", "UpperLeg_L", "LowerLeg_L"),
    ("left_knee", "left_ankle", "LowerLeg_L", "Foot_L"),
    ("right_hip", "right_knee", "UpperLeg_R", "LowerLeg_R"),
    ("right_knee", "right_ankle", "LowerLeg_R", "Foot_R"),
    ("left_shoulder", "left_elbow", "UpperArm_L", "LowerArm_L"),
    ("left_elbow", "left_wrist", "LowerArm_L", "Hand_L"),
    ("right_shoulder", "right_elbow", "UpperArm_R", "LowerArm_R"),
    ("right_elbow", "right_wrist", "LowerArm_R", "Hand_R"),
    ("left_ankle", "left_foot", "Foot_L", "Toes_L"),
    ("right_ankle", "right_foot", "Foot_R", "Toes_R"),
]


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(_unit(a) * _unit(b), axis=-1), -1.0, 1.0)))


def limb_errors(joints: np.ndarray, bandai: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-frame angle (deg) between each SMPL limb bone and the actor's, by limb."""
    return {f"{a}->{b}": angle_deg(joints[:, JOINT_INDEX[b]] - joints[:, JOINT_INDEX[a]],
                                   bandai[cb] - bandai[ca]) for a, b, ca, cb in LIMBS}


def features_of(clip):
    return compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)


@pytest.fixture(scope="module")
def reference():
    clip = load_motion(WALK_NORMAL)
    bandai, _ = bandai_positions()
    world = {n: p @ Y_UP_TO_Z_UP.T * 0.01 for n, p in bandai.items()}  # metres, Z-up, like a clip
    return clip, world


RIGS = {
    "cmu": (CMU, 1 / (CMU_UNIT_M * 100), "Xposition Yposition Zposition Zrotation Yrotation Xrotation",
            "Zrotation Yrotation Xrotation"),
    "lafan1": (LAFAN1, 1.0, "Xposition Yposition Zposition Zrotation Yrotation Xrotation",
               "Zrotation Yrotation Xrotation"),
    "mixamo": (MIXAMO, 1.0, "Xposition Yposition Zposition Zrotation Xrotation Yrotation",
               "Zrotation Xrotation Yrotation"),
}


# Pelvis orientation against the Bandai file's own result. LAFAN1 and Mixamo have the actor's
# joints one for one: exact. CMU's LowerBack (spine1) sits on Hips, so its pelvis is fitted to
# the hips and SMPL spine2, Bandai's to the hips and spine1: a few degrees apart by construction.
PELVIS_TOLERANCE_DEG = {"cmu": 5.0, "lafan1": 1.0, "mixamo": 1.0}


@pytest.fixture(scope="module")
def rig_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rigs")
    paths = {}
    for name, (rig, scale, root_channels, joint_channels) in RIGS.items():
        paths[name] = folder / f"{name}_walk.bvh"
        synthesise_bvh(rig, paths[name], scale, root_channels, joint_channels)
    return paths


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_synthetic_rig_reproduces_the_bandai_bones(rig, rig_files):
    """The fixture itself: the synthetic file's own FK points every limb bone like the Bandai actor."""
    motion = read_bvh(rig_files[rig])
    bandai, _ = bandai_positions()
    _, pos = motion.forward_kinematics()
    names = [n.rsplit(":", 1)[-1] for n in motion.skeleton.names]
    pairs = [("LeftUpLeg", "LeftLeg", "UpperLeg_L", "LowerLeg_L"),
             ("RightLeg", "RightFoot", "LowerLeg_R", "Foot_R"),
             ("LeftArm", "LeftForeArm", "UpperArm_L", "LowerArm_L"),
             ("RightForeArm", "RightHand", "LowerArm_R", "Hand_R")]
    for a, b, ba, bb in pairs:
        ours = pos[:, names.index(b)] - pos[:, names.index(a)]
        assert angle_deg(ours, bandai[bb] - bandai[ba]).max() < 0.01, (rig, a)
    rest = np.linalg.norm(motion.skeleton.offsets[names.index("LeftLeg")])
    assert abs(rest * (CMU_UNIT_M if rig == "cmu" else 0.01) - 0.39) < 0.02  # thigh ~39 cm in file units


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_shipped_map_is_selected_and_motion_matches_the_source(rig, rig_files, reference):
    path = rig_files[rig]
    motion = read_bvh(path)
    assert select_joint_map(motion.skeleton.names, str(path)).name == rig
    clip = load_motion(path)
    ref_clip, bandai = reference
    assert clip.missing_joints == [] and clip.num_frames == ref_clip.num_frames and clip.fps == 30.0

    # Units: the horizontal pelvis track is the actor's, in metres (wrong units scale it).
    np.testing.assert_allclose(clip.root_position[:, :2], bandai["Hips"][:, :2], atol=1e-4)
    step = np.diff(clip.root_position[:, :2], axis=0)
    ref_step = np.diff(ref_clip.root_position[:, :2], axis=0)
    assert abs(np.linalg.norm(step, axis=1).sum() / np.linalg.norm(ref_step, axis=1).sum() - 1) < 0.01

    # Limb directions: SMPL FK bones point along the actor's bones.
    _, joints = clip.global_joints()
    for limb, err in limb_errors(joints, bandai).items():
        assert err.max() < 0.5, (rig, limb, err.max())
    # Trunk (pelvis -> neck) as from the Bandai file (CMU: within its spine-mapping offset, see above).
    _, ref_joints = ref_clip.global_joints()
    neck, pelvis = JOINT_INDEX["neck"], JOINT_INDEX["pelvis"]
    trunk = angle_deg(joints[:, neck] - joints[:, pelvis], ref_joints[:, neck] - ref_joints[:, pelvis])
    assert np.median(trunk) < 2 * PELVIS_TOLERANCE_DEG[rig], (rig, np.median(trunk))

    # Base-frame features: forward speed and gravity as from the Bandai file itself.
    feats, ref = features_of(clip), features_of(ref_clip)
    forward, ref_forward = np.median(feats.linear_velocity[:, 2]), np.median(ref.linear_velocity[:, 2])
    assert ref_forward > 0.8 and abs(forward / ref_forward - 1) < 0.03, (rig, forward, ref_forward)
    assert np.median(angle_deg(feats.projected_gravity, ref.projected_gravity)) < 5.0

    # Body: feet on the ground and a plausible fitted subject.
    assert abs(joints[:, [JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"]], 2].min()
               - min(bandai["Toes_L"][:, 2].min(), bandai["Toes_R"][:, 2].min())) < 0.02
    assert abs(clip.stature_m - ref_clip.stature_m) < 0.08, (rig, clip.stature_m, ref_clip.stature_m)


def _renamed(rig: list[RigJoint], names: dict[str, str]) -> list[RigJoint]:
    return [RigJoint(names[j.name], names[j.parent] if j.parent else None, j.source, j.direction)
            for j in rig]


STUDIO_NAMES = {"Hips": "pelvis_j", "Spine": "spine_a", "Spine1": "spine_b", "Spine2": "spine_c",
                "Neck": "neck_j", "Head": "head_j"}
for _side, _s in (("Left", "l"), ("Right", "r")):
    STUDIO_NAMES.update({f"{_side}UpLeg": f"thigh_{_s}", f"{_side}Leg": f"shin_{_s}",
                         f"{_side}Foot": f"foot_{_s}", f"{_side}ToeBase": f"ball_{_s}",
                         f"{_side}Shoulder": f"clavicle_{_s}", f"{_side}Arm": f"upperarm_{_s}",
                         f"{_side}ForeArm": f"forearm_{_s}", f"{_side}Hand": f"hand_{_s}"})
STUDIO = _renamed([*_t_pose_trunk(), *_t_pose_side("Left", 1.0, "ToeBase"),
                   *_t_pose_side("Right", -1.0, "ToeBase")], STUDIO_NAMES)


def test_user_joint_map_for_a_renamed_z_up_millimetre_rig(tmp_path, reference):
    path = tmp_path / "studio.bvh"
    synthesise_bvh(STUDIO, path, 10.0, "Xposition Yposition Zposition Yrotation Xrotation Zrotation",
                   "Yrotation Xrotation Zrotation", up="z")
    with pytest.raises(JointMapError, match="--joint-map") as err:
        load_motion(path)
    assert str(err.value).startswith(str(path))

    smpl_of = {"Hips": "pelvis", "Spine": "spine1", "Spine1": "spine2", "Spine2": "spine3", "Neck": "neck",
               "Head": "head"}
    for side, s in (("Left", "left"), ("Right", "right")):
        smpl_of.update({f"{side}UpLeg": f"{s}_hip", f"{side}Leg": f"{s}_knee", f"{side}Foot": f"{s}_ankle",
                        f"{side}ToeBase": f"{s}_foot", f"{side}Shoulder": f"{s}_collar",
                        f"{side}Arm": f"{s}_shoulder", f"{side}ForeArm": f"{s}_elbow",
                        f"{side}Hand": f"{s}_wrist"})
    user_map = tmp_path / "studio.toml"
    user_map.write_text('name = "studio"\nunits = "mm"\nup_axis = "z"\n[joints]\n'
                        + "".join(f'{smpl} = "{STUDIO_NAMES[rig]}"\n' for rig, smpl in smpl_of.items()))
    clip = load_motion(path, LoadOptions(joint_map=str(user_map)))
    ref_clip, bandai = reference
    assert clip.missing_joints == []
    # mm and Z-up in the file, metres in the clip:
    np.testing.assert_allclose(clip.root_position[:, :2], bandai["Hips"][:, :2], atol=1e-4)
    _, joints = clip.global_joints()
    for limb, err in limb_errors(joints, bandai).items():
        assert err.max() < 0.5, (limb, err.max())
    feats, ref = features_of(clip), features_of(ref_clip)
    # v, w and g as from the Bandai file (joint twists differ: the rig's twist is its own).
    np.testing.assert_allclose(feats.as_array()[:, :9], ref.as_array()[:, :9], atol=0.05)
    assert abs(clip.stature_m - ref_clip.stature_m) < 0.01


def test_rig_with_too_few_known_joints_is_refused_by_name(tmp_path):
    # A CMU-named capture of the legs and spine only (no arms): no shipped map fits.
    legs_only = [j for j in CMU if not any(p in j.name for p in ("Shoulder", "Arm", "Hand"))]
    path = tmp_path / "cmu_legs.bvh"
    _, scale, root_channels, joint_channels = RIGS["cmu"]
    synthesise_bvh(legs_only, path, scale, root_channels, joint_channels, frames=slice(0, 20))
    with pytest.raises(JointMapError) as err:
        load_motion(path)
    message = str(err.value)
    assert message.startswith(f"{path}: unknown skeleton")
    assert "LeftArm" in message and "--joint-map" in message
    assert "\n" not in message

    # A user map naming joints the file lacks: refused, naming the file and asking to fix the map.
    user_map = tmp_path / "cmu_copy.toml"
    user_map.write_text((Path(JOINT_MAPS) / "cmu.toml").read_text())
    with pytest.raises(JointMapError, match="fix the map") as err:
        load_motion(path, LoadOptions(joint_map=str(user_map)))
    assert str(err.value).startswith(str(path))
    # A map file that is not there: refused naming the map file.
    with pytest.raises(JointMapError) as err:
        load_motion(path, LoadOptions(joint_map=str(tmp_path / "nope.toml")))
    assert str(err.value).startswith(str(tmp_path / "nope.toml"))
