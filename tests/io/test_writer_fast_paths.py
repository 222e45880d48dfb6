"""The writer's shortcuts produce the bytes of the general code they stand in for."""

from __future__ import annotations

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.records import ChunkIndex, Footer, Metadata, MetadataIndex, Statistics, SummaryOffset

from adamorph.io import encoders, mcap_human, wire
from adamorph.io.mcap_human import frame_log_times_ns
from adamorph.io.mcap_writer import _pack_summary_record


def test_packed_records_are_the_mcap_package_bytes() -> None:
    records = [
        Statistics(message_count=1000, schema_count=4, channel_count=4, attachment_count=0, metadata_count=1,
                   chunk_count=2, message_start_time=0, message_end_time=2**40,
                   channel_message_counts={0: 1, 1: 300, 3: 2**33}),
        Statistics(message_count=0, schema_count=0, channel_count=0, attachment_count=0, metadata_count=0,
                   chunk_count=0, message_start_time=0, message_end_time=0, channel_message_counts={}),
        ChunkIndex(message_start_time=5, message_end_time=7, chunk_start_offset=123, chunk_length=456,
                   message_index_offsets={0: 9, 2: 10}, message_index_length=77, compression="zstd",
                   compressed_size=11, uncompressed_size=12),
        MetadataIndex(offset=1, length=2, name="adamorph"),
        SummaryOffset(group_opcode=3, group_start=4, group_length=5),
        Footer(summary_start=1, summary_offset_start=2, summary_crc=3),
        Metadata(name="adamorph", metadata={"a": "b", "ünï": "cødé", "": ""}),
    ]
    for record in records:
        builder = RecordBuilder()
        record.write(builder)
        assert _pack_summary_record(record) == builder.end(), record


def _rows(table: wire.FrameTable) -> bytes:
    blob, _ = table.to_bytes()
    return bytes(blob)


def test_cached_stamped_layout_is_the_general_layout(random_clip) -> None:  # noqa: ANN001
    clip, features, joints = random_clip
    for frames in (slice(0, 1), slice(0, 4), slice(0, None), slice(7, 100)):
        times = frame_log_times_ns(clip.num_frames, clip.fps)[frames] + 10**9 * 4000  # wider varints
        numbers = np.arange(clip.num_frames)[frames]
        arrays = [np.asarray(a, dtype=np.float64).reshape(len(numbers), -1)
                  for a in (clip.root_position[frames], features.joint_rot6d[frames], joints[frames])]
        fast = encoders._stamped_arrays_table(times, numbers, *arrays)
        general = encoders._stamped_fields(wire.timestamp_table(times), numbers, arrays)
        assert _rows(fast) == _rows(general)


def test_one_quaternion_conversion_is_two(random_clip) -> None:  # noqa: ANN001
    from adamorph import geometry as geo

    clip, features, joints = random_clip
    stream = mcap_human.HumanStream(clip, features, joints)
    for fast, matrices in ((stream.root_quat_xyzw, clip.root_rotation), (stream.local_quat_xyzw, clip.local_rotations)):
        assert np.array_equal(np.ascontiguousarray(fast).view(np.uint64),
                              geo.matrix_to_quat_xyzw(matrices).view(np.uint64))


def test_held_back_output_is_what_immediate_writes_give(random_clip, tmp_path, monkeypatch) -> None:  # noqa: ANN001
    """The writer keeps its small records back and hands them over together: the same bytes as
    handing each over at once (FLUSH_BYTES = 1), with several chunks and batches."""
    from adamorph.io import mcap_writer

    clip, features, joints = random_clip
    monkeypatch.setattr(mcap_human, "BATCH_FRAMES", 50)  # three batches
    outputs = []
    for flush_bytes in (mcap_writer.FLUSH_BYTES, 1):
        monkeypatch.setattr(mcap_writer, "FLUSH_BYTES", flush_bytes)
        path = tmp_path / f"flush{flush_bytes}.mcap"
        mcap_human.write_human_mcap(path, clip, features, joints, {"k": "v"})
        outputs.append(path.read_bytes())
    assert outputs[0] == outputs[1]
    back, _, _, metadata = mcap_human.read_human_mcap(tmp_path / "flush1.mcap")
    assert np.array_equal(back.root_position, clip.root_position) and metadata["k"] == "v"
