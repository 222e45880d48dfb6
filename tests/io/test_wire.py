"""The hand-written wire encoder must produce exactly what the official protobuf classes do."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.timestamp_pb2 import Timestamp

from adamorph import geometry as geo
from adamorph.io import encoders, schemas, wire
from adamorph.io.mcap_human import frame_log_times_ns


def _rows(table: wire.FrameTable) -> list[bytes]:
    blob, offsets = table.to_bytes()
    return [bytes(blob[offsets[i] : offsets[i + 1]]) for i in range(table.num_rows)]


@pytest.mark.parametrize("value", [0, 1, 127, 128, 300, 2**31 - 1, 2**32 + 5, 2**63 - 1, -1, -(2**40)])
def test_varints_match_protobuf(value: int) -> None:
    message = Timestamp(seconds=value, nanos=0)
    table = wire.FrameTable(1).varint_field(1, np.array([value]))
    assert _rows(table) == [message.SerializeToString()]


def test_timestamps_decode_exactly_with_a_fixed_width() -> None:
    times = np.concatenate([frame_log_times_ns(400, 30.0), [0, 999_999_999, 10**9, 2**40]])
    rows = _rows(wire.timestamp_table(times))
    assert len({len(row) for row in rows}) == 1  # padded varints: one row length per batch
    for time_ns, row in zip(times, rows):
        assert Timestamp.FromString(row).ToNanoseconds() == int(time_ns)


@pytest.mark.parametrize("value", [0, 1, 127, 128, 300, 2**31 - 1, 2**32 + 5, 2**63 - 1])
def test_padded_varints_decode_to_the_value(value: int) -> None:
    table = wire.FrameTable(2).fixed_varint_field(1, np.array([value, 2**62]))
    for row, expected in zip(_rows(table), [value, 2**62]):
        assert Timestamp.FromString(row).seconds == expected


def _arrays(random_clip):  # noqa: ANN001, ANN202
    clip, features, joints = random_clip
    times = frame_log_times_ns(clip.num_frames, clip.fps)
    return clip, features, joints, times, np.arange(clip.num_frames)


def test_human_pose_bytes_and_values(random_clip) -> None:  # noqa: ANN001
    clip, _, joints, times, frames = _arrays(random_clip)
    root_q = geo.matrix_to_quat_xyzw(clip.root_rotation)
    local_q = geo.matrix_to_quat_xyzw(clip.local_rotations)
    rows = _rows(encoders.human_pose_table(times, frames, clip.root_position, root_q, local_q, joints))
    pose_class = schemas.message_class("HumanPose")
    for i, row in enumerate(rows):
        decoded = pose_class.FromString(row)
        assert decoded.frame == i and decoded.timestamp.ToNanoseconds() == times[i]
        np.testing.assert_array_equal(decoded.root_position_m, clip.root_position[i])
        np.testing.assert_array_equal(decoded.root_quat_xyzw, root_q[i])
        np.testing.assert_array_equal(decoded.local_quat_xyzw, local_q[i].ravel())
        np.testing.assert_array_equal(decoded.joint_positions_m, joints[i].ravel())
        assert len(row) == len(rows[0])  # fixed layout within a batch (padded varints)


def test_features_bytes_and_values(random_clip) -> None:  # noqa: ANN001
    _, features, _, times, frames = _arrays(random_clip)
    rows = _rows(encoders.canonical_features_table(
        times, frames, features.linear_velocity, features.angular_velocity,
        features.projected_gravity, features.joint_rot6d))
    features_class = schemas.message_class("CanonicalFeatures")
    for i, row in enumerate(rows):
        decoded = features_class.FromString(row)
        assert decoded.frame == i and decoded.timestamp.ToNanoseconds() == times[i]
        np.testing.assert_array_equal(decoded.linear_velocity_mps, features.linear_velocity[i])
        np.testing.assert_array_equal(decoded.angular_velocity_radps, features.angular_velocity[i])
        np.testing.assert_array_equal(decoded.projected_gravity, features.projected_gravity[i])
        np.testing.assert_array_equal(decoded.joint_rot6d, features.joint_rot6d[i].ravel())
        assert len(row) == len(rows[0])


def test_frame_transforms_decode_with_foxglove_classes(random_clip) -> None:  # noqa: ANN001
    clip, _, _, times, _ = _arrays(random_clip)
    root_q = geo.matrix_to_quat_xyzw(clip.root_rotation)
    local_q = geo.matrix_to_quat_xyzw(clip.local_rotations)
    root_p = clip.root_position.copy()
    root_p[3] = [0.0, -0.0, 1.0]  # +0.0 is omitted on the wire, -0.0 is not
    rows = _rows(encoders.frame_transforms_table(times, root_p, root_q, local_q, clip.rest_offsets,
                                                 clip.joint_names, clip.parents))
    for i, row in enumerate(rows):
        decoded = FrameTransforms.FromString(row)
        assert len(decoded.transforms) == len(clip.joint_names)
        for j, transform in enumerate(decoded.transforms):
            assert transform.timestamp.ToNanoseconds() == times[i]
            assert transform.child_frame_id == clip.joint_names[j]
            parent = "world" if j == 0 else clip.joint_names[clip.parents[j]]
            assert transform.parent_frame_id == parent
            t, q = transform.translation, transform.rotation
            expected_t = root_p[i] if j == 0 else clip.rest_offsets[j]
            expected_q = root_q[i] if j == 0 else local_q[i, j - 1]
            np.testing.assert_array_equal([t.x, t.y, t.z], expected_t)
            np.testing.assert_array_equal([q.x, q.y, q.z, q.w], expected_q)
        # /tf writes every double explicitly (fixed layout, see encoders.transforms_table): the
        # bytes are valid protobuf that decodes to the same message, never shorter than the official.
        assert FrameTransforms.FromString(decoded.SerializeToString()) == decoded
        assert len(row) >= len(decoded.SerializeToString())
    assert np.signbit(FrameTransforms.FromString(rows[3]).transforms[0].translation.y)


def test_frame_transforms_compose_to_forward_kinematics(random_clip) -> None:  # noqa: ANN001
    """Chaining the /tf transforms reproduces the FK joint positions: the skeleton draws right."""
    clip, _, joints, _, _ = _arrays(random_clip)
    local_q = geo.matrix_to_quat_xyzw(clip.local_rotations)
    rotation = {0: clip.root_rotation}
    position = {0: clip.root_position}
    for j in range(1, len(clip.joint_names)):
        parent = clip.parents[j]
        position[j] = position[parent] + np.einsum("tij,j->ti", rotation[parent], clip.rest_offsets[j])
        rotation[j] = rotation[parent] @ geo.quat_xyzw_to_matrix(local_q[:, j - 1])
        np.testing.assert_allclose(position[j], joints[:, j], atol=1e-12)


def test_empty_batch() -> None:
    table = encoders.human_pose_table(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)),
                                      np.zeros((0, 4)), np.zeros((0, 21, 4)), np.zeros((0, 22, 3)))
    blob, offsets = table.to_bytes()
    assert len(blob) == 0 and offsets.tolist() == [0]
