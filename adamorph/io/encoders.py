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


def transforms_table(time_ns: np.ndarray,
                     transforms: Sequence[tuple[str, str, np.ndarray, np.ndarray]]) -> FrameTable:
    """foxglove.FrameTransforms rows from (parent frame, child frame, translation (T, 3),
    rotation_xyzw (T, 4)) per transform, all stamped with the row's time.

    A translation or rotation that is the same in every row may be passed as a broadcast view
    (stride 0): it is then encoded once as a constant block.
    """
    stamp = timestamp_table(time_ns)  # shared by all transforms of a frame
    table = FrameTable(len(time_ns))
    for parent, child, translation, rotation_xyzw in transforms:
        transform = FrameTable(len(time_ns))  # foxglove.FrameTransform
        transform.message_field(1, stamp)
        transform.string_field(2, parent)
        transform.string_field(3, child)
        transform.message_field(4, _vector3_table(np.asarray(translation)))
        transform.message_field(5, _quaternion_table(np.asarray(rotation_xyzw)))
        table.message_field(1, transform)  # FrameTransforms.transforms
    return table


def frame_transforms_table(time_ns: np.ndarray, root_position_m: np.ndarray, root_quat_xyzw: np.ndarray,
                           local_quat_xyzw: np.ndarray, rest_offsets_m: np.ndarray,
                           joint_names: Sequence[str], parents: Sequence[int],
                           world_frame: str = "world") -> FrameTable:
    """foxglove.FrameTransforms rows of a skeleton: world -> root joint, then parent -> child per joint.

    Joint j's transform places its frame in its parent's frame: translation = rest offset (fixed),
    rotation = local rotation (``local_quat_xyzw[:, j - 1]``); this is exactly forward kinematics.
    """
    num_frames = len(time_ns)
    rest_offsets_m = np.asarray(rest_offsets_m, dtype=np.float64)
    transforms = [(world_frame, joint_names[0], root_position_m, root_quat_xyzw)]
    for joint in range(1, len(joint_names)):
        transforms.append((joint_names[parents[joint]], joint_names[joint],
                           np.broadcast_to(rest_offsets_m[joint], (num_frames, 3)),
                           local_quat_xyzw[:, joint - 1]))
    return transforms_table(time_ns, transforms)


def robot_state_table(time_ns: np.ndarray, frames: np.ndarray, root_position_m: np.ndarray,
                      root_quat_xyzw: np.ndarray, dof_pos_rad: np.ndarray,
                      tracking_residual_m: np.ndarray) -> FrameTable:
    """adamorph.v1.RobotState rows; arrays are (T, 3), (T, 4), (T, N), (T,)."""
    table = FrameTable(len(time_ns))
    table.message_field(1, timestamp_table(time_ns))
    table.varint_field(2, _frame_numbers(frames))
    table.packed_doubles(3, root_position_m)
    table.packed_doubles(4, root_quat_xyzw)
    table.packed_doubles(5, dof_pos_rad)
    return table.double_fields(6, np.asarray(tracking_residual_m, dtype=np.float64).reshape(-1, 1))
