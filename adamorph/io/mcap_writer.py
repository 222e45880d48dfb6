"""A chunked MCAP writer that takes whole batches of frames as byte tables.

Why not ``mcap.writer.Writer``: handed the same payloads one ``add_message`` per message (a Python
record object each, ~27 messages per frame with 12 robots) and compressing at zstd level 3 (it
takes no level), it needs 1.8-1.9x this writer's time for a 12-robot ``retarget`` output and
3.4x for ``convert``'s human-only files (``benchmarks/mcap_write.py``, this 2-core VM). Here the
Message records of a batch are rows of the same ``FrameTable`` as the protobuf payloads (a fixed
31-byte record header per message, built with numpy), chunks are cut at row boundaries, and
Message Index records are numpy arrays. Everything else (header, schema/channel/metadata records,
summary, footer) is described with the ``mcap`` package's own record classes, so the file layout
follows the library's; their bytes are the package's too, kept once per process for the records
every file repeats and packed directly for the per-file index ones (~0.35 -> ~0.13 ms of fixed
cost per file, measured).
"""

from __future__ import annotations

import struct
import threading
import zlib
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import BinaryIO, Protocol

import numpy as np
import zstandard
from mcap.opcode import Opcode
from mcap.records import (
    Channel, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema, Statistics,
    SummaryOffset,
)  # fmt: skip
from mcap.data_stream import RecordBuilder
from mcap.writer import MCAP0_MAGIC

from adamorph.io.wire import FrameTable

# Message record: opcode u8, record length u64, channel u16, sequence u32, log time u64,
# publish time u64 (little-endian, unaligned), then the payload.
_MESSAGE_HEADER = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"),
                            ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8")])
_MESSAGE_FIELDS_SIZE = _MESSAGE_HEADER.itemsize - 9  # record length excludes opcode + length


def _message_headers(channel_id: int, log_time_ns: np.ndarray, payload_lengths: np.ndarray,
                     sequence: np.ndarray) -> np.ndarray:
    headers = np.empty(len(log_time_ns), dtype=_MESSAGE_HEADER)
    headers["opcode"] = Opcode.MESSAGE
    headers["length"] = payload_lengths + _MESSAGE_FIELDS_SIZE
    headers["channel"] = channel_id
    headers["sequence"] = sequence
    headers["log_time"] = log_time_ns
    headers["publish_time"] = log_time_ns
    return headers.view(np.uint8).reshape(len(log_time_ns), _MESSAGE_HEADER.itemsize)


def _sequence_and_times(sequence: np.ndarray, log_time_ns: np.ndarray) -> np.ndarray:
    """(T, 20) bytes: the per-row tail of a Message record header (sequence u32, log and publish
    time u64, as in ``_MESSAGE_HEADER``)."""
    num_rows = len(log_time_ns)
    fields = np.empty((num_rows, 20), dtype=np.uint8)
    fields[:, :4] = sequence.astype("<u4").view(np.uint8).reshape(num_rows, 4)
    times = log_time_ns.astype("<u8").view(np.uint8).reshape(num_rows, 8)
    fields[:, 4:12] = times
    fields[:, 12:] = times
    return fields


_RECORD_CACHE: dict[tuple, bytes] = {}
_RECORD_CACHE_SIZE = 256


def _record_bytes(record: object) -> bytes:
    """A record serialised as the mcap package does. Header, DataEnd, Schema and Channel records
    are the same in every file a process writes (the schema records alone are ~3 KB of
    descriptors), so their bytes are kept; the per-file ones are packed directly."""
    key: tuple | None = None
    if isinstance(record, Schema):
        key = (Schema, record.id, record.name, record.encoding, record.data)
    elif isinstance(record, Channel):
        key = (Channel, record.id, record.topic, record.message_encoding, record.schema_id,
               tuple(record.metadata.items()))
    elif isinstance(record, (Header, DataEnd)):
        key = (type(record), *vars(record).values())
    if key is not None:
        cached = _RECORD_CACHE.get(key)
        if cached is not None:
            return cached
    else:
        fast = _pack_summary_record(record)
        if fast is not None:
            return fast
    builder = RecordBuilder()
    record.write(builder)  # type: ignore[attr-defined]
    data = builder.end()
    if key is not None:
        if len(_RECORD_CACHE) >= _RECORD_CACHE_SIZE:
            _RECORD_CACHE.pop(next(iter(_RECORD_CACHE)))
        _RECORD_CACHE[key] = data
    return data


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _pack_summary_record(record: object) -> bytes | None:
    """The per-file index and summary records, packed directly in the layout the mcap package's
    ``write`` methods produce (the same bytes; its field-by-field writer was ~10 us a record)."""
    if isinstance(record, Statistics):
        counts = b"".join(struct.pack("<HQ", k, v) for k, v in record.channel_message_counts.items())
        return _record(Opcode.STATISTICS, struct.pack(
            "<QHIIIIQQI", record.message_count, record.schema_count, record.channel_count,
            record.attachment_count, record.metadata_count, record.chunk_count, record.message_start_time,
            record.message_end_time, len(counts)) + counts)
    if isinstance(record, ChunkIndex):
        offsets = b"".join(struct.pack("<HQ", k, v) for k, v in record.message_index_offsets.items())
        return _record(Opcode.CHUNK_INDEX, struct.pack(
            "<QQQQI", record.message_start_time, record.message_end_time, record.chunk_start_offset,
            record.chunk_length, len(offsets)) + offsets + struct.pack("<Q", record.message_index_length)
            + _string(record.compression) + struct.pack("<QQ", record.compressed_size, record.uncompressed_size))
    if isinstance(record, MetadataIndex):
        return _record(Opcode.METADATA_INDEX, struct.pack("<QQ", record.offset, record.length) + _string(record.name))
    if isinstance(record, SummaryOffset):
        return _record(Opcode.SUMMARY_OFFSET, struct.pack("<BQQ", record.group_opcode, record.group_start,
                                                          record.group_length))
    if isinstance(record, Footer):
        return _record(Opcode.FOOTER, struct.pack("<QQI", record.summary_start, record.summary_offset_start,
                                                  record.summary_crc))
    if isinstance(record, Metadata):
        pairs = b"".join(_string(k) + _string(v) for k, v in record.metadata.items())
        return _record(Opcode.METADATA, _string(record.name) + struct.pack("<I", len(pairs)) + pairs)
    return None


_COMPRESSORS = threading.local()


def _compress(data: memoryview, level: int) -> tuple[bytes, int]:
    """Zstd frame of ``data`` and the crc32 of the uncompressed bytes."""
    key = f"level{level}"
    compressor = getattr(_COMPRESSORS, key, None)
    if compressor is None:  # ZstdCompressor is not thread-safe: one per thread and level
        compressor = zstandard.ZstdCompressor(level=level)
        setattr(_COMPRESSORS, key, compressor)
    return compressor.compress(data), zlib.crc32(data)


# Chunk record up to its compressed records: opcode, record length, start and end time,
# uncompressed size and CRC, compression name (length-prefixed), compressed size.
_CHUNK_HEAD = struct.Struct("<BQQQQII4sQ")
_CHUNK_BODY_FIXED = _CHUNK_HEAD.size - 9  # the record length excludes opcode + length
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")
FLUSH_BYTES = 1 << 20  # output kept back before it is handed to the stream (see ``_emit``)


class FrameBatchMcapWriter:
    """Write an MCAP file whose messages arrive as batches of frames (one message per channel each).

    Usage: ``add_schema``/``add_channel`` first, then any mix of ``add_message`` (single messages,
    e.g. a clip-level record) and ``add_frames``, ``add_metadata``, and finally ``finish``.
    """

    def __init__(self, stream: BinaryIO, *, chunk_size: int = 4 << 20, zstd_level: int = 1,
                 profile: str = "", library: str = "adamorph") -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._zstd_level = zstd_level
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        # Their record bytes, as written: the summary repeats them.
        self._schema_records: list[bytes] = []
        self._channel_records: list[bytes] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._message_counts: dict[int, int] = defaultdict(int)
        self._message_start_time: int | None = None
        self._message_end_time = 0
        self._finished = False
        self._unflushed: list[bytes] = []
        self._unflushed_bytes = 0
        self._offset = stream.tell()  # of the next byte written, kept here rather than asked
        self._emit(MCAP0_MAGIC)
        self._write_record(Header(profile=profile, library=library))

    # -- output ----------------------------------------------------------------------------------
    def _emit(self, data: bytes | memoryview) -> None:
        """Append ``data`` to the file. Held back and handed over in one ``write``: a short clip
        is ~30 records and index pieces, and a stream write plus ``tell`` per piece cost more
        than joining them (only ``write`` is asked of the stream, as before)."""
        self._unflushed.append(data)
        self._offset += len(data)
        self._unflushed_bytes += len(data)
        if self._unflushed_bytes >= FLUSH_BYTES:
            self._flush()

    def _flush(self) -> None:
        if self._unflushed:
            self._stream.write(b"".join(self._unflushed))
            self._unflushed.clear()
            self._unflushed_bytes = 0

    # -- records ---------------------------------------------------------------------------------
    def _write_record(self, record: object) -> tuple[int, bytes]:
        data = _record_bytes(record)
        offset = self._offset
        self._emit(data)
        return offset, data

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._schema_records.append(self._write_record(schema)[1])
        return schema.id

    def schema_id(self, name: str, encoding: str, data: bytes) -> int:
        """The id of schema ``name``, added on first use (several streams may share a schema)."""
        for schema in self._schemas:
            if schema.name == name and schema.encoding == encoding and schema.data == data:
                return schema.id
        return self.add_schema(name, encoding, data)

    def add_channel(self, topic: str, schema_id: int, message_encoding: str = "protobuf",
                    metadata: dict[str, str] | None = None) -> int:
        channel = Channel(id=len(self._channels), topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata or {}))
        self._channels.append(channel)
        self._channel_records.append(self._write_record(channel)[1])
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset, record = self._write_record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    # -- messages --------------------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        """One message, in a chunk of its own (for clip-level messages, not per-frame ones)."""
        row = FrameTable(1).constant(data)
        self.add_frames(np.array([log_time_ns], dtype=np.int64), [(channel_id, row)])

    def add_frames(self, log_time_ns: np.ndarray, messages: Sequence[tuple[int, FrameTable]],
                   first_sequence: int = 0) -> None:
        """Frames ``log_time_ns`` (T,), each with one message per (channel id, T-row payload table).

        Within a frame the messages are stored in the order given; frames must come in time order.
        """
        log_time_ns = np.asarray(log_time_ns, dtype=np.int64)
        num_frames = len(log_time_ns)
        if num_frames == 0:
            return
        if log_time_ns[0] < 0 or (num_frames > 1 and (log_time_ns[1:] < log_time_ns[:-1]).any()):
            raise ValueError("log times must be non-negative and non-decreasing")
        sequence = first_sequence + np.arange(num_frames, dtype=np.int64)
        rows = FrameTable(num_frames)
        record_starts: dict[int, int | np.ndarray] = {}  # channel -> offset of its record in the row
        varying_times: np.ndarray | None = None
        for channel_id, payload in messages:
            length = payload.fixed_length()
            starts_fixed = rows.fixed_length()
            record_starts[channel_id] = starts_fixed if starts_fixed is not None else rows.lengths
            if length is not None:
                # Fixed payload length: opcode, record length and channel are template bytes;
                # only sequence, log and publish time (the same for every channel) vary per row.
                if varying_times is None:
                    varying_times = _sequence_and_times(sequence, log_time_ns)
                rows.constant(struct.pack("<BQH", Opcode.MESSAGE, length + _MESSAGE_FIELDS_SIZE, channel_id))
                rows.raw(varying_times)
            else:
                rows.raw(_message_headers(channel_id, log_time_ns, payload.lengths, sequence))
            rows.extend(payload)
            self._message_counts[channel_id] += num_frames
        blob, row_starts = rows.to_bytes()
        for start, stop in self._chunk_bounds(row_starts):
            begin = int(row_starts[start])
            times = log_time_ns[start:stop]
            row_offsets = row_starts[start:stop] - begin
            index = {}
            for channel, rel in record_starts.items():
                entries = np.empty((stop - start, 2), dtype="<u8")
                entries[:, 0] = times
                entries[:, 1] = row_offsets + (rel if isinstance(rel, int) else rel[start:stop])
                index[channel] = entries
            self._write_chunk(memoryview(blob)[begin : int(row_starts[stop])], int(times[0]), int(times[-1]), index)
        if self._message_start_time is None:
            self._message_start_time = int(log_time_ns[0])
        self._message_end_time = max(self._message_end_time, int(log_time_ns[-1]))

    def _chunk_bounds(self, row_starts: np.ndarray) -> list[tuple[int, int]]:
        num_rows = len(row_starts) - 1
        if int(row_starts[-1]) <= self._chunk_size:  # the usual clip: one chunk
            return [(0, num_rows)]
        targets = np.arange(self._chunk_size, int(row_starts[-1]), self._chunk_size)
        cuts = np.unique(np.clip(np.searchsorted(row_starts, targets), 1, num_rows))
        edges = [0, *[int(c) for c in cuts if 0 < c < num_rows], num_rows]
        return list(zip(edges[:-1], edges[1:]))

    def _write_chunk(self, data: memoryview, start_time: int, end_time: int, index: dict[int, np.ndarray]) -> None:
        """A Chunk record of ``data`` (whole Message records) and its Message Index records;
        ``index``: channel -> (n, 2) little-endian uint64 [log time, offset in the chunk]."""
        compressed, crc = _compress(data, self._zstd_level)
        chunk_start = self._offset
        self._emit(_CHUNK_HEAD.pack(Opcode.CHUNK, _CHUNK_BODY_FIXED + len(compressed), start_time,
                                    end_time, len(data), crc, 4, b"zstd", len(compressed)))
        self._emit(compressed)
        index_start = self._offset
        index_offsets: dict[int, int] = {}
        index_records: list[bytes] = []
        offset = index_start
        for channel_id, entries in index.items():
            payload = entries.tobytes()
            index_offsets[channel_id] = offset
            index_records.append(_MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + len(payload), channel_id,
                                                          len(payload)) + payload)
            offset += len(index_records[-1])
        self._emit(b"".join(index_records))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start_time, message_end_time=end_time,
            chunk_start_offset=chunk_start, chunk_length=index_start - chunk_start,
            message_index_offsets=index_offsets, message_index_length=self._offset - index_start,
            compression="zstd", compressed_size=len(compressed), uncompressed_size=len(data)))

    # -- summary ---------------------------------------------------------------------------------
    def finish(self) -> None:
        """Write the summary section and the footer (does not close)."""
        if self._finished:
            return
        self._finished = True
        self._write_record(DataEnd(data_section_crc=0))  # 0 = not computed (allowed by the spec)
        summary_start = self._offset
        summary: list[bytes] = []
        offsets: list[SummaryOffset] = []
        size = 0

        def group(opcode: Opcode, records: Sequence[bytes]) -> None:
            nonlocal size
            if not records:
                return
            start = size
            summary.extend(records)
            size += sum(map(len, records))
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=size - start))

        group(Opcode.SCHEMA, self._schema_records)
        group(Opcode.CHANNEL, self._channel_records)
        group(Opcode.STATISTICS, [_record_bytes(Statistics(
            message_count=sum(self._message_counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._message_start_time or 0, message_end_time=self._message_end_time,
            channel_message_counts=dict(self._message_counts)))])
        group(Opcode.CHUNK_INDEX, [_record_bytes(index) for index in self._chunk_indexes])
        group(Opcode.METADATA_INDEX, [_record_bytes(index) for index in self._metadata_indexes])
        summary_offset_start = summary_start + size
        summary.extend(_record_bytes(offset) for offset in offsets)
        summary_bytes = b"".join(summary)
        crc = zlib.crc32(summary_bytes)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        self._emit(summary_bytes)
        self._write_record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                  summary_crc=crc))
        self._emit(MCAP0_MAGIC)
        self._flush()

    def abort(self) -> None:
        """Write nothing more (on errors; output still held back is dropped: the file is
        incomplete either way)."""
        self._finished = True
        self._unflushed.clear()


# -- frame streams -------------------------------------------------------------------------------
# Target size of one batch of encoded frames (all streams together): the batch's byte table plus
# its numpy intermediates stay in memory at once.
TARGET_BATCH_BYTES = 32 << 20


class FrameStream(Protocol):
    """A group of topics written frame by frame alongside others (a human clip, a robot motion).

    ``write_frame_streams`` calls ``open`` once (add schemas and channels; return the one-off
    messages as (channel id, payload) pairs, logged at t = 0), then ``frame_tables`` per batch of
    frames: one (channel id, payload table with a row per frame) pair per per-frame topic.
    """

    def open(self, writer: FrameBatchMcapWriter) -> list[tuple[int, bytes]]: ...

    def frame_bytes(self) -> int:
        """Rough encoded size of one frame of this stream's messages (sizes the batches)."""
        ...

    def frame_tables(self, log_time_ns: np.ndarray, frames: slice) -> list[tuple[int, FrameTable]]: ...


def write_frame_streams(out: BinaryIO, log_time_ns: np.ndarray, streams: Sequence[FrameStream],
                        metadata: Mapping[str, Mapping[str, str]], *, max_batch_frames: int = 4096,
                        zstd_level: int = 1) -> None:
    """Write ``streams`` (same frames, times ``log_time_ns``) as one MCAP file to ``out``.

    Layout: header, all schemas and channels, metadata records, one chunk with the one-off messages
    at t = 0, then per batch of frames the messages of every stream interleaved frame by frame
    (within a frame in stream order), then the summary.
    """
    log_time_ns = np.asarray(log_time_ns, dtype=np.int64)
    writer = FrameBatchMcapWriter(out, zstd_level=zstd_level)
    try:
        once = [message for stream in streams for message in stream.open(writer)]
        for name, record in metadata.items():
            writer.add_metadata(name, dict(record))
        if once:
            writer.add_frames(np.zeros(1, dtype=np.int64),
                              [(channel, FrameTable(1).constant(data)) for channel, data in once])
        frame_bytes = max(1, sum(stream.frame_bytes() for stream in streams))
        batch_frames = int(min(max(TARGET_BATCH_BYTES // frame_bytes, 16), max(16, max_batch_frames)))
        for start in range(0, len(log_time_ns), batch_frames):
            batch = slice(start, min(start + batch_frames, len(log_time_ns)))
            tables = [table for stream in streams for table in stream.frame_tables(log_time_ns[batch], batch)]
            writer.add_frames(log_time_ns[batch], tables, first_sequence=start)
        writer.finish()
    except BaseException:
        writer.abort()
        raise
