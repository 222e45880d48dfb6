"""Write the bad-input corpus: broken BVH, AMASS npz, MCAP and robot-model files.

Every file is derived from the real clips in ``examples/data`` (or from files made from them with
adamorph itself), so a case differs from a good file in exactly the way its name says. Nothing is
committed: the tests call ``make_corpus(tmp_path)``; to look at the files yourself run

    /work/venv/bin/python tests/bad_inputs/make_corpus.py /tmp/corpus

which writes the files and ``manifest.json`` (name, file, kind, what the error must mention).

Kinds: ``bvh``, ``npz``, ``mcap`` (inputs of convert / ik / info / view / render; MCAP also of
retarget), ``h5`` (robot files: view / render), ``model`` (input of ``robots add``) and ``ckpt``
(model checkpoints: retarget / prompts / adapt). ``expect`` is a case-insensitive fragment the one-line error must contain
(``None``: any clean error will do).
"""

from __future__ import annotations

import io
import json
import random
import re
import struct
import sys
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "examples" / "data"
BASE_BVH = DATA / "bandai_run_normal.bvh"  # the shortest shipped clip (68 frames)
SMALL_FRAMES = 12  # good files are trimmed to this many frames: fast to convert, still real motion


@dataclass(frozen=True)
class Case:
    name: str
    file: str  # file name inside the corpus directory
    kind: str  # bvh | npz | mcap | h5 | model
    expect: str | None = None  # fragment of the error message (lower-case compare)
    # commands for which a clean success is also acceptable (odd but legal input: one frame,
    # an MCAP without human channels for `info`); ``"*"``: every command
    may_succeed: tuple[str, ...] = ()
    names_file: bool = True  # False: the message may name another file (e.g. the robot file it needs)


# -- good base files -----------------------------------------------------------------------------
def bvh_parts(text: str) -> tuple[str, list[str], str]:
    """(HIERARCHY text, frame lines, frame-time line) of a BVH file."""
    head, _, motion = text.partition("MOTION")
    lines = [line for line in motion.splitlines() if line.strip()]
    frame_time_line = lines[1]
    return head, lines[2:], frame_time_line


def build_bvh(head: str, frames: list[str], frame_time: str = "0.0333333", declared: int | None = None) -> str:
    count = len(frames) if declared is None else declared
    return f"{head}MOTION\nFrames:\t{count}\nFrame Time:\t{frame_time}\n" + "\n".join(frames) + "\n"


def small_bvh_text(frames: int = SMALL_FRAMES) -> str:
    head, lines, _ = bvh_parts(BASE_BVH.read_text())
    return build_bvh(head, lines[:frames])


def good_npz_arrays(layout: str = "smplh") -> dict[str, np.ndarray]:
    from adamorph.motion.amass import clip_to_amass_arrays
    from adamorph.motion.bvh import parse_bvh
    from adamorph.motion.capture import bvh_to_clip
    from adamorph.motion.joint_maps import select_joint_map
    from adamorph.motion.load import get_body_model

    motion = parse_bvh(small_bvh_text(), "small.bvh")
    clip = bvh_to_clip(motion, select_joint_map(motion.skeleton.names, "small.bvh"),
                       get_body_model(None, "smplx", "neutral", 10))
    return clip_to_amass_arrays(clip, layout)


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def good_mcap_bytes(workdir: Path) -> bytes:
    """An MCAP written by ``convert`` from the small BVH."""
    from adamorph.convert import convert_files

    source = workdir / "_good_small.bvh"
    source.write_text(small_bvh_text())
    target = workdir / "_good_small.mcap"
    report = convert_files([source], workdir, single_output=target)
    assert not report.failed, report.failed
    data = target.read_bytes()
    source.unlink()
    target.unlink()
    return data


# -- MCAP surgery ----------------------------------------------------------------------------------
OP_CHUNK = 0x06
OP_FOOTER = 0x02
MAGIC = b"\x89MCAP0\r\n"


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, start offset, total length) of every top-level record."""
    records, offset = [], len(MAGIC)
    while offset + 9 <= len(data) - len(MAGIC):
        opcode, length = struct.unpack_from("<BQ", data, offset)
        records.append((opcode, offset, 9 + length))
        offset += 9 + length
    return records


def first_chunk(data: bytes) -> tuple[int, int]:
    return next((start, length) for op, start, length in mcap_records(data) if op == OP_CHUNK)


def flip_byte(data: bytes, offset: int) -> bytes:
    return data[:offset] + bytes([data[offset] ^ 0xFF]) + data[offset + 1:]


def chunk_crc_mismatch(data: bytes) -> bytes:
    """Keep the chunk's records valid but store a wrong uncompressed CRC."""
    start, _ = first_chunk(data)
    crc_offset = start + 9 + 8 + 8 + 8  # opcode+len, start time, end time, uncompressed size
    (crc,) = struct.unpack_from("<I", data, crc_offset)
    return data[:crc_offset] + struct.pack("<I", crc ^ 0x1) + data[crc_offset + 4:]


def write_custom_mcap(channels: list[tuple[str, str, str, bytes]], messages: list[tuple[str, bytes]],
                      *, summary: bool = True) -> bytes:
    """An MCAP with (topic, schema name, schema encoding, schema data) channels and raw messages."""
    from mcap.writer import Writer

    buffer = io.BytesIO()
    writer = Writer(buffer, use_summary_offsets=summary, repeat_channels=summary, repeat_schemas=summary,
                    use_statistics=summary, use_chunking=True)
    writer.start("adamorph-test", "bad-corpus")
    ids = {}
    for topic, name, encoding, schema_data in channels:
        schema_id = writer.register_schema(name, encoding, schema_data) if name else 0
        ids[topic] = writer.register_channel(topic, "protobuf" if encoding == "protobuf" else "json", schema_id)
    for index, (topic, payload) in enumerate(messages):
        writer.add_message(ids[topic], log_time=index, publish_time=index, data=payload)
    writer.finish()
    return buffer.getvalue()


def human_schema(name: str) -> bytes:
    from adamorph.io import schemas

    return schemas.schema_data(name)


# -- the corpus ----------------------------------------------------------------------------------
def _bvh_cases() -> dict[str, tuple[bytes | str, str | None]]:
    text = small_bvh_text()
    head, frames, _ = bvh_parts(text)
    values = frames[0].split()
    rng = random.Random(1)

    def frame_with(index: int, token: str) -> list[str]:
        row = list(values)
        row[index] = token
        return [" ".join(row)] + frames[1:]

    renamed = head
    for number, name in enumerate(dict.fromkeys(w for w in head.split() if w[:1].isalpha()
                                                and w not in {"HIERARCHY", "ROOT", "JOINT", "End", "Site",
                                                              "OFFSET", "CHANNELS"} and "position" not in w
                                                and "rotation" not in w)):
        renamed = renamed.replace(f" {name}\n", f" bone{number}\n")
    joints = head.count("JOINT")
    deep = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
    deep += "".join(f"JOINT j{k}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n" for k in range(1100))
    deep += "}\n" * 1101
    return {
        "bvh_empty": (b"", "empty"),
        "bvh_whitespace_only": (b"  \n\t\n", "empty"),
        "bvh_binary_garbage": (bytes(rng.randrange(256) for _ in range(4096)), None),
        "bvh_nul_bytes": (text[:400] + "\x00\x00\x00" + text[400:], "binary"),
        "bvh_utf16": (text.encode("utf-16"), "binary"),
        "bvh_truncated_in_hierarchy": (text[: len(head) // 2], "motion"),
        "bvh_truncated_after_motion": (head + "MOTION\n", "frames"),
        "bvh_truncated_mid_frames": (text[: len(text) - len(frames[-1]) // 2 - len(frames[-2])], "truncated"),
        "bvh_nan_channel": (build_bvh(head, frame_with(5, "nan")), "nan"),
        "bvh_inf_channel": (build_bvh(head, frame_with(7, "inf")), "infinite"),
        "bvh_neg_inf_channel": (build_bvh(head, frame_with(3, "-inf")), "infinite"),
        "bvh_overflow_channel": (build_bvh(head, frame_with(4, "1e999")), "infinite"),
        "bvh_absurd_position": (build_bvh(head, frame_with(1, "1e300")), "plausible"),
        "bvh_non_numeric_channel": (build_bvh(head, frame_with(2, "abc")), "non-numeric"),
        "bvh_extra_value_in_frame": (build_bvh(head, [frames[0] + " 1.0"] + frames[1:]), "channel count"),
        "bvh_missing_value_in_frame": (build_bvh(head, [" ".join(values[:-1])] + frames[1:]), "frames"),
        "bvh_channels_count_too_small": (head.replace("CHANNELS 6", "CHANNELS 5", 1), "channels"),
        "bvh_channels_count_too_big": (build_bvh(head.replace("CHANNELS 6", "CHANNELS 7", 1), frames), "channels"),
        "bvh_channels_count_negative": (build_bvh(head.replace("CHANNELS 6", "CHANNELS -1", 1), frames), "channels"),
        "bvh_channels_count_text": (build_bvh(head.replace("CHANNELS 6", "CHANNELS six", 1), frames), "channels"),
        "bvh_unknown_channel": (build_bvh(head.replace("Zrotation", "Wrotation", 1), frames), "channels"),
        "bvh_repeated_channel": (build_bvh(head.replace("Xrotation", "Zrotation", 1), frames), "channels"),
        "bvh_no_channels": (build_bvh(head.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation "
                                                   "Xrotation Yrotation", "CHANNELS 0"), [""]), None),
        "bvh_duplicate_joint": (build_bvh(head.replace("JOINT Spine", "JOINT Hips", 1), frames), "duplicate"),
        "bvh_frame_time_zero": (build_bvh(head, frames, frame_time="0"), "frame time"),
        "bvh_frame_time_negative": (build_bvh(head, frames, frame_time="-0.0333"), "frame time"),
        "bvh_frame_time_absurd": (build_bvh(head, frames, frame_time="1e9"), "frame time"),
        "bvh_frame_time_tiny": (build_bvh(head, frames, frame_time="1e-12"), "frame time"),
        "bvh_frame_time_nan": (build_bvh(head, frames, frame_time="nan"), "frame time"),
        "bvh_frame_time_text": (build_bvh(head, frames, frame_time="fast"), "frame time"),
        "bvh_million_frames_declared": (build_bvh(head, frames[:3], declared=1_000_000), "truncated"),
        "bvh_too_many_frames_declared": (build_bvh(head, frames[:3], declared=10**12), "frames"),
        "bvh_zero_frames": (build_bvh(head, [], declared=0), "frames"),
        "bvh_negative_frames": (build_bvh(head, frames, declared=-3), "frames"),
        "bvh_frames_text": (f"{head}MOTION\nFrames: many\nFrame Time: 0.0333\n" + "\n".join(frames), "frames"),
        "bvh_missing_frame_time": (f"{head}MOTION\nFrames: {len(frames)}\n" + "\n".join(frames), "frame time"),
        "bvh_no_hierarchy_keyword": (text.replace("HIERARCHY", "HIERARCH", 1), "hierarchy"),
        "bvh_no_root": ("HIERARCHY\nMOTION\nFrames: 1\nFrame Time: 0.03\n1 2 3\n", "root"),
        "bvh_joint_outside_root": ("HIERARCHY\nJOINT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 1\n"
                                   "Frame Time: 0.03\n", "outside"),
        "bvh_missing_close_brace": (build_bvh(head.rstrip().rstrip("}"), frames), "missing"),
        "bvh_extra_close_brace": (build_bvh(head + "}\n", frames), "unbalanced"),
        "bvh_nan_offset": (build_bvh(head.replace("OFFSET -0.726466", "OFFSET nan", 1), frames), "offset"),
        "bvh_huge_offset": (build_bvh(head.replace("OFFSET 15.7357", "OFFSET 1e300", 1), frames), "bone"),
        "bvh_zero_offsets": (build_bvh(re.sub(r"OFFSET [^\n]*", "OFFSET 0 0 0", head), frames), None, ("*",)),
        "bvh_bad_offset": (build_bvh(head.replace("OFFSET -0.726466", "OFFSET x", 1), frames), "number"),
        "bvh_unknown_keyword": (build_bvh(head.replace("OFFSET", "OFSET", 1), frames), "unexpected"),
        "bvh_too_many_joints": (deep + "MOTION\nFrames: 1\nFrame Time: 0.03\n0 0 0\n", "joints"),
        "bvh_unknown_skeleton": (build_bvh(renamed, frames), "joint map"),
        "bvh_one_frame": (build_bvh(head, frames[:1]), None, ("*",)),
        "bvh_only_root_joint": ("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n"
                                "}\nMOTION\nFrames: 2\nFrame Time: 0.03\n0 0 0\n1 1 1\n", "joint map"),
        "bvh_npz_renamed": (npz_bytes({"poses": np.zeros((2, 156))}), None),
        "bvh_single_line": (text.replace("\n", " "), None, ("*",)),
        f"bvh_{joints}_joints_wrong_frame_width": (build_bvh(head, [" ".join(values * 2)] * 3), "channel count"),
    }


def _npz_cases() -> dict[str, tuple[bytes, str | None]]:
    good = good_npz_arrays("smplh")
    good_x = good_npz_arrays("smplx")
    raw = npz_bytes(good)
    frames = good["poses"].shape[0]

    def edit(**changes) -> bytes:
        arrays = {k: v for k, v in good.items() if k not in changes or changes[k] is not None}
        arrays.update({k: v for k, v in changes.items() if v is not None})
        return npz_bytes(arrays)

    def drop(*keys: str, base: dict | None = None) -> bytes:
        return npz_bytes({k: v for k, v in (base or good).items() if k not in keys})

    nan_poses = good["poses"].copy()
    nan_poses[3, 10] = np.nan
    inf_trans = good["trans"].copy()
    inf_trans[0, 2] = np.inf
    objects = np.empty(frames, dtype=object)
    objects[:] = [list(row) for row in good["poses"]]
    structured = np.zeros(frames, dtype=[("a", "f8"), ("b", "f8")])
    npy = io.BytesIO()
    np.save(npy, good["poses"])
    # a member whose bytes no longer match the zip CRC (stored, not deflated: np.savez)
    crc_bad = bytearray(raw)
    name_at = crc_bad.find(b"poses.npy")
    crc_bad[name_at + 200] ^= 0x55  # inside poses' array data, after its .npy header
    not_npy = io.BytesIO()
    with zipfile.ZipFile(not_npy, "w") as archive:
        archive.writestr("poses.npy", b"this is not an npy array")
        archive.writestr("trans.npy", b"\x93NUMPY garbage")
    return {
        "npz_empty": (b"", "empty"),
        "npz_binary_garbage": (bytes(random.Random(2).randrange(256) for _ in range(2048)), "npz"),
        "npz_truncated_half": (raw[: len(raw) // 2], None),
        "npz_truncated_tail": (raw[:-30], None),
        "npz_single_npy": (npy.getvalue(), "npy"),
        "npz_bvh_renamed": (small_bvh_text().encode(), "npz"),
        "npz_crc_mismatch": (bytes(crc_bad), None),
        "npz_member_not_npy": (not_npy.getvalue(), None),
        "npz_no_arrays": (npz_bytes({}), "missing keys"),
        "npz_missing_trans": (drop("trans"), "missing keys"),
        "npz_missing_poses": (drop("poses"), "missing keys"),
        "npz_smplx_missing_pose_body": (drop("pose_body", base=good_x), "missing keys"),
        "npz_poses_too_few_columns": (edit(poses=good["poses"][:, :10]), "poses"),
        "npz_poses_odd_columns": (edit(poses=good["poses"][:, :100]), "columns"),
        "npz_poses_1d": (edit(poses=good["poses"].ravel()), "shape"),
        "npz_poses_3d": (edit(poses=good["poses"][:, None, :]), "shape"),
        "npz_poses_scalar": (edit(poses=np.array(1.0)), "shape"),
        "npz_trans_wrong_width": (edit(trans=good["trans"][:, :2]), "trans"),
        "npz_trans_frame_mismatch": (edit(trans=good["trans"][:-2]), "frames"),
        "npz_smplx_pose_body_wrong": (npz_bytes({**good_x, "pose_body": good_x["pose_body"][:, :60]}), "pose_body"),
        "npz_object_poses": (edit(poses=objects), "python objects"),
        "npz_object_gender": (edit(gender=np.array([{"x": 1}], dtype=object)), "python objects"),
        "npz_object_betas": (edit(betas=np.array([1, "a"], dtype=object)), "python objects"),
        "npz_structured_poses": (edit(poses=structured), "dtype"),
        "npz_string_poses": (edit(poses=np.array(["a"] * frames)), "numeric"),
        "npz_complex_poses": (edit(poses=good["poses"].astype(complex)), "numeric"),
        "npz_bool_poses": (edit(poses=good["poses"] > 0), "numeric"),
        "npz_nan_poses": (edit(poses=nan_poses), "nan"),
        "npz_inf_trans": (edit(trans=inf_trans), "nan or infinite"),
        "npz_nan_betas": (edit(betas=np.full(10, np.nan)), "nan"),
        "npz_zero_frames": (edit(poses=good["poses"][:0], trans=good["trans"][:0]), "no frames"),
        "npz_zero_frame_rate": (edit(mocap_framerate=np.array(0.0)), "frame rate"),
        "npz_negative_frame_rate": (edit(mocap_framerate=np.array(-120.0)), "frame rate"),
        "npz_nan_frame_rate": (edit(mocap_framerate=np.array(np.nan)), "nan"),
        "npz_frame_rate_array": (edit(mocap_framerate=np.array([30.0, 60.0])), "one number"),
        "npz_frame_rate_text": (edit(mocap_framerate=np.array("fast")), "numeric"),
        "npz_no_frame_rate": (edit(mocap_framerate=None), "frame rate"),
        "npz_gender_number": (edit(gender=np.array(3)), "string"),
        "npz_gender_array": (edit(gender=np.array(["male", "female"])), None),
        "npz_betas_huge": (edit(betas=np.full(10, 1e6)), "plausible"),
        "npz_betas_many": (edit(betas=np.zeros(5000)), None, ("*",)),
        "npz_one_frame": (edit(poses=good["poses"][:1], trans=good["trans"][:1]), None, ("*",)),
        "npz_absurd_trans": (edit(trans=np.full_like(good["trans"], 1e300)), "plausible"),
        "npz_frame_rate_absurd": (edit(mocap_framerate=np.array(1e12)), "frame rate"),
    }


def _mcap_cases(workdir: Path) -> dict[str, tuple[bytes, str | None]]:
    from adamorph.io.mcap_human import EXPECTED_SCHEMAS, frame_transforms_schema

    good = good_mcap_bytes(workdir)
    start, length = first_chunk(good)
    records = mcap_records(good)
    footer_start = next(s for op, s, _ in records if op == OP_FOOTER)
    summary_start = footer_start - 20  # somewhere inside the summary section
    human = [(topic, name, "protobuf", human_schema(name.split(".")[-1])) for topic, name in EXPECTED_SCHEMAS.items()]
    garbage = [(topic, b"\xff\xff\xff\xff garbage") for topic, _, _, _ in human]
    skeleton_cls = __import__("adamorph.io.schemas", fromlist=["message_class"]).message_class
    skeleton_only = [(human[0][0], skeleton_cls("HumanSkeleton")(joint_names=["a"], parents=[-1, 0],
                                                                  rest_offsets_m=[0.0] * 3).SerializeToString())]
    footer_body = footer_start + 9
    huge_summary = good[:footer_body] + struct.pack("<Q", 2**40) + good[footer_body + 8:]
    return {
        "mcap_empty": (b"", "mcap"),
        "mcap_binary_garbage": (bytes(random.Random(3).randrange(256) for _ in range(4096)), "mcap"),
        "mcap_magic_only": (MAGIC, "truncated"),
        "mcap_magic_twice": (MAGIC + MAGIC, "truncated"),
        "mcap_truncated_mid_chunk": (good[: start + length // 2], "truncated"),
        "mcap_truncated_last_byte": (good[:-1], "truncated"),
        "mcap_truncated_mid_chunk_with_magic": (good[: start + length // 2] + MAGIC, None),
        "mcap_chunk_crc_mismatch": (chunk_crc_mismatch(good), "crc"),
        "mcap_chunk_data_flipped": (flip_byte(good, start + length // 2), None),
        "mcap_summary_flipped": (flip_byte(good, summary_start), None),
        "mcap_footer_points_past_end": (huge_summary, None),
        "mcap_middle_cut_out": (good[: start + 100] + good[start + length - 100:], None),
        "mcap_bvh_renamed": (small_bvh_text().encode(), "not an mcap"),
        "mcap_npz_renamed": (npz_bytes({"poses": np.zeros((2, 156))}), "not an mcap"),
        "mcap_no_channels": (write_custom_mcap([], []), "missing channel", ("info",)),
        "mcap_only_tf": (write_custom_mcap([("/tf", "foxglove.FrameTransforms", "protobuf",
                                             frame_transforms_schema())], []), "missing channel", ("info",)),
        "mcap_missing_features": (write_custom_mcap(human[:2], []), "/human/features", ("info",)),
        "mcap_wrong_schema_name": (write_custom_mcap([(t, "foo.Bar" if t == "/human/pose" else n, e, d)
                                                       for t, n, e, d in human], []), "schema", ("info",)),
        "mcap_json_schema": (write_custom_mcap([(t, n, "jsonschema", b"{}") for t, n, _, _ in human], []), "schema", ("info",)),
        "mcap_no_schema": (write_custom_mcap([(t, "", "", b"") for t, _, _, _ in human], []), "schema", ("info",)),
        "mcap_garbage_schema_data": (write_custom_mcap([(t, n, e, b"\x00garbage") for t, n, e, _ in human],
                                                       [(human[1][0], b"\x08\x01")]), None, ("info",)),
        "mcap_garbage_messages": (write_custom_mcap(human, garbage), None),
        "mcap_no_skeleton_message": (write_custom_mcap(human, []), "no message", ("info",)),
        "mcap_skeleton_inconsistent": (write_custom_mcap(human, skeleton_only), None, ("info",)),
        "mcap_no_summary": (write_custom_mcap(human, garbage, summary=False), None),
    }


def good_h5_bytes(workdir: Path) -> bytes:
    """An HDF5 robot file as ``ik --h5`` writes it: the small clip and a made-up G1 trajectory."""
    from adamorph.io.hdf5 import write_robot_h5
    from adamorph.motion.load import load_motion
    from adamorph.robots.registry import get_robot
    from adamorph.robots.trajectory import RobotTrajectory

    source = workdir / "_good_small.bvh"
    source.write_text(small_bvh_text())
    clip = load_motion(source)
    robot = get_robot("unitree_g1")
    frames = clip.num_frames
    trajectory = RobotTrajectory("unitree_g1", clip.fps, clip.root_position.copy(),
                                 np.tile([1.0, 0.0, 0.0, 0.0], (frames, 1)), np.zeros((frames, robot.dof)),
                                 tuple(robot.joint_names), np.asarray(robot.joint_ranges), np.zeros(frames), "teacher")
    target = workdir / "_good_small.h5"
    write_robot_h5(target, [trajectory], human=clip, attrs={"source_file": str(source)})
    data = target.read_bytes()
    source.unlink()
    target.unlink()
    return data


def _h5_cases(workdir: Path) -> dict[str, tuple[bytes, str | None]]:
    import h5py

    good = good_h5_bytes(workdir)

    def edited(change) -> bytes:
        path = workdir / "_edit.h5"
        path.write_bytes(good)
        with h5py.File(path, "r+") as h5:
            change(h5)
        data = path.read_bytes()
        path.unlink()
        return data

    def replace(h5, name, value):
        del h5[name]
        h5[name] = value

    return {
        "h5_empty": (b"", None),
        "h5_binary_garbage": (bytes(random.Random(5).randrange(256) for _ in range(4096)), None),
        "h5_truncated": (good[: len(good) // 2], None),
        "h5_superblock_flipped": (flip_byte(good, 20), None),
        "h5_no_format": (edited(lambda h5: h5.attrs.__delitem__("format")), None),
        "h5_no_robots": (edited(lambda h5: h5.__delitem__("robots")), None, ("view",)),
        "h5_missing_dof_pos": (edited(lambda h5: h5.__delitem__("robots/unitree_g1/dof_pos")), None),
        "h5_dof_pos_wrong_shape": (edited(lambda h5: replace(h5, "robots/unitree_g1/dof_pos", np.zeros((3, 2)))), None),
        "h5_nan_root": (edited(lambda h5: replace(h5, "robots/unitree_g1/root_pos",
                                                  np.full((SMALL_FRAMES, 3), np.nan))), None),
        "h5_unknown_robot": (edited(lambda h5: h5.move("robots/unitree_g1", "robots/no_such_robot")),
                             "no_such_robot"),
        "h5_mcap_renamed": (good_mcap_bytes(workdir), None),
    }


URDF_BODY = """<robot name="r">
  <link name="pelvis"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  {links}
</robot>
"""


def _model_cases() -> dict[str, tuple[bytes | str, str | None]]:
    one_body_mjcf = ('<mujoco><worldbody><body name="pelvis"><freejoint/><geom size="0.1"/></body>'
                     "</worldbody></mujoco>")
    arm_only_mjcf = ('<mujoco><worldbody><body name="pelvis"><freejoint/><geom size="0.1"/>'
                     '<body name="left_shoulder" pos="0 0.2 0"><joint type="hinge"/><geom size="0.05"/></body>'
                     "</body></worldbody></mujoco>")
    missing_mesh = URDF_BODY.format(links='<link name="left_foot"><visual><geometry><mesh filename="nope.stl"/>'
                                          "</geometry></visual></link>"
                                          '<joint name="j" type="revolute"><parent link="pelvis"/><child link="left_foot"/>'
                                          '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    return {
        "model_empty.xml": ("", None),
        "model_binary_garbage.xml": (bytes(random.Random(4).randrange(256) for _ in range(1024)), None),
        "model_not_xml.urdf": ("this is not xml at all {", None),
        "model_truncated.xml": (arm_only_mjcf[: len(arm_only_mjcf) // 2], None),
        "model_no_bodies.xml": ("<mujoco><worldbody/></mujoco>", "bodies"),
        "model_one_body.xml": (one_body_mjcf, "foot"),
        "model_no_legs.xml": (arm_only_mjcf, "foot"),
        "model_missing_mesh.urdf": (missing_mesh, None),
        "model_bvh_renamed.xml": (small_bvh_text(3), None),
        "model_urdf_as_xml.xml": (URDF_BODY.format(links=""), None),
    }


def _checkpoint_cases() -> dict[str, tuple]:
    """Broken copies of the shipped checkpoint (inputs of retarget / prompts / adapt --checkpoint)."""
    import json as _json

    from adamorph.model.checkpoint import default_checkpoint_path

    good = default_checkpoint_path().read_bytes()
    header_len = int.from_bytes(good[:8], "little")
    header = _json.loads(good[8:8 + header_len])
    meta = _json.loads(header["__metadata__"]["adamorph"])

    def with_meta(changed: dict) -> bytes:
        new_header = dict(header, __metadata__={"adamorph": _json.dumps(changed)})
        text = _json.dumps(new_header).encode()
        text += b" " * (-len(text) % 8)
        return len(text).to_bytes(8, "little") + text + good[8 + header_len:]

    renamed = _json.loads(_json.dumps(meta))
    renamed["robots"]["unitree_g1"]["joint_names"][0] = "renamed_joint"  # the robot the commands ask for
    other_format = dict(meta, format_version=99)
    return {
        "ckpt_empty.safetensors": (b"", "not an adamorph checkpoint"),
        "ckpt_truncated.safetensors": (good[: len(good) // 3], "truncated or damaged"),
        "ckpt_header_only.safetensors": (good[: 8 + header_len], "truncated or damaged"),
        "ckpt_garbage.safetensors": (bytes(random.Random(7).randrange(256) for _ in range(4096)), "not an adamorph"),
        "ckpt_bvh_renamed.safetensors": (small_bvh_text(3).encode(), "not an adamorph"),
        # prompts reads only the prompt banks: a joint renamed since training does not concern it
        "ckpt_other_registry.safetensors": (with_meta(renamed), "another robot registry", ("prompts",)),
        "ckpt_future_version.safetensors": (with_meta(other_format), "format version"),
    }


# view/render name the missing robot file (robots/no_such_robot.toml), not the h5 that asks for it
NAMES_OTHER_FILE = {"h5_unknown_robot"}


def make_corpus(directory: str | Path) -> list[Case]:
    """Write every bad file into ``directory`` (created) and return the cases."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    cases: list[Case] = []
    groups = [("bvh", ".bvh", _bvh_cases()), ("npz", ".npz", _npz_cases()),
              ("mcap", ".mcap", _mcap_cases(directory)), ("h5", ".h5", _h5_cases(directory)),
              ("model", "", _model_cases()), ("ckpt", "", _checkpoint_cases())]
    for kind, suffix, group in groups:
        for name, (content, expect, *may_succeed) in group.items():
            file_name = name + suffix
            data = content.encode() if isinstance(content, str) else content
            (directory / file_name).write_bytes(data)
            cases.append(Case(name=name.split(".")[0], file=file_name, kind=kind, expect=expect,
                              may_succeed=tuple(may_succeed[0]) if may_succeed else (),
                              names_file=name not in NAMES_OTHER_FILE))
    return cases


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: make_corpus.py OUT_DIR", file=sys.stderr)
        return 2
    out = Path(argv[0])
    cases = make_corpus(out)
    (out / "manifest.json").write_text(json.dumps([asdict(c) for c in cases], indent=1))
    total = sum(p.stat().st_size for p in out.iterdir())
    counts = {k: sum(c.kind == k for c in cases) for k in ("bvh", "npz", "mcap", "h5", "model", "ckpt")}
    print(f"wrote {len(cases)} cases ({counts}) to {out}, {total / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main(sys.argv[1:]))
