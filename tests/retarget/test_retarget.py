"""``adamorph retarget`` and the streaming Retargeter on a tiny trained checkpoint."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from adamorph.io.hdf5 import read_robot_h5
from adamorph.model.checkpoint import load_checkpoint
from adamorph.model.infer import decode, human_features
from adamorph.motion.load import load_motion
from adamorph.retarget import Retargeter, retarget_clip, stream_clip
from tests.conftest import MODEL_ROBOTS, WALK_NORMAL, short_copy

CLI = [sys.executable, "-m", "adamorph_cli.main"]


def run(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def walk(tmp_path_factory) -> Path:
    return short_copy(WALK_NORMAL, tmp_path_factory.mktemp("walk"), 80)


@pytest.fixture(scope="module")
def outputs(walk, tiny_checkpoint, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("out")
    done = run("retarget", walk, "--checkpoint", tiny_checkpoint, "--robots", "all", "-o", folder / "w.mcap",
               "--h5", folder / "w.h5")
    assert done.returncode == 0, done.stderr
    assert "robot-frames/s" in done.stdout
    return folder


def _layout(path: Path) -> dict:
    out = {}
    with h5py.File(path, "r") as h5:
        h5.visititems(lambda name, obj: out.__setitem__(name, (getattr(obj, "shape", None), sorted(obj.attrs))))
    return out


def test_round_trip_has_the_ik_layout(outputs, walk, tmp_path) -> None:
    done = run("ik", walk, "--robots", ",".join(MODEL_ROBOTS), "--h5", tmp_path / "ik.h5")
    assert done.returncode == 0, done.stderr
    assert _layout(outputs / "w.h5") == _layout(tmp_path / "ik.h5")
    trajectories, human, attrs = read_robot_h5(outputs / "w.h5")
    assert sorted(trajectories) == sorted(MODEL_ROBOTS) and attrs["producer"].startswith("adamorph-model")
    for traj in trajectories.values():
        assert traj.num_frames == 80 and traj.keypoint_error_m.shape == (80,)
        lo, hi = traj.joint_range.T
        assert np.all((traj.dof_pos >= lo) & (traj.dof_pos <= hi))
    info = run("info", outputs / "w.mcap")
    assert info.returncode == 0 and "/robots/unitree_g1/state" in info.stdout


def test_metrics_and_view_read_the_output(outputs, tmp_path) -> None:
    assert run("metrics", outputs / "w.h5", "--no-self-collision").returncode == 0
    done = run("view", outputs / "w.mcap", "--save", tmp_path / "w.rrd")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "w.rrd").stat().st_size > 1000


def test_robot_list_writes_only_those(walk, tiny_checkpoint, tmp_path) -> None:
    done = run("retarget", walk, "--checkpoint", tiny_checkpoint, "--robots", "berkeley_humanoid",
               "--h5", tmp_path / "b.h5")
    assert done.returncode == 0, done.stderr
    assert list(read_robot_h5(tmp_path / "b.h5")[0]) == ["berkeley_humanoid"]


def test_grounded_feet_stay_out_of_the_floor(walk, tiny_checkpoint) -> None:
    from adamorph.metrics import foot_points_world
    from adamorph.robots.registry import get_robot

    clip = load_motion(walk)
    result = retarget_clip(clip, load_checkpoint(tiny_checkpoint), MODEL_ROBOTS, pin_feet=True)
    for name, traj in result.trajectories.items():
        robot = get_robot(name)
        feet = foot_points_world(robot, traj)
        assert feet[..., 2].min() > -1e-6
        planted = result.targets[name].planted_points()
        held = planted[1:] & planted[:-1]
        slip = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1)
        slip_mean = np.diff(feet[..., :2], axis=0)
        mean_slip = np.where(held.any(axis=1), np.linalg.norm((slip_mean * held[..., None]).sum(1), axis=-1)
                             / np.maximum(held.sum(1), 1), 0.0)
        assert mean_slip.max() < 1e-9, name  # planted points' mean slip is removed
        assert np.isfinite(slip).all()


def test_chunked_decoding_has_no_seams(walk, tiny_checkpoint) -> None:
    """Chunks carry the attention cache: decoding in chunks of 16 equals one pass, so the joint
    speed at chunk boundaries is no larger than inside."""
    clip = load_motion(walk)
    ckpt = load_checkpoint(tiny_checkpoint)
    whole = decode(ckpt, human_features(clip), clip.betas, MODEL_ROBOTS, chunk=10**6)
    chunked = decode(ckpt, human_features(clip), clip.betas, MODEL_ROBOTS, chunk=16)
    for robot in MODEL_ROBOTS:
        assert np.allclose(whole[robot], chunked[robot], atol=1e-5)
        speed = np.abs(np.diff(chunked[robot][:, 9:], axis=0)).max(axis=1)
        boundary = speed[15::16]
        assert boundary.max() <= speed.max() + 1e-9 and boundary.mean() <= 2 * speed.mean()


def test_streaming_matches_the_batch_path(walk, tiny_checkpoint) -> None:
    """Frame by frame == whole clip (ungrounded) from frame 1 on, to float precision."""
    clip = load_motion(walk)
    ckpt = load_checkpoint(tiny_checkpoint)
    batch = retarget_clip(clip, ckpt, MODEL_ROBOTS, ground=False).trajectories
    streamer = Retargeter(MODEL_ROBOTS, clip.betas, clip.fps, ckpt, ground=False, stature_m=clip.stature_m)
    frames = [streamer.step(clip.root_position[t], clip.root_rotation[t], clip.local_rotations[t])
              for t in range(clip.num_frames)]
    for robot in MODEL_ROBOTS:
        dof = np.stack([f[robot].dof_pos for f in frames])
        pos = np.stack([f[robot].root_pos for f in frames])
        quat = np.stack([f[robot].root_quat_wxyz for f in frames])
        assert np.abs(dof[1:] - batch[robot].dof_pos[1:]).max() < 1e-5
        assert np.abs(pos[1:] - batch[robot].root_pos[1:]).max() < 1e-5
        assert np.abs(np.abs((quat * batch[robot].root_quat_wxyz).sum(1)) - 1)[1:].max() < 1e-6
    grounded = stream_clip(clip, ckpt, MODEL_ROBOTS).trajectories  # the same joints, the root lifted
    assert np.abs(grounded["unitree_g1"].dof_pos[1:] - batch["unitree_g1"].dof_pos[1:]).max() < 1e-5


def test_streaming_rejects_bad_frames(tiny_checkpoint) -> None:
    streamer = Retargeter("all", None, 30.0, str(tiny_checkpoint))
    with pytest.raises(ValueError, match="expects"):
        streamer.step(np.zeros(3), np.eye(3), np.zeros((20, 3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        streamer.step(np.full(3, np.nan), np.eye(3), np.broadcast_to(np.eye(3), (21, 3, 3)))


def test_folder_mode_lists_bad_files_and_converts_the_rest(walk, tiny_checkpoint, tmp_path) -> None:
    inputs = tmp_path / "in"
    inputs.mkdir()
    (inputs / "good.bvh").write_text(walk.read_text())
    (inputs / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    done = run("retarget", inputs, "--checkpoint", tiny_checkpoint, "-o", tmp_path / "out", "--workers", "2")
    assert done.returncode == 2 and "broken.bvh" in done.stderr and "Traceback" not in done.stderr
    assert (tmp_path / "out" / "good.h5").exists() and (tmp_path / "out" / "good.mcap").exists()
    assert not (tmp_path / "out" / "broken.h5").exists()


@pytest.mark.parametrize("case", ["unknown_robot", "missing_checkpoint", "truncated_checkpoint", "out_is_in",
                                  "one_frame", "nan_input", "not_mcap"])
def test_bad_input_is_one_line_exit_2(case, walk, tiny_checkpoint, tmp_path) -> None:
    args = [walk, "--checkpoint", tiny_checkpoint, "--h5", tmp_path / "o.h5"]
    expect = ""
    if case == "unknown_robot":
        args += ["--robots", "unitree_g9"]
        expect = "unknown robot 'unitree_g9' (valid: unitree_g1, berkeley_humanoid)"
    elif case == "missing_checkpoint":
        args[2] = tmp_path / "none.safetensors"
        expect = "no such checkpoint file"
    elif case == "truncated_checkpoint":
        (tmp_path / "cut.safetensors").write_bytes(Path(tiny_checkpoint).read_bytes()[:5000])
        args[2] = tmp_path / "cut.safetensors"
        expect = "truncated or damaged"
    elif case == "out_is_in":
        args = [walk, "--checkpoint", tiny_checkpoint, "-o", walk.with_suffix(".mcap")]
        copy = walk.with_suffix(".mcap")
        copy.write_bytes(b"")
        args = [copy, "--checkpoint", tiny_checkpoint, "-o", copy]
        expect = "output path is also an input"
    elif case == "one_frame":
        args[0] = short_copy(WALK_NORMAL, tmp_path, 1)
        expect = "retargeting needs at least 2"
    elif case == "nan_input":
        text = walk.read_text().splitlines()
        cut = next(i for i, line in enumerate(text) if line.startswith("Frame Time")) + 3
        numbers = text[cut].split()
        numbers[4] = "nan"
        text[cut] = " ".join(numbers)
        (tmp_path / "nan.bvh").write_text("\n".join(text) + "\n")
        args[0] = tmp_path / "nan.bvh"
        expect = "nan"
    elif case == "not_mcap":
        (tmp_path / "x.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
        args[0] = tmp_path / "x.mcap"
    done = run("retarget", *args)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("adamorph: error:") and "Traceback" not in done.stderr
    assert expect.lower() in lines[0].lower()
    assert not (tmp_path / "o.h5").exists()
