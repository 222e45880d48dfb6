"""Rerun imports our MCAP files with no plugin: /tf becomes Transform3D frames over time."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from adamorph import geometry as geo
from adamorph.io import write_human_mcap
from adamorph.io.mcap_human import frame_log_times_ns

rr = pytest.importorskip("rerun")
pa = pytest.importorskip("pyarrow")


def test_rerun_reads_tf_as_transform_frames(tmp_path: Path, random_clip) -> None:  # noqa: ANN001
    clip, features, joints = random_clip
    path = tmp_path / "clip.mcap"
    write_human_mcap(path, clip, features, joints, {})
    reader = rr.chunk.McapReader(path, timeline_type="duration_ns")  # the `rerun mcap convert` path
    by_child: dict[str, list[tuple[int, str, list[float], list[float]]]] = defaultdict(list)
    entities = set()
    for chunk in reader.stream().to_chunks():
        entities.add(chunk.entity_path)
        if chunk.entity_path != "/tf" or chunk.is_static:
            continue
        record_batch = chunk.to_record_batch()
        batch = {name: record_batch.column(name).to_pylist() for name in record_batch.schema.names
                 if name.startswith("Transform3D:")}  # time columns need pandas to become Python
        times_ns = record_batch.column("timestamp").cast(pa.int64()).to_pylist()  # the message time
        for time, child, parent, translation, quaternion in zip(
                times_ns, batch["Transform3D:child_frame"], batch["Transform3D:parent_frame"],
                batch["Transform3D:translation"], batch["Transform3D:quaternion"]):
            by_child[child[0]].append((time, parent[0], translation[0], quaternion[0]))
    assert {"/human/pose", "/human/features", "/human/skeleton", "/tf"} <= entities
    assert sorted(by_child) == sorted(clip.joint_names)
    times = frame_log_times_ns(clip.num_frames, clip.fps)
    local_q = geo.matrix_to_quat_xyzw(clip.local_rotations)
    root_q = geo.matrix_to_quat_xyzw(clip.root_rotation)
    for j, child in enumerate(clip.joint_names):
        rows = sorted(by_child[child])
        assert [r[0] for r in rows] == times.tolist()  # one transform per frame, on the frame's time
        assert {r[1] for r in rows} == {"world" if j == 0 else clip.joint_names[clip.parents[j]]}
        translation = np.array([r[2] for r in rows])
        quaternion = np.array([r[3] for r in rows])  # Rerun stores float32, xyzw
        expected_t = clip.root_position if j == 0 else np.broadcast_to(clip.rest_offsets[j], translation.shape)
        expected_q = root_q if j == 0 else local_q[:, j - 1]
        np.testing.assert_allclose(translation, expected_t, atol=1e-6)
        np.testing.assert_allclose(quaternion, expected_q, atol=1e-6)
