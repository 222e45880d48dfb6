"""write_human_mcap / read_human_mcap / summarize_mcap, and what other tools make of the files."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from tests.io.conftest import make_random_clip
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory

from adamorph import geometry as geo
from adamorph.io import MCAPFormatError, mcap_human, read_human_mcap, summarize_mcap, write_human_mcap

METADATA = {"source_file": "/data/synthetic.npz", "source_format": "amass-smplx", "source_fps": "120",
            "fps": "30", "body_model": "embedded", "tool_version": "adamorph 0.0.test"}


@pytest.fixture
def written(tmp_path: Path, random_clip):  # noqa: ANN001, ANN201
    path = tmp_path / "clip.mcap"
    write_human_mcap(path, *random_clip, METADATA)
    return path, random_clip


def test_round_trip_is_exact(written) -> None:  # noqa: ANN001
    path, (clip, features, joints) = written
    clip2, features2, joints2, metadata = read_human_mcap(path)
    np.testing.assert_array_equal(joints2, joints)
    for name in ("linear_velocity", "angular_velocity", "projected_gravity", "joint_rot6d"):
        np.testing.assert_array_equal(getattr(features2, name), getattr(features, name))
    np.testing.assert_array_equal(clip2.root_position, clip.root_position)
    np.testing.assert_array_equal(clip2.rest_offsets, clip.rest_offsets)
    np.testing.assert_array_equal(clip2.betas, clip.betas)
    # Rotations are stored as quaternions: the stored quaternions are exact, matrices to round-off.
    np.testing.assert_array_equal(geo.matrix_to_quat_xyzw(clip2.local_rotations),
                                  geo.matrix_to_quat_xyzw(geo.quat_xyzw_to_matrix(
                                      geo.matrix_to_quat_xyzw(clip.local_rotations))))
    np.testing.assert_allclose(clip2.local_rotations, clip.local_rotations, atol=1e-14)
    np.testing.assert_allclose(clip2.root_rotation, clip.root_rotation, atol=1e-14)
    for name in ("name", "fps", "body_model", "gender", "source_file", "source_format", "source_fps",
                 "subject", "missing_joints", "stature_m", "joint_names", "parents"):
        assert getattr(clip2, name) == getattr(clip, name), name
    assert metadata == {**METADATA, "schema_version": "adamorph.v1"}


def test_messages_decode_with_standard_reader(written) -> None:  # noqa: ANN001
    """Any protobuf-aware MCAP reader sees the same frames (log times frame / fps, from 0)."""
    path, (clip, _, _) = written
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        pose_times, tf_count = [], 0
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == "/human/pose":
                assert schema.name == "adamorph.v1.HumanPose"
                assert message.log_time == decoded.timestamp.ToNanoseconds()
                pose_times.append(message.log_time)
            elif channel.topic == "/tf":
                assert schema.name == "foxglove.FrameTransforms"
                tf = FrameTransforms.FromString(message.data)  # the published Foxglove class
                assert [t.child_frame_id for t in tf.transforms] == list(clip.joint_names)
                tf_count += 1
        summary = reader.get_summary()
        assert all(index.compression == "zstd" for index in summary.chunk_indexes)
    np.testing.assert_array_equal(pose_times, mcap_human.frame_log_times_ns(clip.num_frames, clip.fps))
    assert pose_times[0] == 0 and tf_count == clip.num_frames


def test_many_chunks_and_crcs(tmp_path: Path) -> None:
    """A clip spanning several batches and chunks reads back in order, CRCs validated."""
    clip, features, joints = make_random_clip(mcap_human.BATCH_FRAMES + 1500, seed=3)
    path = tmp_path / "long.mcap"
    write_human_mcap(path, clip, features, joints, {})
    with open(path, "rb") as handle:
        reader = make_reader(handle, validate_crcs=True)
        times = [m.log_time for _, c, m in reader.iter_messages(topics=["/human/features"])]
        assert len(reader.get_summary().chunk_indexes) > 2
    assert times == sorted(times) and len(times) == clip.num_frames
    _, features2, _, _ = read_human_mcap(path)
    np.testing.assert_array_equal(features2.joint_rot6d, features.joint_rot6d)


def test_empty_clip_round_trips(tmp_path: Path) -> None:
    clip, features, joints = make_random_clip(0, seed=1)
    write_human_mcap(tmp_path / "empty.mcap", clip, features, joints, {})
    clip2, _, joints2, _ = read_human_mcap(tmp_path / "empty.mcap")
    assert clip2.num_frames == 0 and joints2.shape == (0, 22, 3)


def test_summarize_counts(written) -> None:  # noqa: ANN001
    path, (clip, _, _) = written
    info = summarize_mcap(path)
    counts = {t["topic"]: (t["schema"], t["message_count"]) for t in info["topics"]}
    assert counts == {
        "/human/skeleton": ("adamorph.v1.HumanSkeleton", 1),
        "/human/pose": ("adamorph.v1.HumanPose", clip.num_frames),
        "/human/features": ("adamorph.v1.CanonicalFeatures", clip.num_frames),
        "/tf": ("foxglove.FrameTransforms", clip.num_frames),
    }
    assert info["message_count"] == 3 * clip.num_frames + 1
    assert info["fps"] == clip.fps and info["subject"] == clip.subject
    assert info["duration_s"] == pytest.approx(clip.num_frames / clip.fps)
    assert info["metadata"]["adamorph"]["tool_version"] == METADATA["tool_version"]


def test_summarize_foreign_file_without_summary(tmp_path: Path) -> None:
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle, use_statistics=False, repeat_channels=False, repeat_schemas=False)
        writer.start()
        schema = writer.register_schema("x.Y", "jsonschema", b"{}")
        channel = writer.register_channel("/odom", "json", schema)
        for i in range(11):
            writer.add_message(channel, i * 100_000_000, b"{}", i * 100_000_000)
        writer.finish()
    info = summarize_mcap(path)
    assert info["topics"] == [{"topic": "/odom", "schema": "x.Y", "message_encoding": "json",
                               "message_count": 11}]
    assert info["fps"] == pytest.approx(10.0)
    with pytest.raises(MCAPFormatError, match="missing channel /human/skeleton"):
        read_human_mcap(path)


# -- bad input -----------------------------------------------------------------------------------
@pytest.mark.parametrize("keep", [0, 5, 8, 100, 5000, -40, -1])
def test_truncated_file_is_a_format_error(written, tmp_path: Path, keep: int) -> None:  # noqa: ANN001
    path, _ = written
    data = path.read_bytes()
    broken = tmp_path / "truncated.mcap"
    broken.write_bytes(data[:keep] if keep >= 0 else data[:keep])
    for function in (read_human_mcap, summarize_mcap):
        with pytest.raises(MCAPFormatError, match="truncated.mcap"):
            function(broken)


def test_garbage_and_missing_files(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(os.urandom(4096))
    with pytest.raises(MCAPFormatError, match="not an MCAP file"):
        read_human_mcap(garbage)
    with pytest.raises(MCAPFormatError, match="cannot open"):
        summarize_mcap(tmp_path / "nope.mcap")


def test_corrupt_chunk_is_a_format_error(written, tmp_path: Path) -> None:  # noqa: ANN001
    path, _ = written
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = os.urandom(64)  # inside the compressed chunk
    broken = tmp_path / "corrupt.mcap"
    broken.write_bytes(bytes(data))
    with pytest.raises(MCAPFormatError, match="corrupt.mcap"):
        read_human_mcap(broken)


def test_wrong_schema_is_a_format_error(tmp_path: Path) -> None:
    path = tmp_path / "wrong.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start()
        for topic in ("/human/skeleton", "/human/pose", "/human/features"):
            schema = writer.register_schema("foo.Bar", "protobuf", b"")
            writer.register_channel(topic, "protobuf", schema)
        writer.finish()
    with pytest.raises(MCAPFormatError, match=r"/human/skeleton has protobuf schema 'foo.Bar'"):
        read_human_mcap(path)


def test_shape_mismatch_is_rejected_before_writing(tmp_path: Path, random_clip) -> None:  # noqa: ANN001
    clip, features, joints = random_clip
    with pytest.raises(ValueError, match="joint_positions"):
        write_human_mcap(tmp_path / "x.mcap", clip, features, joints[:, :10], {})
    assert not list(tmp_path.iterdir())
