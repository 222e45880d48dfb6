"""Benchmark ``write_human_mcap`` on a synthetic clip and compare with a naive writer.

The naive writer is what the straightforward code would be: one protobuf object per message and
frame (HumanPose, CanonicalFeatures, foxglove.FrameTransforms), ``SerializeToString`` and the
``mcap`` package's ``Writer.add_message``. It is timed on a prefix of the clip (it is slow) and
reported in frames/s.

    python benchmarks/mcap_write.py [--frames 100000] [--naive-frames 5000]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "io"))

from conftest import make_random_clip  # noqa: E402

from adamorph import geometry as geo  # noqa: E402
from adamorph.io import mcap_human, schemas  # noqa: E402


def naive_write(path: str, clip, features, joint_positions) -> None:  # noqa: ANN001
    """Per-frame protobuf objects through mcap.writer.Writer (the baseline)."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms  # noqa: PLC0415
    from mcap.writer import CompressionType, Writer  # noqa: PLC0415

    pose_cls, feat_cls = schemas.message_class("HumanPose"), schemas.message_class("CanonicalFeatures")
    root_q = geo.matrix_to_quat_xyzw(clip.root_rotation)
    local_q = geo.matrix_to_quat_xyzw(clip.local_rotations)
    times = mcap_human.frame_log_times_ns(clip.num_frames, clip.fps)
    with open(path, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start()
        sid = [writer.register_schema(n, "protobuf", schemas.schema_data(n))
               for n in ("HumanPose", "CanonicalFeatures")]
        sid.append(writer.register_schema("foxglove.FrameTransforms", "protobuf",
                                          mcap_human._frame_transforms_schema()))
        cid = [writer.register_channel(t, "protobuf", s)
               for t, s in zip(("/human/pose", "/human/features", "/tf"), sid)]
        for i in range(clip.num_frames):
            t = int(times[i])
            pose = pose_cls(frame=i, root_position_m=clip.root_position[i], root_quat_xyzw=root_q[i],
                            local_quat_xyzw=local_q[i].ravel(), joint_positions_m=joint_positions[i].ravel())
            pose.timestamp.FromNanoseconds(t)
            feat = feat_cls(frame=i, linear_velocity_mps=features.linear_velocity[i],
                            angular_velocity_radps=features.angular_velocity[i],
                            projected_gravity=features.projected_gravity[i],
                            joint_rot6d=features.joint_rot6d[i].ravel())
            feat.timestamp.FromNanoseconds(t)
            tf = FrameTransforms()
            for j, child in enumerate(clip.joint_names):
                item = tf.transforms.add()
                item.timestamp.FromNanoseconds(t)
                item.child_frame_id = child
                if j == 0:
                    item.parent_frame_id = "world"
                    x, y, z = clip.root_position[i]
                    qx, qy, qz, qw = root_q[i]
                else:
                    item.parent_frame_id = clip.joint_names[clip.parents[j]]
                    x, y, z = clip.rest_offsets[j]
                    qx, qy, qz, qw = local_q[i, j - 1]
                item.translation.x, item.translation.y, item.translation.z = x, y, z
                item.rotation.x, item.rotation.y, item.rotation.z, item.rotation.w = qx, qy, qz, qw
            for channel, message in zip(cid, (pose, feat, tf)):
                writer.add_message(channel, t, message.SerializeToString(), t)
        writer.finish()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--naive-frames", type=int, default=5_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    clip, features, joints = make_random_clip(args.frames, seed=0)
    schemas.file_descriptor_set()  # compile once, outside the timing
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "bench.mcap")
        best = best_cpu = float("inf")
        for _ in range(args.repeat):
            start, start_cpu = time.perf_counter(), time.process_time()
            mcap_human.write_human_mcap(out, clip, features, joints, {"source_file": "synthetic"})
            best = min(best, time.perf_counter() - start)
            best_cpu = min(best_cpu, time.process_time() - start_cpu)
        size_mb = os.path.getsize(out) / 1e6
        start = time.perf_counter()
        geo.matrix_to_quat_xyzw(clip.local_rotations)
        geo.matrix_to_quat_xyzw(clip.root_rotation)
        quat_s = time.perf_counter() - start
        fast_fps = args.frames / best
        print(f"write_human_mcap: {args.frames} frames in {best:.3f} s (best of {args.repeat}) "
              f"= {fast_fps:,.0f} frames/s, {size_mb:.1f} MB; CPU (all threads) "
              f"{best_cpu / args.frames * 1e6:.1f} us/frame")
        print(f"  of which matrix->quaternion (adamorph.geometry): {quat_s:.3f} s; "
              f"without it {args.frames / max(best - quat_s, 1e-9):,.0f} frames/s")

        n = min(args.naive_frames, args.frames)
        naive_clip, naive_features, naive_joints = make_random_clip(n, seed=0)
        start, start_cpu = time.perf_counter(), time.process_time()
        naive_write(os.path.join(tmp, "naive.mcap"), naive_clip, naive_features, naive_joints)
        naive_fps = n / (time.perf_counter() - start)
        naive_cpu = (time.process_time() - start_cpu) / n * 1e6
        print(f"naive protobuf objects + mcap Writer: {n} frames = {naive_fps:,.0f} frames/s; "
              f"CPU {naive_cpu:.1f} us/frame")
        print(f"speed-up: {fast_fps / naive_fps:.1f}x")


if __name__ == "__main__":
    main()
