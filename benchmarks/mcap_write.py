"""The MCAP writer of ``retarget``/``ik`` against the ``mcap`` package + protobuf classes.

    python benchmarks/mcap_write.py [--minutes 2] [--rounds 20] [--repeat 3]

Two cases: a ``retarget`` output, the shipped walk played forwards and backwards until it lasts
``--minutes`` (``benchmarks/retarget.py``'s long clip) and retargeted onto all 12 robots by the
shipped model; and ``convert`` outputs, the six shipped clips (human topics only, no per-file
fsync, as ``convert`` writes them) each written ``--rounds`` times. Every path writes the same file content: the human topics (skeleton, pose, features, /tf) and
per robot its info, state and /tf (FK link frames), same schemas, channels and metadata, read
back here with ``read_retarget_mcap`` and compared with the project's own file.

* ``project``: ``write_streams_mcap``, what ``write_retarget_mcap`` and ``write_human_mcap`` run
  (hand-encoded payloads, ``mcap_writer``'s container).
* ``payloads + mcap.Writer``: the same hand-encoded payloads, one ``Writer.add_message`` each.
* ``protobuf + mcap.Writer``: one protobuf object per message (``SerializeToString``) and
  ``Writer.add_message``: what the straightforward code would be.

Prints each path's time (best of ``--repeat``), frames/s, file size and its ratio to ``project``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adamorph.io import schemas  # noqa: E402
from adamorph.io.atomic import atomic_output  # noqa: E402
from adamorph.io.mcap_human import (  # noqa: E402
    EXPECTED_SCHEMAS, TOPIC_FEATURES, TOPIC_POSE, TOPIC_SKELETON, TOPIC_TF, HumanStream, _skeleton_message,
    frame_log_times_ns, frame_transforms_schema, metadata_records, write_streams_mcap,
)  # fmt: skip
from adamorph.io.mcap_robots import (  # noqa: E402
    ROBOT_SCHEMAS, RobotStream, read_retarget_mcap, robot_link_transforms, robot_topic,
)  # fmt: skip
from adamorph.io.mcap_writer import FrameStream  # noqa: E402
from adamorph.motion.features import compute_features  # noqa: E402

BATCH_FRAMES = 1024  # frames per FK / conversion batch of the library paths
METADATA = {"source_file": "bandai_walk_normal.bvh", "tool": "benchmarks/mcap_write.py"}


def _streams(clip, features, joints, trajectories, robots) -> list:  # noqa: ANN001
    return [HumanStream(clip, features, joints), *(RobotStream(t, robots[t.robot]) for t in trajectories)]


def _open_library_writer(out, streams: list) -> tuple:  # noqa: ANN001
    """An ``mcap.writer.Writer`` with the project's schemas, channels, metadata and one-off
    messages at t = 0; and the channel ids by (0, human topic) and (robot stream index, kind)."""
    from mcap.writer import CompressionType, Writer  # noqa: PLC0415

    writer = Writer(out, compression=CompressionType.ZSTD)
    writer.start(profile="", library="adamorph")
    schema_ids: dict[str, int] = {}

    def channel(topic: str, schema_name: str) -> int:
        if schema_name not in schema_ids:
            data = frame_transforms_schema() if schema_name == "foxglove.FrameTransforms" else \
                schemas.schema_data(schema_name)
            schema_ids[schema_name] = writer.register_schema(schema_name, "protobuf", data)
        return writer.register_channel(topic, "protobuf", schema_ids[schema_name])

    human = streams[0]
    ids = {(0, topic): channel(topic, schema)
           for topic, schema in [*EXPECTED_SCHEMAS.items(), (TOPIC_TF, "foxglove.FrameTransforms")]}
    for k, stream in enumerate(streams[1:], start=1):
        for kind, schema in ROBOT_SCHEMAS.items():
            ids[(k, kind)] = channel(robot_topic(stream.name, kind), schema)
    for name, record in metadata_records(METADATA).items():
        writer.add_metadata(name, record)
    once = [(ids[(0, TOPIC_SKELETON)], _skeleton_message(human.clip).SerializeToString())]
    once += [(ids[(k, "info")], stream._info()) for k, stream in enumerate(streams[1:], start=1)]
    for sequence, (channel_id, data) in enumerate(once):
        writer.add_message(channel_id, 0, data, 0, sequence)
    return writer, ids



def write_payloads_with_library(path: str, durable: bool, log_times: np.ndarray, streams: list[FrameStream]) -> None:
    """The project's per-frame payload tables, each row handed to ``mcap.Writer.add_message``."""
    with atomic_output(path, durable=durable) as out:
        writer, ids = _open_library_writer(out, streams)
        # frame_tables tags its tables with these channel ids (the library numbers them itself).
        streams[0]._channels = {topic: ids[(0, topic)] for topic in [*EXPECTED_SCHEMAS, TOPIC_TF]}
        for k, stream in enumerate(streams[1:], start=1):
            stream._channels = {kind: ids[(k, kind)] for kind in ROBOT_SCHEMAS}
        for start in range(0, len(log_times), BATCH_FRAMES):
            batch = slice(start, min(start + BATCH_FRAMES, len(log_times)))
            times = log_times[batch]
            rows = []
            for stream in streams:
                for channel_id, table in stream.frame_tables(times, batch):
                    blob, offsets = table.to_bytes()
                    rows.append((channel_id, bytes(blob), offsets.tolist()))
            add = writer.add_message
            for i, t in enumerate(times.tolist()):
                for channel_id, blob, offsets in rows:
                    add(channel_id, t, blob[offsets[i]:offsets[i + 1]], t, start + i)
        writer.finish()


def write_protobuf_with_library(path: str, durable: bool, log_times: np.ndarray, streams: list) -> None:
    """One protobuf object per message and frame, serialised, through ``mcap.Writer``."""
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform  # noqa: PLC0415
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms  # noqa: PLC0415
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion  # noqa: PLC0415
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3  # noqa: PLC0415
    from google.protobuf.timestamp_pb2 import Timestamp  # noqa: PLC0415

    pose_cls, feat_cls, state_cls = (schemas.message_class(n) for n in ("HumanPose", "CanonicalFeatures", "RobotState"))
    human, robot_streams = streams[0], streams[1:]
    clip, features = human.clip, human.features
    skeleton = [("world", clip.joint_names[0]), *((clip.joint_names[clip.parents[j]], clip.joint_names[j])
                                                 for j in range(1, len(clip.joint_names)))]
    rest = clip.rest_offsets.tolist()

    def transforms(stamp: Timestamp, names: list, translations: list, rotations: list) -> bytes:
        return FrameTransforms(transforms=[FrameTransform(
            timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
            translation=Vector3(x=v[0], y=v[1], z=v[2]), rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))
            for (parent, child), v, q in zip(names, translations, rotations)]).SerializeToString()

    with atomic_output(path, durable=durable) as out:
        writer, ids = _open_library_writer(out, streams)
        for start in range(0, len(log_times), BATCH_FRAMES):
            batch = slice(start, min(start + BATCH_FRAMES, len(log_times)))
            times = log_times[batch].tolist()
            h = {"p": clip.root_position[batch].tolist(), "q": human.root_quat_xyzw[batch].tolist(),
                 "lq": human.local_quat_xyzw[batch].tolist(), "j": human.joint_positions[batch].reshape(len(times), -1).tolist(),
                 "lin": features.linear_velocity[batch].tolist(), "ang": features.angular_velocity[batch].tolist(),
                 "g": features.projected_gravity[batch].tolist(),
                 "r6": features.joint_rot6d[batch].reshape(len(times), -1).tolist()}
            robots = []
            for stream in robot_streams:
                translation, rotation = robot_link_transforms(stream.robot, stream.root_pos[batch],
                                                              stream.root_quat_wxyz[batch], stream.dof_pos[batch])
                robots.append((stream, stream.root_pos[batch].tolist(), stream.root_quat_xyzw[batch].tolist(),
                               stream.dof_pos[batch].tolist(), stream.residual[batch].tolist(),
                               translation.tolist(), rotation.tolist()))
            for i, t in enumerate(times):
                frame, sequence = start + i, start + i
                seconds, nanos = divmod(t, 1_000_000_000)
                pose = pose_cls(frame=frame, root_position_m=h["p"][i], root_quat_xyzw=h["q"][i],
                                local_quat_xyzw=[x for q in h["lq"][i] for x in q], joint_positions_m=h["j"][i])
                pose.timestamp.seconds, pose.timestamp.nanos = seconds, nanos
                feat = feat_cls(frame=frame, linear_velocity_mps=h["lin"][i], angular_velocity_radps=h["ang"][i],
                                projected_gravity=h["g"][i], joint_rot6d=h["r6"][i])
                feat.timestamp.seconds, feat.timestamp.nanos = seconds, nanos
                stamp = Timestamp(seconds=seconds, nanos=nanos)
                tf = transforms(stamp, skeleton, [h["p"][i], *rest[1:]], [h["q"][i], *h["lq"][i]])
                writer.add_message(ids[(0, TOPIC_POSE)], t, pose.SerializeToString(), t, sequence)
                writer.add_message(ids[(0, TOPIC_FEATURES)], t, feat.SerializeToString(), t, sequence)
                writer.add_message(ids[(0, TOPIC_TF)], t, tf, t, sequence)
                for k, (stream, root_p, root_q, dof, residual, trans, rot) in enumerate(robots, start=1):
                    state = state_cls(frame=frame, root_position_m=root_p[i], root_quat_xyzw=root_q[i],
                                      dof_pos_rad=dof[i], tracking_residual_m=residual[i])
                    state.timestamp.seconds, state.timestamp.nanos = seconds, nanos
                    writer.add_message(ids[(k, "state")], t, state.SerializeToString(), t, sequence)
                    writer.add_message(ids[(k, "tf")], t, transforms(stamp, stream.links, trans[i], rot[i]), t, sequence)
        writer.finish()


def walk_scene(minutes: float) -> tuple:
    """The long walk, its features and joints, and the shipped model's 12 trajectories."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from retarget import long_clip  # noqa: PLC0415 - benchmarks/retarget.py

    from adamorph.retarget import load_model, retarget_clip  # noqa: PLC0415
    from adamorph.robots.registry import get_robot  # noqa: PLC0415

    clip = long_clip(minutes)
    features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
    _, joints = clip.global_joints()
    checkpoint, names = load_model(None, "all")
    result = retarget_clip(clip, checkpoint, names)
    trajectories = [result.trajectories[name] for name in names]
    return clip, features, joints, trajectories, {name: get_robot(name) for name in names}


def best_of(repeat: int, run: Callable[[], None]) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def check_same_content(reference: str, other: str) -> None:
    """``other`` reads back (``read_retarget_mcap``) to exactly what ``reference`` holds."""
    ref, got = read_retarget_mcap(reference), read_retarget_mcap(other)
    np.testing.assert_array_equal(ref[2], got[2])
    np.testing.assert_array_equal(ref[0].root_position, got[0].root_position)
    np.testing.assert_array_equal(ref[1].joint_rot6d, got[1].joint_rot6d)
    assert list(ref[3]) == list(got[3]) and ref[4] == got[4]
    for name, traj in ref[3].items():
        for field in ("root_pos", "root_quat_wxyz", "dof_pos", "keypoint_error_m"):
            np.testing.assert_array_equal(getattr(traj, field), getattr(got[3][name], field), err_msg=field)


def shipped_clips() -> list[tuple]:
    """``convert``'s typical outputs: the shipped clips, human topics only."""
    from adamorph.motion.load import load_motion  # noqa: PLC0415

    scenes = []
    for source in sorted((Path(__file__).resolve().parents[1] / "examples" / "data").glob("*.bvh")):
        clip = load_motion(source)
        features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
        scenes.append((clip, features, clip.global_joints()[1], [], {}))
    return scenes


PATHS: dict[str, Callable[..., None]] = {  # (path, durable, clip, features, joints, trajectories, robots)
    "project": lambda path, durable, *scene: write_streams_mcap(
        path, scene[0], _streams(*scene), METADATA, durable=durable),
    "payloads + mcap.Writer": lambda path, durable, *scene: write_payloads_with_library(
        path, durable, frame_log_times_ns(scene[0].num_frames, scene[0].fps), _streams(*scene)),
    "protobuf + mcap.Writer": lambda path, durable, *scene: write_protobuf_with_library(
        path, durable, frame_log_times_ns(scene[0].num_frames, scene[0].fps), _streams(*scene)),
}


def compare(title: str, scenes: list[tuple], rounds: int, repeat: int, folder: str, durable: bool) -> None:
    """Each path writes every scene ``rounds`` times (best of ``repeat``); prints the table."""
    frames = rounds * sum(scene[0].num_frames for scene in scenes)
    seconds, sizes = {}, {}
    for name, write in PATHS.items():
        files = [os.path.join(folder, f"{name.split()[0]}_{k}.mcap") for k in range(len(scenes))]

        def run(write=write, files=files) -> None:  # noqa: ANN001
            for _ in range(rounds):
                for path, scene in zip(files, scenes):
                    write(path, durable, *scene)

        seconds[name] = best_of(repeat, run)
        sizes[name] = sum(os.path.getsize(f) for f in files) / 1e6
        if name != "project":
            for k in range(len(scenes)):
                check_same_content(os.path.join(folder, f"project_{k}.mcap"), files[k])
    print(f"\n{title}: {frames:,} frames in {rounds * len(scenes)} files")
    print(f"{'path':26}{'seconds':>9}{'frames/s':>10}{'MB/file':>9}{'x project':>11}")
    for name, value in seconds.items():
        print(f"{name:26}{value:9.2f}{frames / value:10,.0f}{sizes[name] / len(scenes):9.2f}"
              f"{value / seconds['project']:11.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=2.0)
    parser.add_argument("--rounds", type=int, default=20, help="writes of each shipped clip (convert case)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    schemas.file_descriptor_set()  # compiled once, outside the timing
    walk = walk_scene(args.minutes)
    links = sum(len(walk[4][t.robot].tree.parent) - 1 for t in walk[3])
    with tempfile.TemporaryDirectory() as tmp:
        compare(f"retarget output ({walk[0].name}, {len(walk[3])} robots, {links} link frames per frame)",
                [walk], 1, args.repeat, tmp, durable=True)
        # convert skips the per-file fsync (one os.sync at the end), so does this case
        compare("convert output (the shipped clips, human topics, no fsync)", shipped_clips(), args.rounds,
                args.repeat, tmp, durable=False)


if __name__ == "__main__":
    main()
