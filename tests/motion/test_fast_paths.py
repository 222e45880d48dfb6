"""The conversion fast paths give exactly (to the bit) what the straightforward code gives."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from adamorph import geometry as geo
from adamorph.motion import bvh, skeleton
from adamorph.motion.decimals import read_decimals
from adamorph.motion.resample import output_times
from tests.conftest import RUN, WALK
from tests.motion.test_bvh import TINY


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(np.ascontiguousarray(a).view(np.uint64),
                                                 np.ascontiguousarray(b).view(np.uint64))


@pytest.mark.parametrize("fps_in, fps_out", [(120.0, 30.0), (50.0, 30.0), (30.0, 47.3), (100.0, 7.0)])
def test_batched_slerp_is_scipy_slerp_per_joint(fps_in: float, fps_out: float) -> None:
    rng = np.random.default_rng(int(fps_in + fps_out))
    mats = Rotation.random(90 * 5, random_state=3).as_matrix().reshape(90, 5, 3, 3)
    mats[17, 2] *= 1.001  # not orthonormal: SciPy orthogonalises it, in either path
    src = np.arange(90) / fps_in + rng.uniform(0, 1e-4, 90).cumsum()
    for dst in (output_times(90, fps_in, fps_out), np.linspace(src[0] - 1, src[-1] + 1, 57)):
        clamped = np.clip(dst, src[0], src[-1])
        per_joint = np.stack([Slerp(src, Rotation.from_matrix(mats[:, j]))(clamped).as_matrix() for j in range(5)], 1)
        assert _same_bits(geo.slerp_resample(mats, src, dst), per_joint)


def test_loadtxt_values_are_fromstring_values() -> None:
    for path in (WALK, RUN):
        text = path.read_text()
        body = text[text.index("Frame Time:"):].split("\n", 1)[1]
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            reference = np.fromstring(body, dtype=np.float64, sep=" ")
        assert _same_bits(bvh._motion_values(body), reference)
        assert _same_bits(bvh._motion_values(body.replace("\n", "\r\n").replace(" ", "\t")), reference)
    assert bvh._motion_values("1 2\x1c3\n") is None  # not whitespace to C: np.fromstring decides


def _skeleton_fields(skel: bvh.BVHSkeleton) -> tuple:
    return (skel.names, skel.parents, skel.offsets.tolist(), skel.channels,
            {j: o.tolist() for j, o in skel.end_sites.items()})


def test_repeated_header_gives_independent_skeletons() -> None:
    first, second = bvh.parse_bvh(TINY, "a.bvh"), bvh.parse_bvh(TINY, "b.bvh")
    assert _skeleton_fields(first.skeleton) == _skeleton_fields(second.skeleton)
    assert first.skeleton is not second.skeleton
    first.skeleton.names[0] = "changed"
    first.skeleton.offsets[1, 1] = 99.0
    first.skeleton.channels[0].pop()
    assert _skeleton_fields(bvh.parse_bvh(TINY, "c.bvh").skeleton) == _skeleton_fields(second.skeleton)


def test_joint_positions_are_forward_kinematics_positions(walk_clip) -> None:  # noqa: ANN001
    args = (walk_clip.root_position, walk_clip.root_rotation, walk_clip.local_rotations, walk_clip.rest_offsets)
    _, positions = skeleton.forward_kinematics(*args)
    assert _same_bits(skeleton.joint_positions(*args), positions)
    assert _same_bits(skeleton.joint_positions(*args, [10, 7, 21]), positions[:, [10, 7, 21]])
    by_joint = np.ascontiguousarray(walk_clip.local_rotations.transpose(1, 0, 2, 3))
    assert _same_bits(skeleton.joint_positions(*args[:2], by_joint, args[3], joint_major=True), positions)


def test_forward_kinematics_matches_per_joint_products(walk_clip) -> None:  # noqa: ANN001
    """The grouped FK computes each joint as the plain per-joint loop does."""
    root_p, root_r, local, offsets = (walk_clip.root_position, walk_clip.root_rotation,
                                      walk_clip.local_rotations, walk_clip.rest_offsets)
    rot = np.empty((len(root_p), 22, 3, 3))
    pos = np.empty((len(root_p), 22, 3))
    rot[:, 0], pos[:, 0] = root_r, root_p
    for j in range(1, 22):
        parent = skeleton.SMPL_BODY_PARENTS[j]
        rot[:, j] = rot[:, parent] @ local[:, j - 1]
        pos[:, j] = pos[:, parent] + rot[:, parent] @ offsets[j]
    fk_rot, fk_pos = skeleton.forward_kinematics(root_p, root_r, local, offsets)
    assert _same_bits(fk_rot, rot) and _same_bits(fk_pos, pos)


def test_bvh_positions_subset_matches_full_fk() -> None:
    motion = bvh.read_bvh(WALK)
    rot, pos = motion.forward_kinematics()
    sub_rot, sub_pos = motion.forward_kinematics([5, 17])
    assert _same_bits(sub_rot, rot)
    wanted = {5, 17}
    for joint in (5, 17):
        while joint >= 0:
            wanted.add(joint)
            joint = motion.skeleton.parents[joint]
    assert _same_bits(sub_pos[:, sorted(wanted)], pos[:, sorted(wanted)])
    assert np.isnan(sub_pos[:, [j for j in range(len(motion.skeleton.names)) if j not in wanted]]).all()


def test_compiled_decimals_are_strtod_values() -> None:
    for path in (WALK, RUN):
        raw = path.read_bytes()
        start = raw.index(b"\n", raw.index(b"Frame Time:")) + 1
        reference = np.fromstring(raw[start:].decode(), dtype=np.float64, sep=" ")
        assert _same_bits(read_decimals(raw, start, reference.size), reference)
    rng = np.random.default_rng(5)
    values = np.concatenate([rng.normal(0, 100, 20_000), rng.normal(0, 1e-4, 5_000), [0.0, -0.0, 1.0, 1e9]])
    for form in ("%.6f", "%.3f", "%.15g", "%.6e", "%.12E", "%+.2f"):
        text = "\t".join(form % v for v in values) + "\r\n"
        assert _same_bits(read_decimals(text.encode(), 0, values.size),
                          np.fromstring(text, dtype=np.float64, sep=" "))


@pytest.mark.parametrize("text", ["1 2 nan", "1 inf 2", "0x10 1 2", "1 2.5.3 1", "1 2 3e", "1 - 2",
                                  "1 2 6.61995e-29", "1 2 12345678901234567890", "1 2 3,", "1 2\x0b3"])
def test_compiled_decimals_leave_other_text_to_numpy(text: str) -> None:
    assert read_decimals(text.encode(), 0, 3) is None


def test_compiled_decimals_count_every_number() -> None:
    assert read_decimals(b"1 2 3 4", 0, 3) is None  # more numbers than expected
    assert read_decimals(b"1 2", 0, 3) is None
    assert read_decimals(b"xx 1 .5 5.", 3, 3).tolist() == [1.0, 0.5, 5.0]
    assert np.signbit(read_decimals(b"-0.000000", 0, 1)[0])


def _per_joint_fk(motion: bvh.BVHMotion, wanted: set[int] | None) -> tuple[np.ndarray, np.ndarray]:
    """The straightforward joint-major FK: one product per joint, in file order."""
    local_rot, local_trans = motion._local_transforms_by_joint()
    rot = np.empty_like(local_rot)
    pos = np.full_like(local_trans, np.nan)
    for joint, parent in enumerate(motion.skeleton.parents):
        if parent < 0:
            rot[joint], pos[joint] = local_rot[joint], local_trans[joint]
            continue
        rot[joint] = rot[parent] @ local_rot[joint]
        if wanted is None or joint in wanted:
            pos[joint] = pos[parent] + (rot[parent] @ local_trans[joint][..., None])[..., 0]
    return rot, pos


# Two roots, a three-way fork and uneven limbs: runs of every kind (shared parent, strided, single).
FORKED = """HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT B
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT C
    {
      OFFSET 1 0 0
      CHANNELS 2 Xrotation Zrotation
      End Site
      {
        OFFSET 0 0 1
      }
    }
  }
  JOINT D
  {
    OFFSET 0 2 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    JOINT E
    {
      OFFSET 2 0 0
      CHANNELS 1 Xrotation
      End Site
      {
        OFFSET 0 1 0
      }
    }
  }
  JOINT F
  {
    OFFSET 3 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
}
ROOT G
{
  OFFSET 5 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT H
  {
    OFFSET 0 0 1
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
"""


def test_grouped_bvh_fk_is_the_per_joint_loop() -> None:
    rng = np.random.default_rng(11)
    forked = FORKED + "".join(" ".join(f"{v:.4f}" for v in rng.uniform(-170, 170, 27)) + "\n" for _ in range(3))
    for motion in (bvh.read_bvh(WALK), bvh.read_bvh(RUN), bvh.parse_bvh(forked, "forked.bvh")):
        num_joints = len(motion.skeleton.names)
        for joints in (None, [0], [num_joints - 1], list(range(0, num_joints, 3)), [5, 16, 17, 20, 21]):
            joints = None if joints is None else [j for j in joints if j < num_joints]
            rot, pos = motion.forward_kinematics_by_joint(joints)
            ref_rot, ref_pos = _per_joint_fk(motion, bvh._with_ancestors(motion.skeleton.parents, joints))
            assert _same_bits(rot, ref_rot)
            assert np.array_equal(np.isnan(pos), np.isnan(ref_pos))
            assert _same_bits(np.nan_to_num(pos), np.nan_to_num(ref_pos))


def test_fk_runs_cover_every_joint_once() -> None:
    parents = tuple(bvh.read_bvh(WALK).skeleton.parents)
    roots, rotation_runs, position_runs = bvh._fk_plan(parents, None)
    covered = sorted(j for joints, _ in rotation_runs for j in range(len(parents))[joints])
    assert roots == (0,) and covered == list(range(1, len(parents)))
    for joints, parent_rows in (*rotation_runs, *position_runs):
        children = list(range(len(parents)))[joints]
        parent_list = list(range(len(parents)))[parent_rows]
        assert [parents[j] for j in children] == (parent_list if len(parent_list) > 1 else parent_list * len(children))
    assert len(rotation_runs) < len(parents) - 1  # the point: fewer numpy calls than joints


def test_bvh_to_clip_rotations_are_the_per_joint_products() -> None:
    """bvh_to_clip's stacked products and cached per-rig lists give what a loop over joints gives."""
    from adamorph.motion import capture
    from adamorph.motion.joint_maps import select_joint_map

    body = skeleton.load_embedded_body_model()
    for path in (WALK, RUN):
        motion = bvh.read_bvh(path)
        joint_map = select_joint_map(motion.skeleton.names, str(path))
        clip = capture.bvh_to_clip(motion, joint_map, body)
        aligner = capture.CaptureAligner(motion, joint_map)
        cap = aligner.capture_of
        world = capture.UP_TO_WORLD[joint_map.up_axis]
        alignment = capture._fitted_alignment(aligner, body, joint_map.metres_per_unit, world, joint_map.up_axis, None)
        betas, tpose = alignment.betas, alignment.tpose
        capture_rot, _ = motion.forward_kinematics_by_joint()
        num_frames = motion.num_frames
        global_rot = np.empty((22, num_frames, 3, 3))
        for j in range(22):
            if j in cap:
                right = np.swapaxes(tpose[cap[j]], -1, -2) @ world.T
                global_rot[j] = ((world @ capture_rot[cap[j]]).reshape(-1, 3) @ right).reshape(num_frames, 3, 3)
            else:
                global_rot[j] = global_rot[skeleton.SMPL_BODY_PARENTS[j]]
        local = np.empty((num_frames, 21, 3, 3))
        for j in range(1, 22):
            parent = skeleton.SMPL_BODY_PARENTS[j]
            local[:, j - 1] = np.eye(3) if j not in cap else np.swapaxes(global_rot[parent], -1, -2) @ global_rot[j]
        assert _same_bits(clip.root_rotation, global_rot[0]) and _same_bits(clip.local_rotations, local)
        assert _same_bits(clip.rest_offsets, body.rest_offsets(betas)) and clip.stature_m == body.stature(betas)
        assert clip.missing_joints == [n for j, n in enumerate(skeleton.SMPL_BODY_JOINTS) if j not in cap]


def test_compiled_reader_values_whatever_the_header_holds(tmp_path) -> None:  # noqa: ANN001
    """read_bvh tries the compiled reader wherever the file's bytes line up with its text, a plain
    header or not (a latin-1 joint name, a 0x1c control): the values np.fromstring reads."""
    text = WALK.read_text()
    at = text.index("\n", text.index("Frame Time:")) + 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        reference = np.fromstring(text[at:], dtype=np.float64, sep=" ")
    variants = {"latin1.bvh": text.replace("Hips", "H\xfcps", 1).encode("latin-1"),
                "control.bvh": text.replace("HIERARCHY", "HIERARCHY\x1c", 1).encode(),
                "utf8.bvh": text.replace("Hips", "H\xfcps", 1).encode()}  # offsets differ: NumPy reads
    for name, data in variants.items():
        (tmp_path / name).write_bytes(data)
        motion = bvh.read_bvh(tmp_path / name)
        assert _same_bits(motion.values.ravel(), reference), name
    assert bvh.read_bvh(tmp_path / "latin1.bvh").skeleton.names[1] == "H\xfcps"
