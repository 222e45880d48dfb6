"""write_retarget_mcap / read_retarget_mcap: robots next to the human clip, and what viewers see."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from mcap.reader import make_reader
from mcap.writer import Writer

from adamorph import geometry as geo
from adamorph.io import MCAPFormatError, schemas, read_human_mcap, summarize_mcap, write_human_mcap
from adamorph.io.mcap_human import frame_log_times_ns
from adamorph.io.mcap_robots import read_retarget_mcap, robot_topic, write_retarget_mcap
from adamorph.motion.features import compute_features
from adamorph.motion.load import load_motion
from adamorph.robots.registry import get_robot
from adamorph.robots.trajectory import RobotTrajectory

ROOT = Path(__file__).resolve().parents[2]
METADATA = {"source_file": "bandai_run_normal.bvh", "tool_version": "adamorph 0.0.test"}


def synthetic_trajectory(robot, clip, seed: int, with_errors: bool = True) -> RobotTrajectory:  # noqa: ANN001
    """Random in-range joint angles, a random root pose per frame."""
    rng = np.random.default_rng(seed)
    frames = clip.num_frames
    lower, upper = np.nan_to_num(robot.joint_ranges, posinf=np.pi, neginf=-np.pi).T
    quat = rng.normal(size=(frames, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return RobotTrajectory(
        robot=robot.name, fps=clip.fps, root_pos=rng.normal(size=(frames, 3)), root_quat_wxyz=quat,
        dof_pos=rng.uniform(lower, upper, size=(frames, robot.dof)), joint_names=robot.joint_names,
        joint_range=robot.joint_ranges.copy(),
        keypoint_error_m=rng.uniform(0, 0.1, frames) if with_errors else np.zeros(0), source="synthetic")


@pytest.fixture(scope="module")
def scene():  # noqa: ANN201
    """The BVH example clip with a teacher-retargeted Booster T1 and a synthetic Unitree G1."""
    from adamorph.teacher import retarget_with_teacher  # noqa: PLC0415

    clip = load_motion(ROOT / "examples/data/bandai_run_normal.bvh")
    features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
    _, joints = clip.global_joints()
    robots = {name: get_robot(name) for name in ("unitree_g1", "booster_t1")}
    trajectories = [synthetic_trajectory(robots["unitree_g1"], clip, seed=0),
                    retarget_with_teacher(clip, robots["booster_t1"])]
    return clip, features, joints, trajectories, robots


@pytest.fixture(scope="module")
def written(scene, tmp_path_factory):  # noqa: ANN001, ANN201
    path = tmp_path_factory.mktemp("retarget") / "retarget.mcap"
    write_retarget_mcap(path, *scene, METADATA)
    return path


def test_round_trip_is_exact(scene, written) -> None:  # noqa: ANN001
    clip, features, joints, trajectories, _ = scene
    clip2, features2, joints2, robots2, metadata = read_retarget_mcap(written)
    assert list(robots2) == ["unitree_g1", "booster_t1"]  # the order written
    for traj in trajectories:
        back = robots2[traj.robot]
        for name in ("root_pos", "root_quat_wxyz", "dof_pos", "joint_range", "keypoint_error_m"):
            np.testing.assert_array_equal(getattr(back, name), getattr(traj, name), err_msg=name)
            assert getattr(back, name).dtype == np.float64
        assert (back.robot, back.fps, back.joint_names, back.source) == (
            traj.robot, traj.fps, tuple(traj.joint_names), traj.source)
    np.testing.assert_array_equal(joints2, joints)
    np.testing.assert_array_equal(clip2.root_position, clip.root_position)
    np.testing.assert_array_equal(features2.joint_rot6d, features.joint_rot6d)
    assert clip2.name == clip.name and metadata == {**METADATA, "schema_version": "adamorph.v1"}


def test_human_part_is_what_write_human_mcap_writes(scene, written, tmp_path: Path) -> None:  # noqa: ANN001
    clip, features, joints, _, _ = scene
    human_only = tmp_path / "human.mcap"
    write_human_mcap(human_only, clip, features, joints, METADATA)

    def human_messages(path: Path) -> list[tuple[str, int, bytes]]:
        with open(path, "rb") as handle:
            return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(handle).iter_messages(
                topics=["/human/skeleton", "/human/pose", "/human/features", "/tf"], log_time_order=True)]

    assert human_messages(written) == human_messages(human_only)


def test_robot_messages_are_official_protobuf_bytes(written) -> None:  # noqa: ANN001
    """The vectorised encoders write what SerializeToString of the official classes writes."""
    state_class, info_class = schemas.message_class("RobotState"), schemas.message_class("RobotInfo")
    seen = defaultdict(int)
    with open(written, "rb") as handle:
        for _, channel, message in make_reader(handle).iter_messages():
            kind = channel.topic.rsplit("/", 1)[-1] if channel.topic.startswith("/robots/") else None
            cls = {"state": state_class, "info": info_class, "tf": FrameTransforms}.get(kind)
            if cls is not None:
                decoded = cls.FromString(message.data)
                # Fixed layout (padded varints, explicit zeros): same message, maybe a few bytes more.
                assert cls.FromString(decoded.SerializeToString()) == decoded, channel.topic
                assert len(message.data) >= len(decoded.SerializeToString()), channel.topic
                if kind == "state":
                    assert decoded.timestamp.ToNanoseconds() == message.log_time
                seen[kind] += 1
    assert seen["info"] == 2 and seen["state"] == seen["tf"] > 0


def _chain(tf_messages: list[FrameTransforms]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World positions (T, 3) and rotations (T, 3, 3) of every child frame, by chaining the tf."""
    by_child: dict[str, tuple[str, list, list]] = {}
    for message in tf_messages:
        for t in message.transforms:
            parent, trans, rots = by_child.setdefault(t.child_frame_id, (t.parent_frame_id, [], []))
            assert parent == t.parent_frame_id
            trans.append([t.translation.x, t.translation.y, t.translation.z])
            rots.append([t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w])
    world: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def pose(frame: str) -> tuple[np.ndarray, np.ndarray]:
        if frame == "world":
            return np.zeros(3), np.eye(3)
        if frame not in world:
            parent, trans, rots = by_child[frame]
            p_pos, p_rot = pose(parent)
            rot = geo.quat_xyzw_to_matrix(np.array(rots))
            world[frame] = (p_pos + (p_rot @ np.array(trans)[..., None])[..., 0], p_rot @ rot)
        return world[frame]

    return {child: pose(child) for child in by_child}


def test_robot_tf_chain_reproduces_fk(scene, written) -> None:  # noqa: ANN001
    clip, _, _, trajectories, robots = scene
    times = frame_log_times_ns(clip.num_frames, clip.fps).tolist()
    with open(written, "rb") as handle:
        reader = make_reader(handle)
        tf: dict[str, list[FrameTransforms]] = defaultdict(list)
        tf_times: dict[str, list[int]] = defaultdict(list)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.topic.startswith("/robots/") and channel.topic.endswith("/tf"):
                assert schema.name == "foxglove.FrameTransforms"
                decoded = FrameTransforms.FromString(message.data)  # Foxglove's published class
                assert {t.timestamp.ToNanoseconds() for t in decoded.transforms} == {message.log_time}
                tf[channel.topic].append(decoded)
                tf_times[channel.topic].append(message.log_time)
    for traj in trajectories:
        robot, topic = robots[traj.robot], robot_topic(traj.robot, "tf")
        assert tf_times[topic] == times  # the human frames' times
        chained = _chain(tf[topic])
        names = robot.tree.body_names
        assert sorted(chained) == sorted(f"{traj.robot}/{n}" for n in names[1:])
        body_pos, body_rot = robot.fk(traj.root_pos, traj.root_quat_wxyz, traj.dof_pos, all_bodies=True)
        for b in range(1, len(names)):
            pos, rot = chained[f"{traj.robot}/{names[b]}"]
            np.testing.assert_allclose(pos, body_pos[:, b], atol=1e-12, err_msg=names[b])
            np.testing.assert_allclose(rot, body_rot[:, b], atol=1e-12, err_msg=names[b])
        root = chained[f"{traj.robot}/{names[robot.tree.root_body]}"]
        np.testing.assert_array_equal(root[0], traj.root_pos)


def test_rerun_imports_robot_frames(scene, written) -> None:  # noqa: ANN001
    rr = pytest.importorskip("rerun")
    pa = pytest.importorskip("pyarrow")
    clip, _, _, trajectories, robots = scene
    reader = rr.chunk.McapReader(written, timeline_type="duration_ns")  # the `rerun mcap convert` path
    entities, rows = set(), defaultdict(list)
    for chunk in reader.stream().to_chunks():
        entities.add(chunk.entity_path)
        if not chunk.entity_path.endswith("/tf") or chunk.is_static:
            continue
        record_batch = chunk.to_record_batch()
        batch = {name: record_batch.column(name).to_pylist() for name in record_batch.schema.names
                 if name.startswith("Transform3D:")}  # time columns need pandas to become Python
        times = record_batch.column("timestamp").cast(pa.int64()).to_pylist()
        for time, child, parent, translation in zip(times, batch["Transform3D:child_frame"],
                                                    batch["Transform3D:parent_frame"],
                                                    batch["Transform3D:translation"]):
            rows[(chunk.entity_path, child[0])].append((time, parent[0], translation[0]))
    times = frame_log_times_ns(clip.num_frames, clip.fps).tolist()
    for traj in trajectories:
        name, tree = traj.robot, robots[traj.robot].tree
        assert {f"/robots/{name}/state", f"/robots/{name}/info", f"/robots/{name}/tf"} <= entities
        root = f"{name}/{tree.body_names[tree.root_body]}"
        children = {child for entity, child in rows if entity == f"/robots/{name}/tf"}
        assert children == {f"{name}/{b}" for b in tree.body_names[1:]}
        root_rows = sorted(rows[(f"/robots/{name}/tf", root)])
        assert [r[0] for r in root_rows] == times and {r[1] for r in root_rows} == {"world"}
        np.testing.assert_allclose([r[2] for r in root_rows], traj.root_pos, atol=1e-5)  # float32
        child = tree.body_names[-1]
        parent = tree.body_names[tree.parent[len(tree.body_names) - 1]]
        assert {r[1] for r in rows[(f"/robots/{name}/tf", f"{name}/{child}")]} == {f"{name}/{parent}"}


def test_summary_lists_robot_channels(scene, written) -> None:  # noqa: ANN001
    clip = scene[0]
    info = summarize_mcap(written)
    counts = {t["topic"]: (t["schema"], t["message_count"]) for t in info["topics"]}
    for name in ("unitree_g1", "booster_t1"):
        assert counts[f"/robots/{name}/info"] == ("adamorph.v1.RobotInfo", 1)
        assert counts[f"/robots/{name}/state"] == ("adamorph.v1.RobotState", clip.num_frames)
        assert counts[f"/robots/{name}/tf"] == ("foxglove.FrameTransforms", clip.num_frames)
    assert info["robots"] == ["booster_t1", "unitree_g1"]  # sorted by topic
    assert info["duration_s"] == pytest.approx(clip.num_frames / clip.fps)


def test_convert_file_reads_with_no_robots(scene, tmp_path: Path) -> None:  # noqa: ANN001
    clip, features, joints, _, _ = scene
    path = tmp_path / "human.mcap"
    write_human_mcap(path, clip, features, joints, {})
    clip2, _, _, robots, _ = read_retarget_mcap(path)
    assert robots == {} and clip2.num_frames == clip.num_frames
    assert summarize_mcap(path)["robots"] == []


def test_missing_keypoint_errors_and_empty_clip(scene, tmp_path: Path) -> None:  # noqa: ANN001
    clip, features, joints, _, robots = scene
    traj = synthetic_trajectory(robots["unitree_g1"], clip, seed=1, with_errors=False)
    write_retarget_mcap(tmp_path / "a.mcap", clip, features, joints, [traj], robots, {})
    back = read_retarget_mcap(tmp_path / "a.mcap")[3]["unitree_g1"]
    assert back.keypoint_error_m.shape == (0,)
    np.testing.assert_array_equal(back.dof_pos, traj.dof_pos)
    empty = replace(clip, root_position=clip.root_position[:0], root_rotation=clip.root_rotation[:0],
                    local_rotations=clip.local_rotations[:0])
    empty_features = compute_features(empty.root_position, empty.root_rotation, empty.local_rotations,
                                      empty.fps)
    traj0 = synthetic_trajectory(robots["unitree_g1"], empty, seed=2)
    write_retarget_mcap(tmp_path / "e.mcap", empty, empty_features, joints[:0], [traj0], robots, {})
    back0 = read_retarget_mcap(tmp_path / "e.mcap")[3]["unitree_g1"]
    assert back0.dof_pos.shape == (0, robots["unitree_g1"].dof)


def test_bad_trajectories_are_rejected_before_writing(scene, tmp_path: Path) -> None:  # noqa: ANN001
    clip, features, joints, trajectories, robots = scene
    short = replace(trajectories[0], dof_pos=trajectories[0].dof_pos[:-1])
    cases = [([short], "dof_pos has shape"), ([replace(trajectories[0], fps=60.0)], "fps"),
             ([trajectories[0], trajectories[0]], "two trajectories"),
             ([replace(trajectories[0], robot="nao")], "no such robot"),
             ([replace(trajectories[0], robot="a/b")], "topic segment")]
    for trajs, message in cases:
        with pytest.raises(ValueError, match=message):
            write_retarget_mcap(tmp_path / "x.mcap", clip, features, joints, trajs, robots, {})
    assert not list(tmp_path.iterdir())


# -- bad input -----------------------------------------------------------------------------------
def _rewrite(source: Path, target: Path, drop: str = "",
             schema_renames: dict[str, str] | None = None) -> None:
    """Copy an MCAP file with the mcap library, leaving out topic ``drop`` and renaming schemas."""
    renames = schema_renames or {}
    with open(source, "rb") as src, open(target, "wb") as dst:
        writer = Writer(dst)
        writer.start()
        channel_ids: dict[int, int] = {}
        for schema, channel, message in make_reader(src).iter_messages(log_time_order=True):
            if channel.topic == drop:
                continue
            if channel.id not in channel_ids:
                schema_id = writer.register_schema(renames.get(channel.topic, schema.name), schema.encoding,
                                                   schema.data)
                channel_ids[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                                  schema_id)
            writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time)
        writer.finish()


def test_truncated_file_is_a_format_error(written, tmp_path: Path) -> None:  # noqa: ANN001
    data = written.read_bytes()
    broken = tmp_path / "truncated.mcap"
    for keep in (10, len(data) // 2, len(data) - 30):
        broken.write_bytes(data[:keep])
        with pytest.raises(MCAPFormatError, match=r"truncated\.mcap"):
            read_retarget_mcap(broken)


def test_missing_robot_channel_is_a_format_error(written, tmp_path: Path) -> None:  # noqa: ANN001
    path = tmp_path / "no_info.mcap"
    _rewrite(written, path, drop="/robots/booster_t1/info")
    with pytest.raises(MCAPFormatError, match=r"no_info\.mcap: robot 'booster_t1' has no channel "
                                              r"/robots/booster_t1/info"):
        read_retarget_mcap(path)
    read_human_mcap(path)  # the human part is intact
    no_tf = tmp_path / "no_tf.mcap"  # /tf is derived data: files without it still read
    _rewrite(written, no_tf, drop="/robots/booster_t1/tf")
    assert sorted(read_retarget_mcap(no_tf)[3]) == ["booster_t1", "unitree_g1"]


def test_wrong_robot_schema_is_a_format_error(written, tmp_path: Path) -> None:  # noqa: ANN001
    path = tmp_path / "wrong.mcap"
    _rewrite(written, path, schema_renames={"/robots/unitree_g1/state": "foo.Bar"})
    with pytest.raises(MCAPFormatError, match=r"wrong\.mcap: channel /robots/unitree_g1/state has "
                                              r"protobuf schema 'foo.Bar', expected protobuf "
                                              r"'adamorph.v1.RobotState'"):
        read_retarget_mcap(path)
