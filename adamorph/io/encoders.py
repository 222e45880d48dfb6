"""Per-frame message tables for the project's MCAP topics (see ``wire`` for why hand-written).

Each function returns a ``FrameTable`` with one row per frame that decodes, with the official
protobuf classes, to exactly that frame's message. Rows are fixed-layout within a batch
(padded varints, explicit zeros), so they may be a few bytes longer than ``SerializeToString``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from adamorph.io.wire import WIRE_FIXED64, WIRE_LEN, FrameTable, encode_varint, tag, timestamp_table


def _frame_numbers(frames: np.ndarray) -> np.ndarray:
    frames = np.asarray(frames, dtype=np.int64)
    if frames.size and (frames.min() < 0 or frames.max() >= 2**32):
        raise ValueError("frame numbers must fit in uint32")
    return frames


def _stamped_arrays_table(time_ns: np.ndarray, frames: np.ndarray, *arrays: np.ndarray) -> FrameTable:
    """The layout our per-frame messages share: timestamp = 1, frame = 2, then packed repeated
    doubles numbered 3, 4, ... in the order given."""
    table = FrameTable(len(time_ns))
    table.message_field(1, timestamp_table(time_ns))
    table.fixed_varint_field(2, _frame_numbers(frames))
    for field_number, values in enumerate(arrays, start=3):
        table.packed_doubles(field_number, values)
    return table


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
def _transform_template(names: tuple[bytes, ...], stamp_bytes: int) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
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
    return np.frombuffer(bytes(template), dtype=np.uint8), slots


def _fill_doubles(block: np.ndarray, at: int, values: np.ndarray) -> None:
    """Write (T, k) float64 ``values``, or one (k,) row for every frame, into k tagged double slots."""
    values = np.asarray(values, dtype="<f8")
    if values.ndim == 2 and values.strides[0] == 0:  # a broadcast view: one row is enough
        values = values[0]
    count = values.shape[-1]
    slots = block[:, at:at + 9 * count].reshape(len(block), count, 9)
    slots[:, :, 1:] = np.ascontiguousarray(values).view(np.uint8).reshape(-1, count, 8)


def transforms_table(time_ns: np.ndarray,
                     transforms: Sequence[tuple[str, str, np.ndarray, np.ndarray]]) -> FrameTable:
    """foxglove.FrameTransforms rows from (parent frame, child frame, translation (T, 3) or (3,),
    rotation_xyzw (T, 4) or (4,)) per transform, all stamped with the row's time; a 1-D value is
    the same in every row.

    Fixed-layout fast path (the /tf topics are most of convert's bytes): every transform is
    ``[tag len] [timestamp] [parent] [child] [Vector3: 3 doubles] [Quaternion: 4 doubles]`` with all
    seven doubles always written (explicit zeros are valid proto3 and decode the same), and the
    timestamps are fixed-width too (``wire.timestamp_table``), so the whole message is one
    fixed-width row: a cached constant template plus a few column slices. That replaces ~10
    field objects per transform (measured: 10 ms -> ~1 ms per 170-frame clip with 22 transforms).
    """
    num_rows = len(time_ns)
    stamp = timestamp_table(np.asarray(time_ns, dtype=np.int64))
    stamp_blob, _ = stamp.to_bytes()
    stamp_bytes = int(stamp.lengths[0]) if num_rows else 0
    stamps = np.frombuffer(stamp_blob, dtype=np.uint8).reshape(num_rows, stamp_bytes)
    names = tuple(_len_prefix(2, len(p.encode())) + p.encode() + _len_prefix(3, len(c.encode())) + c.encode()
                  for p, c, _, _ in transforms)
    template, slots = _transform_template(names, stamp_bytes)
    block = np.empty((num_rows, template.size), dtype=np.uint8)
    block[:] = template
    for (stamp_at, vec_at, quat_at), (_, _, translation, rotation_xyzw) in zip(slots, transforms):
        block[:, stamp_at:stamp_at + stamp_bytes] = stamps
        _fill_doubles(block, vec_at, translation)
        _fill_doubles(block, quat_at, rotation_xyzw)
    return FrameTable(num_rows).raw(block)


def frame_transforms_table(time_ns: np.ndarray, root_position_m: np.ndarray, root_quat_xyzw: np.ndarray,
                           local_quat_xyzw: np.ndarray, rest_offsets_m: np.ndarray,
                           joint_names: Sequence[str], parents: Sequence[int],
                           world_frame: str = "world") -> FrameTable:
    """foxglove.FrameTransforms rows of a skeleton: world -> root joint, then parent -> child per joint.

    Joint j's transform places its frame in its parent's frame: translation = rest offset (fixed),
    rotation = local rotation (``local_quat_xyzw[:, j - 1]``); this is exactly forward kinematics.
    """
    rest_offsets_m = np.asarray(rest_offsets_m, dtype=np.float64)
    transforms = [(world_frame, joint_names[0], root_position_m, root_quat_xyzw)]
    for joint in range(1, len(joint_names)):
        transforms.append((joint_names[parents[joint]], joint_names[joint], rest_offsets_m[joint],
                           local_quat_xyzw[:, joint - 1]))
    return transforms_table(time_ns, transforms)


def robot_state_table(time_ns: np.ndarray, frames: np.ndarray, root_position_m: np.ndarray,
                      root_quat_xyzw: np.ndarray, dof_pos_rad: np.ndarray,
                      tracking_residual_m: np.ndarray) -> FrameTable:
    """adamorph.v1.RobotState rows; arrays are (T, 3), (T, 4), (T, N), (T,)."""
    table = _stamped_arrays_table(time_ns, frames, root_position_m, root_quat_xyzw, dof_pos_rad)
    return table.double_fields(6, np.asarray(tracking_residual_m, dtype=np.float64).reshape(-1, 1), always=True)
