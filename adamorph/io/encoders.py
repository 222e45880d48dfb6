"""Per-frame message tables for the project's MCAP topics (see ``wire`` for why hand-written
and the measured ratio).

Each function returns a ``FrameTable`` with one row per frame that decodes, with the official
protobuf classes, to exactly that frame's message. Rows are fixed-layout within a batch
(padded varints, explicit zeros), so they may be a few bytes longer than ``SerializeToString``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from adamorph.io.wire import (
    WIRE_FIXED64, WIRE_LEN, FrameTable, _fixed_varints, _is_row_broadcast, _per_row, encode_varint, tag,
    timestamp_rows, timestamp_table,
)  # fmt: skip


def _frame_numbers(frames: np.ndarray) -> np.ndarray:
    frames = np.asarray(frames, dtype=np.int64)
    if frames.size and (frames.min() < 0 or frames.max() >= 2**32):
        raise ValueError("frame numbers must fit in uint32")
    return frames


def _stamped_arrays_table(time_ns: np.ndarray, frames: np.ndarray, *arrays: np.ndarray) -> FrameTable:
    """The layout our per-frame messages share: timestamp = 1, frame = 2, then packed repeated
    doubles numbered 3, 4, ... in the order given."""
    num_rows = len(time_ns)
    frames = _frame_numbers(frames)
    flats = [_per_row(np.asarray(values, dtype="<f8"), num_rows) for values in arrays]
    if num_rows and not any(_is_row_broadcast(flat) for flat in flats):
        # The usual case: the row layout depends only on the varint widths and array sizes, so
        # it is built once (by the general code below) and afterwards only filled.
        stamps = timestamp_rows(time_ns)
        frame_column = _fixed_varints(frames.tobytes())
        template, offsets = _stamped_layout(stamps.shape[1], frame_column.shape[1],
                                            tuple(flat.shape[1] for flat in flats))
        writes = [(offsets[0], stamps, 1), (offsets[1], frame_column, 1)]
        writes += [(offset, flat, 8) for offset, flat in zip(offsets[2:], flats)]
        return FrameTable(num_rows).block(template, writes)
    return _stamped_fields(timestamp_table(time_ns), frames, flats)


def _stamped_fields(stamp: FrameTable, frames: np.ndarray, flats: Sequence[np.ndarray]) -> FrameTable:
    table = FrameTable(stamp.num_rows)
    table.message_field(1, stamp)
    table.fixed_varint_field(2, frames)
    for field_number, values in enumerate(flats, start=3):
        table.packed_doubles(field_number, values)
    return table


@functools.lru_cache(maxsize=64)
def _stamped_layout(stamp_bytes: int, frame_bytes: int, counts: tuple[int, ...]) -> tuple[bytes, list[int]]:
    """Template row and write offsets (timestamp, frame number, each array) of
    ``_stamped_fields`` for these widths, taken from one row built by it."""
    stamp = FrameTable(1).raw(np.zeros((1, stamp_bytes), dtype=np.uint8))
    frame = np.array([(1 << (7 * (frame_bytes - 1))) if frame_bytes > 1 else 0])  # that many varint bytes
    return _stamped_fields(stamp, frame, [np.zeros((1, count)) for count in counts]).layout()


def human_pose_table(time_ns: np.ndarray, frames: np.ndarray, root_position_m: np.ndarray,
                     root_quat_xyzw: np.ndarray, local_quat_xyzw: np.ndarray,
                     joint_positions_m: np.ndarray) -> FrameTable:
    """adamorph.v1.HumanPose rows; arrays are (T, 3), (T, 4), (T, 21, 4), (T, 22, 3)."""
    return _stamped_arrays_table(time_ns, frames, root_position_m, root_quat_xyzw, local_quat_xyzw,
                                 joint_positions_m)


def canonical_features_table(time_ns: np.ndarray, frames: np.ndarray, linear_velocity_mps: np.ndarray,
                             angular_velocity_radps: np.ndarray, projected_gravity: np.ndarray,
                             joint_rot6d: np.ndarray) -> FrameTable:
    """adamorph.v1.CanonicalFeatures rows; arrays are (T, 3), (T, 3), (T, 3), (T, 21, 6)."""
    return _stamped_arrays_table(time_ns, frames, linear_velocity_mps, angular_velocity_radps,
                                 projected_gravity, joint_rot6d)


VECTOR3_BYTES = 27  # foxglove.Vector3 with x, y, z all written: 3 x (1-byte tag + 8 bytes)
QUATERNION_BYTES = 36  # foxglove.Quaternion x, y, z, w: 4 x 9


def _len_prefix(field_number: int, length: int) -> bytes:
    return tag(field_number, WIRE_LEN) + encode_varint(length)


def _doubles_block(count: int) -> bytes:
    return b"".join(bytes([((f + 1) << 3) | WIRE_FIXED64]) + bytes(8) for f in range(count))


@functools.lru_cache(maxsize=256)
def _frame_names(frames: tuple[tuple[str, str], ...]) -> tuple[bytes, ...]:
    """Encoded parent_frame_id = 2 and child_frame_id = 3 of each transform."""
    return tuple(_len_prefix(2, len(p.encode())) + p.encode() + _len_prefix(3, len(c.encode())) + c.encode()
                 for p, c in frames)


@functools.lru_cache(maxsize=256)
def _transform_template(names: tuple[bytes, ...], stamp_bytes: int) -> tuple[bytes, list[tuple[int, int, int]]]:
    """Bytes of one FrameTransforms row with zeroed stamps/doubles, and each transform's
    (stamp, Vector3, Quaternion) offsets; cached per skeleton and timestamp width."""
    template, slots = bytearray(), []
    for name_bytes in names:
        body = (len(_len_prefix(1, stamp_bytes)) + stamp_bytes + len(name_bytes)
                + len(_len_prefix(4, VECTOR3_BYTES)) + VECTOR3_BYTES + len(_len_prefix(5, QUATERNION_BYTES))
                + QUATERNION_BYTES)
        template += _len_prefix(1, body) + _len_prefix(1, stamp_bytes)
        stamp_at = len(template)
        template += bytes(stamp_bytes) + name_bytes + _len_prefix(4, VECTOR3_BYTES)
        vec_at = len(template)
        template += _doubles_block(3) + _len_prefix(5, QUATERNION_BYTES)
        quat_at = len(template)
        template += _doubles_block(4)
        slots.append((stamp_at, vec_at, quat_at))
    return bytes(template), slots


@functools.lru_cache(maxsize=64)
def _patched_template(names: tuple[bytes, ...], stamp_bytes: int,
                      constants: tuple[tuple[int, bytes], ...]) -> bytes:
    """The template with the constant doubles (offset of their first tag, little-endian bytes)
    filled in: a skeleton's rest offsets are the same in every file of a rig."""
    template = bytearray(_transform_template(names, stamp_bytes)[0])
    for at, raw in constants:
        template[at : at + 9 * (len(raw) // 8)] = b"".join(
            _SLOT_TAGS[k] + raw[8 * k : 8 * k + 8] for k in range(len(raw) // 8))
    return bytes(template)


_SLOT_TAGS = [bytes([((f + 1) << 3) | WIRE_FIXED64]) for f in range(4)]


def transforms_table(time_ns: np.ndarray,
                     transforms: Sequence[tuple[str, str, np.ndarray, np.ndarray]]) -> FrameTable:
    """foxglove.FrameTransforms rows from (parent frame, child frame, translation (T, 3) or (3,),
    rotation_xyzw (T, 4) or (4,)) per transform, all stamped with the row's time; a 1-D value (or
    a stride-0 broadcast view) is the same in every row.

    Fixed-layout fast path (the /tf topics are most of convert's bytes): every transform is
    ``[tag len] [timestamp] [parent] [child] [Vector3: 3 doubles] [Quaternion: 4 doubles]`` with all
    seven doubles always written (explicit zeros are valid proto3 and decode the same), and the
    timestamps are fixed-width too (``wire.timestamp_table``), so the whole message is one
    fixed-width row: a cached template (constant values patched in) plus one strided write per
    varying stamp, translation and rotation. That replaces ~10 field objects per transform
    (measured: 10 ms -> ~1 ms per 170-frame clip with 22 transforms).
    """
    translations, rotations = [], []
    for _, _, translation, rotation_xyzw in transforms:
        translations.append(_constant_row(translation))
        rotations.append(_constant_row(rotation_xyzw))
    return _transforms_block(time_ns, tuple((p, c) for p, c, _, _ in transforms), translations, rotations)


def _constant_row(values: np.ndarray) -> np.ndarray | bytes:
    """A value the same in every row (1-D, or a stride-0 broadcast view) as its little-endian
    bytes; a per-row (T, k) array as it is."""
    values = np.asarray(values)
    if values.ndim == 2 and values.strides[0] == 0:
        values = values[0]
    return np.ascontiguousarray(values, dtype="<f8").tobytes() if values.ndim == 1 else values


def _transforms_block(time_ns: np.ndarray, frames: tuple[tuple[str, str], ...],
                      translations: Sequence[np.ndarray | bytes],
                      rotations: Sequence[np.ndarray | bytes]) -> FrameTable:
    """``transforms_table`` once each value is a (T, k) array or the bytes of a constant row."""
    num_rows = len(time_ns)
    stamps = timestamp_rows(time_ns)
    stamp_bytes = stamps.shape[1]
    names = _frame_names(frames)
    _, slots = _transform_template(names, stamp_bytes)
    constants: list[tuple[int, bytes]] = []
    writes: list[tuple[int, np.ndarray, int]] = []
    for (stamp_at, vec_at, quat_at), translation, rotation in zip(slots, translations, rotations):
        writes.append((stamp_at, stamps, 1))
        if isinstance(translation, bytes):  # the same in every row: part of the template
            constants.append((vec_at, translation))
        else:
            writes.append((vec_at + 1, translation, 9))
        if isinstance(rotation, bytes):
            constants.append((quat_at, rotation))
        else:
            writes.append((quat_at + 1, rotation, 9))
    return FrameTable(num_rows).block(_patched_template(names, stamp_bytes, tuple(constants)), writes)


def frame_transforms_table(time_ns: np.ndarray, root_position_m: np.ndarray, root_quat_xyzw: np.ndarray,
                           local_quat_xyzw: np.ndarray, rest_offsets_m: np.ndarray,
                           joint_names: Sequence[str], parents: Sequence[int],
                           world_frame: str = "world") -> FrameTable:
    """foxglove.FrameTransforms rows of a skeleton: world -> root joint, then parent -> child per joint.

    Joint j's transform places its frame in its parent's frame: translation = rest offset (fixed),
    rotation = local rotation (``local_quat_xyzw[:, j - 1]``); this is exactly forward kinematics.
    """
    offsets = np.ascontiguousarray(rest_offsets_m, dtype="<f8").tobytes()  # constant rows, 24 bytes each
    frames = _skeleton_frames(tuple(joint_names), tuple(parents), world_frame)
    translations = [_constant_row(root_position_m), *(offsets[24 * j : 24 * j + 24] for j in range(1, len(frames)))]
    rotations = [_constant_row(root_quat_xyzw), *(local_quat_xyzw[:, j] for j in range(len(frames) - 1))]
    return _transforms_block(time_ns, frames, translations, rotations)


@functools.lru_cache(maxsize=64)
def _skeleton_frames(joint_names: tuple[str, ...], parents: tuple[int, ...],
                     world_frame: str) -> tuple[tuple[str, str], ...]:
    return ((world_frame, joint_names[0]),
            *((joint_names[parents[j]], joint_names[j]) for j in range(1, len(joint_names))))


def robot_state_table(time_ns: np.ndarray, frames: np.ndarray, root_position_m: np.ndarray,
                      root_quat_xyzw: np.ndarray, dof_pos_rad: np.ndarray,
                      tracking_residual_m: np.ndarray) -> FrameTable:
    """adamorph.v1.RobotState rows; arrays are (T, 3), (T, 4), (T, N), (T,)."""
    table = _stamped_arrays_table(time_ns, frames, root_position_m, root_quat_xyzw, dof_pos_rad)
    return table.double_fields(6, np.asarray(tracking_residual_m, dtype=np.float64).reshape(-1, 1), always=True)
