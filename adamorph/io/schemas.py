"""The project's protobuf schemas, compiled from ``schemas/adamorph/v1/*.proto`` at first use.

The .proto files are the single source of truth: there are no generated ``*_pb2.py`` files to
drift out of date. ``grpc_tools.protoc`` (the protoc compiler shipped as a wheel) turns them into a
``FileDescriptorSet`` once per process; message classes are then built from the descriptors by the
standard protobuf runtime (``message_factory``), and the same descriptors become the MCAP schema
records, so writer, reader and the files on disk always agree.
"""

from __future__ import annotations

import functools
import os
import tempfile
from pathlib import Path
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

SCHEMA_VERSION = "adamorph.v1"  # the protobuf package; bump with a new directory for breaking changes
PROTO_PACKAGE = "adamorph.v1"
SCHEMA_ROOT = Path(__file__).resolve().parents[2] / "schemas"
PROTO_FILES: tuple[str, ...] = (
    "adamorph/v1/human_pose.proto",
    "adamorph/v1/canonical_features.proto",
    "adamorph/v1/human_skeleton.proto",
    "adamorph/v1/robot_state.proto",
    "adamorph/v1/robot_info.proto",
)


class SchemaCompileError(RuntimeError):
    """The .proto files cannot be found or compiled."""


@functools.cache
def file_descriptor_set() -> descriptor_pb2.FileDescriptorSet:
    """All project schemas plus their imports (google/protobuf/timestamp.proto), compiled once."""
    try:
        import grpc_tools  # noqa: PLC0415 - heavy import, only needed here
        from grpc_tools import protoc  # noqa: PLC0415
    except ImportError as exc:
        raise SchemaCompileError(f"grpcio-tools is required to compile {SCHEMA_ROOT} ({exc})") from exc
    missing = [name for name in PROTO_FILES if not (SCHEMA_ROOT / name).is_file()]
    if missing:
        raise SchemaCompileError(f"schema files missing under {SCHEMA_ROOT}: {', '.join(missing)}")
    well_known_include = Path(grpc_tools.__file__).parent / "_proto"
    with tempfile.TemporaryDirectory(prefix="adamorph-protoc-") as tmp:
        out = os.path.join(tmp, "descriptors.pb")
        status = protoc.main([
            "protoc", f"--proto_path={SCHEMA_ROOT}", f"--proto_path={well_known_include}",
            "--include_imports", f"--descriptor_set_out={out}", *PROTO_FILES,
        ])  # fmt: skip
        if status != 0:
            raise SchemaCompileError(f"protoc failed (exit {status}) on the schemas in {SCHEMA_ROOT}")
        return descriptor_pb2.FileDescriptorSet.FromString(Path(out).read_bytes())


@functools.cache
def _pool() -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.DescriptorPool()
    for file_proto in file_descriptor_set().file:  # protoc lists dependencies first
        pool.Add(file_proto)
    return pool


def message_class(name: str) -> type[Any]:
    """Protobuf message class for ``name`` ("HumanPose" or "adamorph.v1.HumanPose")."""
    full_name = name if "." in name else f"{PROTO_PACKAGE}.{name}"
    return message_factory.GetMessageClass(_pool().FindMessageTypeByName(full_name))


@functools.cache  # constant per process; every output file carries these records
def schema_data(message_name: str) -> bytes:
    """Serialized FileDescriptorSet for an MCAP schema record: the message's file and its imports."""
    full_name = message_name if "." in message_name else f"{PROTO_PACKAGE}.{message_name}"
    by_name = {f.name: f for f in file_descriptor_set().file}
    target = _pool().FindMessageTypeByName(full_name).file.name
    ordered: list[str] = []

    def visit(file_name: str) -> None:
        if file_name in ordered:
            return
        for dependency in by_name[file_name].dependency:
            visit(dependency)
        ordered.append(file_name)

    visit(target)
    subset = descriptor_pb2.FileDescriptorSet(file=[by_name[f] for f in ordered])
    return subset.SerializeToString()
