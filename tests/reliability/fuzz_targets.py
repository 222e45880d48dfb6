"""Fuzz targets and mutation strategies shared by test_fuzz.py (short) and scripts/fuzz_long.py (long).

A target takes the bytes of a file, runs the real reader on it and must either succeed (and then
return finite values) or raise an ``InputError`` subclass. Anything else is a bug.
"""

from __future__ import annotations

import functools
import io
import tempfile
import warnings
from pathlib import Path

import numpy as np
from hypothesis import strategies as st
from reliability_helpers import DATA, make_corpus

from adamorph.errors import InputError

SPECIAL_TOKENS = ["nan", "NaN", "inf", "-inf", "1e999", "-1e308", "1e300", "0", "-0", "1e-320", "999999999999",
                  "-1", "", "{", "}", "x", "ROOT", "JOINT", "End", "Site", "OFFSET", "CHANNELS", "MOTION",
                  "Frames:", "Frame", "Time:", "HIERARCHY", "\x00", "\u00e9", "6", "7", "Xrotation", "Xposition"]


@functools.cache
def scratch_dir() -> Path:
    return Path(tempfile.mkdtemp(prefix="adamorph-fuzz-"))


# -- seeds -----------------------------------------------------------------------------------------
@functools.cache
def bvh_seeds() -> tuple[bytes, ...]:
    """Real clips, trimmed so a fuzz example stays fast (the header is what the parser cares about)."""
    seeds = []
    for path in sorted(DATA.glob("*.bvh")):
        head, frames, _ = make_corpus.bvh_parts(path.read_text())
        seeds.append(make_corpus.build_bvh(head, frames[:8]).encode())
    return tuple(seeds)


@functools.cache
def npz_seed_arrays() -> tuple[dict[str, np.ndarray], ...]:
    return tuple(make_corpus.good_npz_arrays(layout) for layout in ("smplh", "smplx", "smpl"))


@functools.cache
def mcap_seeds() -> tuple[bytes, ...]:
    """The MCAP convert writes (Zstd chunks), and the same records uncompressed: byte damage of the
    second reaches the record parser, the protobuf decoder and our field checks, not just zstd."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    good = make_corpus.good_mcap_bytes(scratch_dir())
    plain = io.BytesIO()
    writer = Writer(plain, compression=CompressionType.NONE)
    writer.start("adamorph", "fuzz-seed")
    schema_ids, channel_ids = {}, {}
    reader = make_reader(io.BytesIO(good))
    for record in reader.iter_metadata():
        writer.add_metadata(record.name, record.metadata)
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        if schema.id not in schema_ids:
            schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
        if channel.id not in channel_ids:
            channel_ids[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                              schema_ids[schema.id])
        writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time)
    writer.finish()
    return good, plain.getvalue()


# -- byte-level mutations --------------------------------------------------------------------------
@st.composite
def mutated_bytes(draw, seeds: tuple[bytes, ...], max_mutations: int = 4) -> bytes:
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, max_mutations))):
        if not data:
            break
        op = draw(st.sampled_from(["flip", "set", "delete", "insert", "duplicate", "truncate", "zero"]))
        at = draw(st.integers(0, len(data) - 1))
        span = draw(st.integers(1, min(64, len(data) - at)))
        if op == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "set":
            data[at] = draw(st.integers(0, 255))
        elif op == "delete":
            del data[at:at + span]
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif op == "duplicate":
            data[at:at] = data[at:at + span]
        elif op == "truncate":
            del data[at:]
        else:
            data[at:at + span] = bytes(span)
    return bytes(data)


@st.composite
def mutated_bvh_text(draw) -> bytes:
    """Token-level edits of a real BVH: the parser meets well-formed-looking but wrong files."""
    text = draw(st.sampled_from(bvh_seeds())).decode()
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["token", "delete_line", "duplicate_line", "swap_lines"]))
        at = draw(st.integers(0, len(lines) - 1))
        if op == "token":
            tokens = lines[at].split()
            if tokens:
                tokens[draw(st.integers(0, len(tokens) - 1))] = draw(st.sampled_from(SPECIAL_TOKENS))
                lines[at] = " ".join(tokens)
        elif op == "delete_line":
            del lines[at]
        elif op == "duplicate_line":
            lines.insert(at, lines[at])
        else:
            other = draw(st.integers(0, len(lines) - 1))
            lines[at], lines[other] = lines[other], lines[at]
        if not lines:
            lines = [""]
    return "\n".join(lines).encode()


# -- npz: array-level mutations --------------------------------------------------------------------
def _random_array(draw) -> np.ndarray:
    shape = tuple(draw(st.lists(st.integers(0, 8), max_size=3)))
    kind = draw(st.sampled_from(["f8", "f4", "i4", "u1", "b1", "c16", "U3", "S3", "f2"]))
    size = int(np.prod(shape)) if shape else 1
    values = np.asarray(draw(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32),
                                      min_size=size, max_size=size)), dtype=np.float64)
    with np.errstate(all="ignore"):
        return values.reshape(shape).astype(kind)


@st.composite
def mutated_npz(draw) -> bytes:
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")  # casts of NaN/complex/huge values: intended
        return _mutated_npz(draw)


def _mutated_npz(draw) -> bytes:
    arrays = {k: v.copy() for k, v in draw(st.sampled_from(npz_seed_arrays())).items()}
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from(sorted(arrays) + ["fps", "poses", "trans", "root_orient"]))
        op = draw(st.sampled_from(["drop", "random", "nan", "scale", "slice", "reshape", "dtype"]))
        value = arrays.get(key)
        if op == "drop" or value is None:
            arrays.pop(key, None)
            if op != "drop":
                arrays[key] = _random_array(draw)
        elif op == "random":
            arrays[key] = _random_array(draw)
        elif op == "nan" and value.dtype.kind == "f" and value.size:
            value.flat[draw(st.integers(0, value.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        elif op == "scale" and value.dtype.kind in "fi":
            arrays[key] = value * draw(st.sampled_from([0.0, -1.0, 1e-300, 1e30, 1e300]))
        elif op == "slice" and value.ndim:
            arrays[key] = value[: draw(st.integers(0, value.shape[0]))]
        elif op == "reshape":
            arrays[key] = value.reshape(-1) if value.ndim != 1 else value[:, None]
        elif op == "dtype":
            dtype = draw(st.sampled_from(["f4", "i2", "U8", "b1", "c8"]))
            with np.errstate(all="ignore"):
                try:
                    arrays[key] = value.astype(dtype)
                except ValueError:  # text that is not a number: leave it
                    pass
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


@st.composite
def npz_bytes(draw) -> bytes:
    """Array-level edits, or byte-level damage of a good archive."""
    if draw(st.booleans()):
        return draw(mutated_npz())
    seeds = tuple(make_corpus.npz_bytes(a) for a in npz_seed_arrays())
    return draw(mutated_bytes(seeds))


# -- targets -----------------------------------------------------------------------------------------
def _write(data: bytes, suffix: str) -> Path:
    path = scratch_dir() / f"fuzz{suffix}"
    path.write_bytes(data)
    return path


def _check_clip(clip) -> None:
    for name in ("root_position", "root_rotation", "local_rotations", "rest_offsets"):
        value = getattr(clip, name)
        assert np.isfinite(value).all(), f"loaded clip has non-finite {name}"
    assert clip.num_frames >= 1 and clip.fps > 0


def check_motion(data: bytes, suffix: str) -> str:
    """BVH / npz through ``load_motion`` (parser, joint map, body fit, resampling)."""
    from adamorph.motion.load import load_motion

    try:
        clip = load_motion(_write(data, suffix))
    except InputError:
        return "clean error"
    _check_clip(clip)
    return "loaded"


def check_bvh(data: bytes) -> str:
    return check_motion(data, ".bvh")


def check_npz(data: bytes) -> str:
    return check_motion(data, ".npz")


def check_mcap(data: bytes) -> str:
    """An MCAP through both readers: ``read_human_mcap`` (ik's input) and ``summarize_mcap`` (info)."""
    from adamorph.io.mcap_human import read_human_mcap, summarize_mcap

    path = _write(data, ".mcap")
    outcomes = []
    try:
        summarize_mcap(path)
        outcomes.append("summarised")
    except InputError:
        outcomes.append("clean error")
    try:
        clip = read_human_mcap(path)[0]
        _check_clip(clip) if clip.num_frames else None
        outcomes.append("read")
    except InputError:
        outcomes.append("clean error")
    return "/".join(outcomes)


TARGETS = {
    "bvh": (check_bvh, lambda: st.one_of(mutated_bvh_text(), mutated_bytes(bvh_seeds()))),
    "npz": (check_npz, npz_bytes),
    "mcap": (check_mcap, lambda: mutated_bytes(mcap_seeds(), max_mutations=3)),
}
