"""Vectorised proto3 wire-format encoder: one message per frame, all frames of a batch at once.

Why hand-written: the payloads are most of the work of writing ``convert``'s and ``retarget``'s
files. One protobuf object per message and frame (HumanPose, CanonicalFeatures, RobotState and a
foxglove.FrameTransforms with a transform per joint or link), serialised, takes 4.8x
(``convert``'s files) to 7.4x (a 12-robot ``retarget`` output) the time of these tables when
both go through ``mcap.writer.Writer``, and 16.5x and 13.5x the project's writer (this module,
``encoders`` and ``mcap_writer``; one run of ``benchmarks/mcap_write.py`` on this 2-core VM).
Our messages
have a fixed layout per frame (packed float64 arrays of fixed length, constant strings), so the
bytes of all frames are a table: one row per frame, column blocks per field. Only varints
(timestamps, frame numbers, sub-message lengths) and omitted zero-valued scalars make rows differ
in length; those blocks carry a per-row length and are compacted with one boolean mask at the end.

The output is byte-identical to ``SerializeToString()`` of the official classes (fields in number
order, proto3 default scalars omitted, packed repeated fields, set sub-messages always written),
which the tests check.
"""

from __future__ import annotations

import functools

import numpy as np

WIRE_VARINT = 0
WIRE_FIXED64 = 1
WIRE_LEN = 2


def encode_varint(value: int) -> bytes:
    """Scalar varint (for constant tags and lengths)."""
    value &= (1 << 64) - 1  # negative int64 -> two's complement, as protobuf does
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def tag(field_number: int, wire_type: int) -> bytes:
    return encode_varint((field_number << 3) | wire_type)


def varint_columns(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Varints of a (T,) integer array as a (T, W) uint8 table and (T,) byte lengths."""
    unsigned = np.asarray(values).astype(np.int64).view(np.uint64)
    top = int(unsigned.max()) if unsigned.size else 0
    width = max(1, (top.bit_length() + 6) // 7)
    shifts = np.arange(width, dtype=np.uint64) * np.uint64(7)
    shifted = unsigned[:, None] >> shifts[None, :]
    lengths = np.maximum(1, np.count_nonzero(shifted, axis=1))
    table = (shifted & np.uint64(0x7F)).astype(np.uint8)
    continued = np.arange(width)[None, :] < (lengths[:, None] - 1)
    table |= continued.astype(np.uint8) << 7
    return table, lengths


def _per_row(array: np.ndarray, num_rows: int) -> np.ndarray:
    """(T, ...) -> (T, n) (works for T = 0, unlike reshape(T, -1))."""
    if array.ndim == 2 and array.shape[0] == num_rows:
        return array
    return array.reshape(num_rows, int(np.prod(array.shape[1:], dtype=np.int64)))


def _is_row_broadcast(array: np.ndarray) -> bool:
    """A (T, n) block that is one row repeated (a stride-0 view): encoded once, in the template."""
    return array.ndim == 2 and array.shape[0] > 0 and array.strides[0] == 0


class FrameTable:
    """The bytes of one message per row (frame), built field by field in field-number order.

    Representation: a template row holding every byte the rows share (tags, lengths, constant
    strings and values), plus "writes": column ranges filled from (T, k) numpy arrays, either
    bytes or float64 values (packed, or one per 9-byte tagged slot). ``to_bytes`` then costs one
    template broadcast plus one strided copy per write, whatever the nesting of sub-messages,
    with no intermediate per-field arrays (building and re-copying those made the /tf, pose and
    features tables of a 218-frame clip ~2.8x slower to build: 0.74 -> 0.26 ms, measured).

    Rows of different lengths (varints of different widths, omitted zero scalars) are the
    exception: such a block is written at its widest and carries per-row used lengths; the rows
    are then compacted with one boolean mask at the end.
    """

    def __init__(self, num_rows: int) -> None:
        self.num_rows = num_rows
        self._template = bytearray()
        self._writes: list[tuple[int, np.ndarray, int]] = []  # (offset, (T, k) source, bytes per element)
        self._varying: list[tuple[int, int, np.ndarray]] = []  # (offset, width, (T,) used bytes)

    @property
    def width(self) -> int:
        """Bytes of the widest row (every row, unless some block varies in length)."""
        return len(self._template)

    @property
    def lengths(self) -> np.ndarray:
        """(T,) bytes of each row."""
        lengths = np.full(self.num_rows, len(self._template), dtype=np.int64)
        for _, width, used in self._varying:
            lengths -= width - used
        return lengths

    def layout(self) -> tuple[bytes, list[int]]:
        """The template row and the offset of each write, in the order they were added."""
        return bytes(self._template), [offset for offset, _, _ in self._writes]

    def fixed_length(self) -> int | None:
        """The row length if every row has it, else None."""
        if not self._varying:
            return len(self._template)
        lengths = self.lengths
        if self.num_rows and lengths.min() == lengths.max():
            return int(lengths[0])
        return None

    # -- low level -------------------------------------------------------------------------------
    def _write(self, values: np.ndarray, element_bytes: int, padding: bytes = b"") -> None:
        """Columns filled per row from (T, k) ``values``; each element takes ``element_bytes``,
        starting with the constant ``padding`` (a tag) and ending with the value's own bytes."""
        offset = len(self._template) + len(padding)
        count = values.shape[1]
        self._template += (padding + bytes(element_bytes - len(padding))) * count
        if count and self.num_rows:
            self._writes.append((offset, values, element_bytes))

    def raw(self, table: np.ndarray, lengths: np.ndarray | None = None) -> FrameTable:
        table = _per_row(np.asarray(table, dtype=np.uint8), self.num_rows)
        if lengths is not None and self.num_rows and lengths.min() == lengths.max():
            # Same length in every row of this batch (the usual case): a fixed block, no mask.
            table, lengths = table[:, : int(lengths[0])], None
        if table.shape[1] == 0:
            return self
        if lengths is not None:
            self._varying.append((len(self._template), table.shape[1], np.asarray(lengths, dtype=np.int64)))
        if _is_row_broadcast(table) and lengths is None:
            self._template += table[0].tobytes()
        else:
            self._write(table, 1)
        return self

    def constant(self, data: bytes) -> FrameTable:
        self._template += data
        return self

    def block(self, template: bytes, writes: list[tuple[int, np.ndarray, int]]) -> FrameTable:
        """A fixed-layout block: ``template`` bytes overwritten per row by ``writes``, each
        (offset in the block, (T, k) uint8 or float64 values, bytes per element: 1, 8, or 9 for a
        tagged double whose tag is in the template)."""
        base = len(self._template)
        self._template += template
        if self.num_rows:
            self._writes += [(base + offset, values, size) for offset, values, size in writes]
        return self

    def extend(self, other: FrameTable) -> FrameTable:
        base = len(self._template)
        self._template += other._template
        self._writes += [(base + offset, values, size) for offset, values, size in other._writes]
        self._varying += [(base + offset, width, used) for offset, width, used in other._varying]
        return self

    def _present(self, table: np.ndarray, present: np.ndarray) -> None:
        """A block written only where ``present`` (proto3 omits default scalars)."""
        self.raw(table, np.where(present, table.shape[1], 0))

    # -- fields ------------------------------------------------------------------------------------
    def varint_field(self, field_number: int, values: np.ndarray) -> FrameTable:
        """int32/int64/uint32/uint64 scalar field (omitted where 0)."""
        values = np.asarray(values).astype(np.int64)
        table, lengths = varint_columns(values)
        head = np.frombuffer(tag(field_number, WIRE_VARINT), np.uint8)
        table = np.concatenate([np.broadcast_to(head, (self.num_rows, head.size)), table], axis=1)
        return self.raw(table, np.where(values != 0, head.size + lengths, 0))

    def fixed_varint_field(self, field_number: int, values: np.ndarray) -> FrameTable:
        """A varint scalar written in every row with the batch's widest byte count.

        Smaller values get redundant continuation bytes (e.g. 5 -> 0x85 0x80 0x00), which every
        protobuf parser decodes to the same value, and zero is written rather than omitted. Every
        row of the batch then has the same length, so ``to_bytes`` is a reshape instead of a
        masked compaction (measured: the compaction was ~40% of convert's encode time).
        """
        self.constant(tag(field_number, WIRE_VARINT))
        return self.raw(_fixed_varints(np.asarray(values).astype(np.int64).tobytes()))

    def double_fields(self, first_field_number: int, values: np.ndarray, always: bool = False) -> FrameTable:
        """Consecutive double scalar fields (T, K) numbered from ``first_field_number``.

        proto3 omits a double whose bit pattern is +0.0. When every value is present (or the
        values are the same in every row) the K fields form one block; otherwise one per field.
        """
        values = _per_row(np.asarray(values, dtype="<f8"), self.num_rows)
        num_fields = values.shape[1]
        if first_field_number + num_fields > 16:
            raise ValueError("double_fields supports field numbers below 16 (one-byte tags)")
        heads = [tag(first_field_number + k, WIRE_FIXED64) for k in range(num_fields)]
        if _is_row_broadcast(values):  # one value per field for all rows
            row = values[0]
            return self.constant(b"".join(heads[k] + row[k : k + 1].tobytes()
                                          for k in range(num_fields) if row[k : k + 1].view(np.uint64)[0]))
        present = values.view(np.uint64) != 0
        if always or present.all():  # explicit zeros: valid proto3, and keeps every row the same length
            return self.tagged_doubles(first_field_number, values)
        table = np.empty((self.num_rows, num_fields, 9), dtype=np.uint8)
        table[:, :, 0] = np.frombuffer(b"".join(heads), dtype=np.uint8)
        table[:, :, 1:] = values.view(np.uint8).reshape(self.num_rows, num_fields, 8)
        for k in range(num_fields):
            self._present(table[:, k], present[:, k])
        return self

    def tagged_doubles(self, first_field_number: int, values: np.ndarray) -> FrameTable:
        """Consecutive double fields (T, K) numbered from ``first_field_number``, all written, zeros
        included (valid proto3 that decodes the same; every row has the same length). A row
        broadcast to every frame (a stride-0 view) goes into the template."""
        values = _per_row(np.asarray(values, dtype="<f8"), self.num_rows)
        num_fields = values.shape[1]
        if first_field_number + num_fields > 16:
            raise ValueError("tagged_doubles supports field numbers below 16 (one-byte tags)")
        if _is_row_broadcast(values):
            row = values[0]
            return self.constant(b"".join(tag(first_field_number + k, WIRE_FIXED64) + row[k : k + 1].tobytes()
                                          for k in range(num_fields)))
        if first_field_number == 1:  # the common case (x, y, z[, w]): one write for all fields
            return self._tagged_write(values)
        for k in range(num_fields):
            self._write(values[:, k : k + 1], 9, tag(first_field_number + k, WIRE_FIXED64))
        return self

    def _tagged_write(self, values: np.ndarray) -> FrameTable:
        """Fields 1..K as 9-byte slots (tag, double); tags (K < 16) take one byte each."""
        offset = len(self._template) + 1
        self._template += b"".join(tag(k + 1, WIRE_FIXED64) + bytes(8) for k in range(values.shape[1]))
        if self.num_rows:
            self._writes.append((offset, values, 9))
        return self

    def packed_doubles(self, field_number: int, values: np.ndarray) -> FrameTable:
        """repeated double field, the same count per row (written packed, as proto3 does)."""
        flat = _per_row(np.asarray(values, dtype="<f8"), self.num_rows)
        if flat.shape[1] == 0:
            return self
        self.constant(tag(field_number, WIRE_LEN) + encode_varint(flat.shape[1] * 8))
        if _is_row_broadcast(flat):
            return self.constant(flat[0].tobytes())
        self._write(flat, 8)
        return self

    def string_field(self, field_number: int, text: str) -> FrameTable:
        """string field with the same value in every row."""
        data = text.encode()
        if data:
            self.constant(tag(field_number, WIRE_LEN) + encode_varint(len(data)) + data)
        return self

    def message_field(self, field_number: int, sub: FrameTable) -> FrameTable:
        """Sub-message field (always written: the field is set, even if the sub-message is empty)."""
        length = sub.fixed_length()
        if length is not None:  # same length in every row
            self.constant(tag(field_number, WIRE_LEN) + encode_varint(length))
        else:
            self.constant(tag(field_number, WIRE_LEN))
            table, lengths = varint_columns(sub.lengths)
            self.raw(table, lengths)
        return self.extend(sub)

    # -- output ------------------------------------------------------------------------------------
    def to_bytes(self) -> tuple[memoryview, np.ndarray]:
        """All rows concatenated (a buffer, no copy to ``bytes``), and (T + 1,) row start offsets."""
        offsets = np.zeros(self.num_rows + 1, dtype=np.int64)
        width = len(self._template)
        if not self._varying:
            offsets[1:] = np.arange(1, self.num_rows + 1, dtype=np.int64) * width
        else:
            np.cumsum(self.lengths, out=offsets[1:])
        if width == 0 or self.num_rows == 0:
            return memoryview(b""), offsets
        table = np.empty((self.num_rows, width), dtype=np.uint8)
        table[:] = np.frombuffer(self._template, dtype=np.uint8)
        # Doubles start at any byte: one float64 view with a double starting at every byte of a
        # row, sliced per write (cheaper than a new strided view each: ~60 writes per clip).
        doubles = np.ndarray((self.num_rows, max(width - 7, 0)), dtype="<f8", buffer=table,
                             strides=(width, 1)) if width >= 8 else None
        for offset, values, size in self._writes:
            if size == 1:
                table[:, offset : offset + values.shape[1]] = values
            else:
                doubles[:, offset : offset + size * values.shape[1] : size] = values
        if not self._varying:
            return memoryview(table.reshape(-1)), offsets
        keep = np.ones(table.shape, dtype=bool)  # which bytes of the padded table are real
        for offset, block_width, used in self._varying:
            keep[:, offset : offset + block_width] = np.arange(block_width)[None, :] < used[:, None]
        return memoryview(table[keep]), offsets


@functools.lru_cache(maxsize=16)
def _fixed_varints(values: bytes) -> np.ndarray:
    """(T, width) padded varint bytes of int64 ``values`` (see ``fixed_varint_field``); read-only.

    Kept for a few calls: a clip's frame numbers and timestamps are encoded for several topics
    (pose, features and each /tf batch), ~15 us of numpy calls each time."""
    unsigned = np.frombuffer(values, dtype=np.uint64)
    top = int(unsigned.max()) if unsigned.size else 0
    width = max(1, (top.bit_length() + 6) // 7)
    shifts = np.arange(width, dtype=np.uint64) * np.uint64(7)
    table = ((unsigned[:, None] >> shifts[None, :]) & np.uint64(0x7F)).astype(np.uint8)
    table[:, :-1] |= 0x80
    table.flags.writeable = False
    return table


def timestamp_rows(time_ns: np.ndarray) -> np.ndarray:
    """``timestamp_table``'s rows as a read-only (T, width) uint8 array (width 0 for no rows)."""
    time_ns = np.ascontiguousarray(time_ns, dtype=np.int64)
    return _timestamp_rows(time_ns.tobytes()) if time_ns.size else np.zeros((0, 0), dtype=np.uint8)


@functools.lru_cache(maxsize=16)
def _timestamp_rows(time_ns: bytes) -> np.ndarray:
    table = timestamp_table(np.frombuffer(time_ns, dtype=np.int64))
    blob, _ = table.to_bytes()
    rows = np.frombuffer(bytes(blob), dtype=np.uint8).reshape(table.num_rows, table.width)
    return rows


def timestamp_table(time_ns: np.ndarray) -> FrameTable:
    """google.protobuf.Timestamp {int64 seconds = 1; int32 nanos = 2} per row, fixed width."""
    time_ns = np.asarray(time_ns, dtype=np.int64)
    seconds, nanos = np.divmod(time_ns, 1_000_000_000)
    return FrameTable(time_ns.size).fixed_varint_field(1, seconds).fixed_varint_field(2, nanos)
