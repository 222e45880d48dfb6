"""The project's MCAP files: write, read back and summarise a human motion clip.

Topics (schemas in ``schemas/``, see its README):

* ``/human/skeleton``  adamorph.v1.HumanSkeleton   one message at t = 0
* ``/human/pose``      adamorph.v1.HumanPose        one per frame
* ``/human/features``  adamorph.v1.CanonicalFeatures one per frame
* ``/tf``              foxglove.FrameTransforms     one per frame: world -> pelvis, parent -> joint

Log time of frame i is round(i / fps * 1e9) ns (the clip starts at 0); publish time is the same.
A metadata record named "adamorph" carries the caller's provenance plus ``schema_version``.

The topics are written as a ``HumanStream`` (an ``mcap_writer.FrameStream``), so other writers add
their own frame-aligned topics to the same file: ``mcap_robots`` adds the retargeted robots.
"""

from __future__ import annotations

import contextlib
import functools
import os
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import MCAP0_MAGIC
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set

from adamorph import geometry as geo
from adamorph.errors import InputError
from adamorph.io import encoders, schemas
from adamorph.io.atomic import atomic_output
from adamorph.io.mcap_writer import FrameBatchMcapWriter, FrameStream, write_frame_streams
from adamorph.io.wire import FrameTable
from adamorph.motion.clip import HumanClip
from adamorph.motion.features import CanonicalFeatures

TOPIC_SKELETON = "/human/skeleton"
TOPIC_POSE = "/human/pose"
TOPIC_FEATURES = "/human/features"
TOPIC_TF = "/tf"
WORLD_FRAME = "world"
METADATA_NAME = "adamorph"
SCHEMA_VERSION_KEY = "schema_version"
EXPECTED_SCHEMAS = {
    TOPIC_SKELETON: "adamorph.v1.HumanSkeleton",
    TOPIC_POSE: "adamorph.v1.HumanPose",
    TOPIC_FEATURES: "adamorph.v1.CanonicalFeatures",
}
BATCH_FRAMES = 4096  # frames encoded per numpy batch: big enough to amortise, small for the cache
# Chunk compression level. Float64 payloads compress only to ~55-65% whatever the level; level 3
# (the mcap package's default) costs ~1.5x the CPU of level 1 here for 3% smaller files.
# Negative zstd levels trade file size for speed: measured over every 10th Bandai Namco clip,
# level -7 files are 6.7% larger than level -3 ones (ratio ~0.67 vs ~0.63) for 1.35x the
# compression speed; compression (zstd + CRC) is still the largest single cost of `convert`
# (~15% of its CPU at -7).
ZSTD_LEVEL = -7


class MCAPFormatError(InputError):
    """An MCAP file is unreadable or is not the kind of file expected; the message names both."""


def frame_log_times_ns(num_frames: int, fps: float) -> np.ndarray:
    """Log time of each frame in integer nanoseconds since the start of the clip."""
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    return np.rint(np.arange(num_frames, dtype=np.float64) * (1e9 / fps)).astype(np.int64)


# -- writing -------------------------------------------------------------------------------------
def _check_shapes(clip: HumanClip, features: CanonicalFeatures, joint_positions: np.ndarray) -> None:
    num_frames = clip.num_frames
    num_joints = len(clip.joint_names)
    expected = {
        "clip.root_position": (clip.root_position, (num_frames, 3)),
        "clip.root_rotation": (clip.root_rotation, (num_frames, 3, 3)),
        "clip.local_rotations": (clip.local_rotations, (num_frames, num_joints - 1, 3, 3)),
        "clip.rest_offsets": (clip.rest_offsets, (num_joints, 3)),
        "features.linear_velocity": (features.linear_velocity, (num_frames, 3)),
        "features.angular_velocity": (features.angular_velocity, (num_frames, 3)),
        "features.projected_gravity": (features.projected_gravity, (num_frames, 3)),
        "features.joint_rot6d": (features.joint_rot6d, (num_frames, num_joints - 1, 6)),
        "joint_positions": (joint_positions, (num_frames, num_joints, 3)),
    }
    for name, (array, shape) in expected.items():
        if np.shape(array) != shape:
            raise ValueError(f"{name} has shape {np.shape(array)}, expected {shape}")


def _skeleton_message(clip: HumanClip) -> Any:
    skeleton = schemas.message_class("HumanSkeleton")(
        joint_names=list(clip.joint_names), parents=list(clip.parents),
        rest_offsets_m=np.asarray(clip.rest_offsets, dtype=np.float64).ravel().tolist(),
        betas=np.asarray(clip.betas, dtype=np.float64).ravel().tolist(), gender=clip.gender,
        subject=clip.subject, body_model=clip.body_model, source_fps=float(clip.source_fps),
        fps=float(clip.fps), missing_joints=list(clip.missing_joints), clip_name=clip.name,
        stature_m=float(clip.stature_m), source_file=clip.source_file,
        source_format=clip.source_format)
    skeleton.timestamp.FromNanoseconds(0)
    return skeleton


@functools.cache
def frame_transforms_schema() -> bytes:
    """The foxglove.FrameTransforms schema record data (Foxglove's published descriptor)."""
    return build_file_descriptor_set(FrameTransforms).SerializeToString()


class HumanStream:
    """The human topics of one clip as a ``FrameStream`` (skeleton once; pose, features, /tf per frame)."""

    def __init__(self, clip: HumanClip, features: CanonicalFeatures, joint_positions: np.ndarray) -> None:
        _check_shapes(clip, features, joint_positions)
        self.clip, self.features, self.joint_positions = clip, features, joint_positions
        # One conversion for all joints (SciPy converts each matrix on its own, so the values are
        # those of two calls; its per-call overhead was ~15 us of a short clip's fixed cost).
        rotations = np.concatenate([np.asarray(clip.root_rotation, dtype=np.float64)[:, None],
                                    np.asarray(clip.local_rotations, dtype=np.float64)], axis=1)
        quats = geo.matrix_to_quat_xyzw(rotations)
        self.root_quat_xyzw, self.local_quat_xyzw = quats[:, 0], quats[:, 1:]
        self._channels: dict[str, int] = {}

    def open(self, writer: FrameBatchMcapWriter) -> list[tuple[int, bytes]]:
        ids = {name: writer.schema_id(name, "protobuf", schemas.schema_data(name))
               for name in EXPECTED_SCHEMAS.values()}
        ids["foxglove.FrameTransforms"] = writer.schema_id(
            "foxglove.FrameTransforms", "protobuf", frame_transforms_schema())
        for topic, schema_name in EXPECTED_SCHEMAS.items():
            self._channels[topic] = writer.add_channel(topic, ids[schema_name])
        self._channels[TOPIC_TF] = writer.add_channel(TOPIC_TF, ids["foxglove.FrameTransforms"])
        return [(self._channels[TOPIC_SKELETON], _skeleton_message(self.clip).SerializeToString())]

    def frame_bytes(self) -> int:
        joints = len(self.clip.joint_names)
        return 8 * (3 + 4 + 4 * (joints - 1) + 3 * joints) + 8 * (9 + 6 * (joints - 1)) + 140 * joints

    def frame_tables(self, log_time_ns: np.ndarray, frames: slice) -> list[tuple[int, FrameTable]]:
        clip, features, batch = self.clip, self.features, frames
        numbers = np.arange(batch.start, batch.stop)
        root_q, local_q = self.root_quat_xyzw[batch], self.local_quat_xyzw[batch]
        pose = encoders.human_pose_table(log_time_ns, numbers, clip.root_position[batch], root_q, local_q,
                                         self.joint_positions[batch])
        feats = encoders.canonical_features_table(
            log_time_ns, numbers, features.linear_velocity[batch], features.angular_velocity[batch],
            features.projected_gravity[batch], features.joint_rot6d[batch])
        tf = encoders.frame_transforms_table(log_time_ns, clip.root_position[batch], root_q, local_q,
                                             clip.rest_offsets, clip.joint_names, clip.parents, WORLD_FRAME)
        return [(self._channels[TOPIC_POSE], pose), (self._channels[TOPIC_FEATURES], feats),
                (self._channels[TOPIC_TF], tf)]


def metadata_records(metadata: dict[str, str]) -> dict[str, dict[str, str]]:
    """The file's metadata records: the caller's provenance plus ``schema_version``."""
    record = {str(k): str(v) for k, v in metadata.items()}
    record[SCHEMA_VERSION_KEY] = schemas.SCHEMA_VERSION
    return {METADATA_NAME: record}


def write_streams_mcap(path: str | os.PathLike, clip: HumanClip, streams: list[FrameStream],
                       metadata: dict[str, str], *, zstd_level: int = ZSTD_LEVEL, durable: bool = True) -> None:
    """Write frame-aligned ``streams`` on the clip's frame times, atomically at ``path``."""
    log_times = frame_log_times_ns(clip.num_frames, clip.fps)
    with atomic_output(path, durable=durable) as stream:
        write_frame_streams(stream, log_times, streams, metadata_records(metadata),
                            max_batch_frames=BATCH_FRAMES, zstd_level=zstd_level)


def write_human_mcap(path: str | os.PathLike, clip: HumanClip, features: CanonicalFeatures,
                     joint_positions: np.ndarray, metadata: dict[str, str], *,
                     zstd_level: int = ZSTD_LEVEL, durable: bool = True) -> None:
    """Write ``clip`` (+ its features and FK joint positions (T, 22, 3)) as a Zstd-chunked MCAP.

    The file appears atomically at ``path`` once complete. ``metadata`` (source file, format, fps,
    body model, tool version, ...) is stored as the "adamorph" metadata record.
    """
    write_streams_mcap(path, clip, [HumanStream(clip, features, joint_positions)], metadata,
                       zstd_level=zstd_level, durable=durable)


# -- reading -------------------------------------------------------------------------------------
_TAIL_SIZE = 8 + 9 + 20  # footer record (opcode, length, 20-byte body) + closing magic


@contextlib.contextmanager
def open_mcap(path: str | os.PathLike) -> Iterator[tuple[Any, BinaryIO]]:
    """A seekable mcap reader and its file, after checking the magic bytes at both file ends."""
    try:
        handle = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise MCAPFormatError(f"{path}: cannot open ({exc.strerror or exc})") from exc
    with handle:
        size = os.fstat(handle.fileno()).st_size
        head = handle.read(len(MCAP0_MAGIC))
        if head != MCAP0_MAGIC:
            raise MCAPFormatError(f"{path}: not an MCAP file (bad magic bytes)")
        handle.seek(max(0, size - len(MCAP0_MAGIC)))
        if size < len(MCAP0_MAGIC) + _TAIL_SIZE or handle.read() != MCAP0_MAGIC:
            raise MCAPFormatError(f"{path}: truncated MCAP file (no footer; was the write interrupted?)")
        handle.seek(0)
        yield make_reader(handle, validate_crcs=True, decoder_factories=[DecoderFactory()]), handle


@contextlib.contextmanager
def library_errors(path: str | os.PathLike, doing: str) -> Iterator[None]:
    """Turn any failure of the mcap/protobuf/zstd libraries on bad input into MCAPFormatError."""
    try:
        yield
    except MCAPFormatError:
        raise
    except (Exception, struct.error) as exc:  # the libraries raise many unrelated types
        raise MCAPFormatError(f"{path}: corrupt MCAP file while {doing} ({type(exc).__name__}: {exc})") from exc


def channels_by_topic(summary: Any) -> dict[str, tuple[Any, Any]]:
    return {channel.topic: (channel, summary.schemas.get(channel.schema_id))
            for channel in summary.channels.values()}


def require_human_channels(path: str | os.PathLike, summary: Any) -> None:
    if summary is None:
        raise MCAPFormatError(f"{path}: MCAP file has no summary section (not written by adamorph)")
    channels = channels_by_topic(summary)
    for topic, schema_name in EXPECTED_SCHEMAS.items():
        if topic not in channels:
            found = ", ".join(sorted(channels)) or "none"
            raise MCAPFormatError(f"{path}: missing channel {topic} (topics in file: {found})")
        channel, schema = channels[topic]
        if schema is None or schema.name != schema_name or schema.encoding != "protobuf":
            got = "no schema" if schema is None else f"{schema.encoding} schema {schema.name!r}"
            raise MCAPFormatError(f"{path}: channel {topic} has {got}, expected protobuf {schema_name!r}")


def stack_rows(rows: list[Any], num_rows: int, count: int, path: str | os.PathLike, field: str) -> np.ndarray:
    """(num_rows, count) float64 array of a repeated field read from ``num_rows`` messages."""
    if num_rows == 0:
        return np.zeros((0, count))
    try:
        array = np.asarray(rows, dtype=np.float64)
    except ValueError:  # ragged
        raise MCAPFormatError(f"{path}: field {field} differs in length between frames") from None
    if array.ndim != 2 or array.shape[1] != count:
        raise MCAPFormatError(f"{path}: field {field} has {array.shape[1:]} values per frame, expected {count}")
    return array


def read_metadata(reader: Any) -> dict[str, str]:
    """The "adamorph" metadata record (empty if the file has none)."""
    metadata: dict[str, str] = {}
    for record in reader.iter_metadata():
        if record.name == METADATA_NAME:
            metadata.update(record.metadata)
    return metadata


class HumanCollector:
    """Gathers the decoded human messages of a file and rebuilds the clip from them."""

    topics = tuple(EXPECTED_SCHEMAS)

    def __init__(self) -> None:
        self.skeleton: Any = None
        self.pose: dict[str, list[Any]] = {k: [] for k in ("frame", "root_p", "root_q", "local_q", "joints")}
        self.feats: dict[str, list[Any]] = {k: [] for k in ("frame", "lin", "ang", "grav", "rot6d")}

    def add(self, topic: str, message: Any) -> None:
        pose, feats = self.pose, self.feats
        if topic == TOPIC_POSE:
            pose["frame"].append(message.frame)
            pose["root_p"].append(message.root_position_m)
            pose["root_q"].append(message.root_quat_xyzw)
            pose["local_q"].append(message.local_quat_xyzw)
            pose["joints"].append(message.joint_positions_m)
        elif topic == TOPIC_FEATURES:
            feats["frame"].append(message.frame)
            feats["lin"].append(message.linear_velocity_mps)
            feats["ang"].append(message.angular_velocity_radps)
            feats["grav"].append(message.projected_gravity)
            feats["rot6d"].append(message.joint_rot6d)
        elif topic == TOPIC_SKELETON and self.skeleton is None:
            self.skeleton = message

    def result(self, path: str | os.PathLike) -> tuple[HumanClip, CanonicalFeatures, np.ndarray]:
        skeleton, pose, feats = self.skeleton, self.pose, self.feats
        if skeleton is None:
            raise MCAPFormatError(f"{path}: channel {TOPIC_SKELETON} has no message")
        num_frames = len(pose["frame"])
        num_joints = len(skeleton.joint_names)
        expected_frames = list(range(num_frames))
        if pose["frame"] != expected_frames or feats["frame"] != expected_frames:
            raise MCAPFormatError(f"{path}: {TOPIC_POSE} and {TOPIC_FEATURES} must hold frames 0..T-1 once each "
                                  f"({num_frames} pose, {len(feats['frame'])} feature messages)")
        if len(skeleton.parents) != num_joints or len(skeleton.rest_offsets_m) != 3 * num_joints:
            raise MCAPFormatError(f"{path}: {TOPIC_SKELETON} joint arrays disagree in length")
        num_local = num_joints - 1
        root_position = stack_rows(pose["root_p"], num_frames, 3, path, "root_position_m")
        root_quat = stack_rows(pose["root_q"], num_frames, 4, path, "root_quat_xyzw")
        local_quat = stack_rows(pose["local_q"], num_frames, 4 * num_local, path,
                                "local_quat_xyzw").reshape(num_frames, num_local, 4)
        joints = stack_rows(pose["joints"], num_frames, 3 * num_joints, path,
                            "joint_positions_m").reshape(num_frames, num_joints, 3)

        def feature(key: str, width: int, field: str) -> np.ndarray:
            return stack_rows(feats[key], num_frames, width, path, field)

        features = CanonicalFeatures(
            linear_velocity=feature("lin", 3, "linear_velocity_mps"),
            angular_velocity=feature("ang", 3, "angular_velocity_radps"),
            projected_gravity=feature("grav", 3, "projected_gravity"),
            joint_rot6d=feature("rot6d", 6 * num_local, "joint_rot6d").reshape(num_frames, num_local, 6),
        )
        clip = HumanClip(
            name=skeleton.clip_name, fps=skeleton.fps, root_position=root_position,
            root_rotation=geo.quat_xyzw_to_matrix(root_quat), local_rotations=geo.quat_xyzw_to_matrix(local_quat),
            betas=np.asarray(skeleton.betas, dtype=np.float64),
            rest_offsets=np.asarray(skeleton.rest_offsets_m, dtype=np.float64).reshape(num_joints, 3),
            body_model=skeleton.body_model, gender=skeleton.gender, source_file=skeleton.source_file,
            source_format=skeleton.source_format, source_fps=skeleton.source_fps, subject=skeleton.subject,
            missing_joints=list(skeleton.missing_joints), stature_m=skeleton.stature_m,
            joint_names=tuple(skeleton.joint_names), parents=tuple(skeleton.parents),
        )
        return clip, features, joints


def read_human_mcap(path: str | os.PathLike) -> tuple[HumanClip, CanonicalFeatures, np.ndarray, dict[str, str]]:
    """Read back what ``write_human_mcap`` wrote: (clip, features, joint positions (T, 22, 3), metadata).

    Stored values (positions, quaternions, features, rest offsets, betas) come back bit-exact;
    rotation matrices are rebuilt from the stored unit quaternions (round-off ~1e-16).
    """
    human = HumanCollector()
    with open_mcap(path) as (reader, _), library_errors(path, "reading"):
        require_human_channels(path, reader.get_summary())
        metadata = read_metadata(reader)
        for _, channel, _, message in reader.iter_decoded_messages(topics=list(human.topics),
                                                                    log_time_order=True):
            human.add(channel.topic, message)
    return (*human.result(path), metadata)


# -- summary -------------------------------------------------------------------------------------
def summarize_mcap(path: str | os.PathLike) -> dict[str, Any]:
    """Topics (schema, message count), time span, fps, subject and metadata of any MCAP file.

    Uses the summary section (statistics, channels, metadata index) when present; otherwise scans
    the messages. fps and subject come from /human/skeleton when the file has one; otherwise fps is
    estimated from the busiest topic's message rate.
    """
    with open_mcap(path) as (reader, handle), library_errors(path, "summarising"):
        summary = reader.get_summary()
        counts: dict[int, int] = {}
        start_ns = end_ns = None
        if summary is not None and summary.statistics is not None:
            counts = dict(summary.statistics.channel_message_counts)
            if summary.statistics.message_count:
                start_ns = summary.statistics.message_start_time
                end_ns = summary.statistics.message_end_time
            channels, schemas_by_id = summary.channels, summary.schemas
        else:  # no statistics: count by a front-to-back scan (needs no summary at all)
            channels, schemas_by_id = {}, {}
            handle.seek(0)
            for schema, channel, message in NonSeekingReader(handle).iter_messages():
                channels[channel.id] = channel
                if schema is not None:
                    schemas_by_id[schema.id] = schema
                counts[channel.id] = counts.get(channel.id, 0) + 1
                start_ns = message.log_time if start_ns is None else min(start_ns, message.log_time)
                end_ns = message.log_time if end_ns is None else max(end_ns, message.log_time)
        topics = []
        for channel in sorted(channels.values(), key=lambda c: c.topic):
            schema = schemas_by_id.get(channel.schema_id)
            topics.append({"topic": channel.topic, "schema": schema.name if schema else "",
                           "message_encoding": channel.message_encoding,
                           "message_count": counts.get(channel.id, 0)})
        metadata: dict[str, dict[str, str]] = {}
        for record in reader.iter_metadata():
            metadata.setdefault(record.name, {}).update(record.metadata)
        fps, subject, clip_name = None, "", ""
        if any(t["topic"] == TOPIC_SKELETON for t in topics):
            for _, _, _, skeleton in reader.iter_decoded_messages(topics=[TOPIC_SKELETON]):
                fps, subject, clip_name = skeleton.fps, skeleton.subject, skeleton.clip_name
                break
    span_s = (end_ns - start_ns) / 1e9 if start_ns is not None else 0.0
    busiest = max((t["message_count"] for t in topics), default=0)
    if fps is None and busiest > 1 and span_s > 0:
        fps = (busiest - 1) / span_s
    return {
        "path": str(Path(path)),
        "topics": topics,
        "message_count": sum(t["message_count"] for t in topics),
        "start_time_ns": start_ns,
        "end_time_ns": end_ns,
        # Human clips: frames x frame period (the last frame lasts 1/fps too); else the log-time span.
        "duration_s": busiest / fps if fps and busiest else span_s,
        "fps": fps,
        "subject": subject,
        "clip_name": clip_name,
        "chunk_count": len(summary.chunk_indexes) if summary is not None else None,
        # Robots with a /robots/<name>/state channel (retargeting output, see mcap_robots).
        "robots": [t["topic"].split("/")[2] for t in topics
                   if t["topic"].startswith("/robots/") and t["topic"].count("/") == 3
                   and t["topic"].endswith("/state")],
        "metadata": metadata,
    }
