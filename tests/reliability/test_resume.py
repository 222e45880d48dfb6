"""`adamorph dataset build` survives kill -9 at any point: the next run finishes the job and ends
with exactly the files of an uninterrupted run. Real processes, killed with SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from reliability_helpers import DATA, run_cli, temp_files

DRIVER = Path(__file__).with_name("stall_nth_write_driver.py")
ROBOTS = "unitree_g1,robotis_op3"


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> Path:
    """Three short real clips (30 frames of three Bandai takes)."""
    folder = tmp_path_factory.mktemp("clips")
    for name in ("bandai_run_normal", "bandai_walk_proud", "bandai_wave_right_hand"):
        head, _, motion = (DATA / f"{name}.bvh").read_text().partition("MOTION")
        lines = [line for line in motion.splitlines() if line.strip()]
        frames = lines[2:32]
        (folder / f"{name}.bvh").write_text(f"{head}MOTION\nFrames: {len(frames)}\nFrame Time: 0.0333333\n"
                                            + "\n".join(frames) + "\n")
    return folder


def _build_args(clips: Path, out: Path) -> list[str]:
    return ["dataset", "build", str(clips), "-o", str(out), "--robots", ROBOTS, "--workers", "1"]


@pytest.fixture(scope="module")
def uninterrupted(clips, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reference") / "dataset"
    outcome = run_cli(_build_args(clips, out))
    assert outcome.exit_code == 0, outcome.stderr
    return out


def _contents(folder: Path) -> dict:
    """Everything a build produces, comparable across folders (paths made relative)."""
    found = {"index": json.loads((folder / "index.json").read_text())["clips"],
             "settings": json.loads((folder / "dataset.json").read_text())}
    for clip in sorted((folder / "clips").glob("*.h5")):
        with h5py.File(clip, "r") as h5:
            arrays = {}
            h5.visititems(lambda name, obj: arrays.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
            found[clip.name] = (arrays, {k: str(v) for k, v in h5.attrs.items() if k not in ("source_file", "tool")})
    return found


def _assert_same(a: dict, b: dict) -> None:
    assert [c["id"] for c in a["index"]] == [c["id"] for c in b["index"]]
    assert a["settings"] == b["settings"]
    assert set(a) == set(b)
    for name in a:
        if name.endswith(".h5"):
            arrays_a, attrs_a = a[name]
            arrays_b, attrs_b = b[name]
            assert attrs_a == attrs_b, name
            assert set(arrays_a) == set(arrays_b), name
            for key in arrays_a:
                assert np.array_equal(arrays_a[key], arrays_b[key]), (name, key)


def _signal_during(args: list[str], stall_at: int, marker: Path, signum: int) -> tuple[int, str]:
    """Run the build until its ``stall_at``-th write stalls, send ``signum`` to the whole process
    group (workers included, as a crash or a terminal's Ctrl-C would); (exit code, stderr)."""
    process = subprocess.Popen([sys.executable, str(DRIVER), str(marker), str(stall_at), *args],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not marker.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert marker.exists(), process.communicate(timeout=10)[1].decode()[-2000:]
        os.killpg(process.pid, signum)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    return process.returncode, stderr.decode()


# Atomic writes of a 3-clip build: 1 dataset.json, 2-4 the clip files, 5 index.json.
@pytest.mark.parametrize("stall_at", [1, 3, 5], ids=["settings", "second-clip", "index"])
def test_kill_9_then_resume_gives_the_uninterrupted_result(clips, uninterrupted, tmp_path, stall_at):
    out = tmp_path / "dataset"
    code, _ = _signal_during(_build_args(clips, out), stall_at, tmp_path / "marker", signal.SIGKILL)
    assert code == -signal.SIGKILL
    assert not (out / "index.json").exists()  # the job did not finish
    if stall_at == 3:
        assert len(list((out / "clips").glob("*.h5"))) == 1 and temp_files(out / "clips")
    resumed = run_cli(_build_args(clips, out))
    assert resumed.exit_code == 0, resumed.stderr
    kept = 1 if stall_at == 3 else (3 if stall_at == 5 else 0)
    assert f"{kept} kept from earlier runs" in resumed.stdout
    assert temp_files(out) == [] and temp_files(out / "clips") == []
    _assert_same(_contents(out), _contents(uninterrupted))


def test_ctrl_c_to_a_parallel_build_is_quiet_and_resumable(clips, uninterrupted, tmp_path):
    """Ctrl-C reaches the whole process group while a worker is mid-write: one clean exit, no
    worker tracebacks, no temp file, and the next run finishes the job."""
    out = tmp_path / "dataset"
    args = [*_build_args(clips, out)[:-1], "2"]  # --workers 2
    code, stderr = _signal_during(args, 3, tmp_path / "marker", signal.SIGINT)
    assert code != 0
    assert "Traceback" not in stderr and "ForkPoolWorker" not in stderr, stderr
    deadline = time.monotonic() + 10
    while temp_files(out) and time.monotonic() < deadline:  # workers exit just after the parent
        time.sleep(0.05)
    assert temp_files(out) == []
    resumed = run_cli(_build_args(clips, out))
    assert resumed.exit_code == 0, resumed.stderr
    _assert_same(_contents(out), _contents(uninterrupted))
