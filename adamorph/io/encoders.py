"""Per-frame message tables for the project's MCAP topics (see ``wire`` for why hand-written).

Each function returns a ``FrameTable`` with one row per frame whose bytes equal the official
protobuf serialization of that frame's message.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from adamorph.io.wire import FrameTable, timestamp_table


def _frame_numbers(frames: np.ndarray) -> np.ndarray:
    frames = np.asarray(frames, dtype=np.int64)
    if frames.size and (frames.min() < 0 or frames.max() >= 2**32):
        raise ValueError("frame numbers must fit in uint32")
    return frames


def human_pose_table(time_ns: np.ndarray, frames: np.ndarray, root_position_m: np.ndarray,
                     root_quat_xyzw: np.ndarray, local_quat_xyzw: np.ndarray,
                     joint_positions_m: np.ndarray) -> FrameTable:
    """adamorph.v1.HumanPose rows; arrays are (T, 3), (T, 4), (T, 21, 4), (T, 22, 3)."""
    table = FrameTable(len(time_ns))
    table.message_field(1, timestamp_table(time_ns))
    table.varint_field(2, _frame_numbers(frames))
    table.packed_doubles(3, root_position_m)
    table.packed_doubles(4, root_quat_xyzw)
    table.packed_doubles(5, local_quat_xyzw)
    return table.packed_doubles(6, joint_positions_m)


def canonical_features_table(time_ns: np.ndarray, frames: np.ndarray, linear_velocity_mps: np.ndarray,
                             angular_velocity_radps: np.ndarray, projected_gravity: np.ndarray,
                             joint_rot6d: np.ndarray) -> FrameTable:
    """adamorph.v1.CanonicalFeatures rows; arrays are (T, 3), (T, 3), (T, 3), (T, 21, 6)."""
    table = FrameTable(len(time_ns))
    table.message_field(1, timestamp_table(time_ns))
    table.varint_field(2, _frame_numbers(frames))
    table.packed_doubles(3, linear_velocity_mps)
    table.packed_doubles(4, angular_velocity_radps)
    table.packed_doubles(5, projected_gravity)
    return table.packed_doubles(6, joint_rot6d)


def _vector3_table(xyz: np.ndarray) -> FrameTable:
    return FrameTable(xyz.shape[0]).double_fields(1, xyz)  # foxglove.Vector3: x = 1, y = 2, z = 3


def _quaternion_table(quat_xyzw: np.ndarray) -> FrameTable:
    return FrameTable(quat_xyzw.shape[0]).double_fields(1, quat_xyzw)  # foxglove.Quaternion: x, y, z, w


def frame_transforms_table(time_ns: np.ndarray, root_position_m: np.ndarray, root_quat_xyzw: np.ndarray,
                           local_quat_xyzw: np.ndarray, rest_offsets_m: np.ndarray,
                           joint_names: Sequence[str], parents: Sequence[int],
                           world_frame: str = "world") -> FrameTable:
    """foxglove.FrameTransforms rows: world -> root joint, then parent -> child per joint.

    Joint j's transform places its frame in its parent's frame: translation = rest offset (fixed),
    rotation = local rotation (``local_quat_xyzw[:, j - 1]``); this is exactly forward kinematics.
    """
    num_frames = len(time_ns)
    stamp = timestamp_table(time_ns)  # shared by all transforms of a frame
    rest_offsets_m = np.asarray(rest_offsets_m, dtype=np.float64)
    table = FrameTable(num_frames)
    for joint, child in enumerate(joint_names):
        if joint == 0:
            parent, translation, rotation = world_frame, root_position_m, root_quat_xyzw
        else:
            parent = joint_names[parents[joint]]
            translation = np.broadcast_to(rest_offsets_m[joint], (num_frames, 3))
            rotation = local_quat_xyzw[:, joint - 1]
        transform = FrameTable(num_frames)  # foxglove.FrameTransform
        transform.message_field(1, stamp)
        transform.string_field(2, parent)
        transform.string_field(3, child)
        transform.message_field(4, _vector3_table(np.asarray(translation)))
        transform.message_field(5, _quaternion_table(np.asarray(rotation)))
        table.message_field(1, transform)  # FrameTransforms.transforms
    return table
