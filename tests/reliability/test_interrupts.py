"""Real processes: exit codes, no tracebacks, and Ctrl-C (SIGINT) in the middle of a write.

These are the only subprocess tests (the CLI cases run in-process elsewhere): each costs ~1 s.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from reliability_helpers import ADAMORPH, DATA, ROOT, leftovers, run_subprocess, snapshot, temp_files

DRIVER = Path(__file__).with_name("slow_write_driver.py")


@pytest.mark.parametrize("command", [
    ["convert", "{corpus}/bvh_nan_channel.bvh", "-o", "{out}/x.mcap"],
    ["info", "{corpus}/mcap_truncated_mid_chunk.mcap"],
    ["ik", "{corpus}/npz_object_poses.npz", "--robots", "unitree_g1", "--h5", "{out}/x.h5"],
    ["robots", "add", "{corpus}/model_binary_garbage.xml", "--name", "probe", "--out-dir", "{out}/r"],
])
def test_real_process_exit_code_and_one_line(corpus, tmp_path, command):
    directory, _ = corpus
    args = [a.format(corpus=directory, out=tmp_path) for a in command]
    done = run_subprocess(args)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("adamorph: error: " + str(directory)), lines
    assert "Traceback" not in done.stderr and leftovers(tmp_path) == []


def test_debug_flag_shows_the_traceback(corpus):
    directory, _ = corpus
    done = run_subprocess(["--debug", "info", directory / "mcap_truncated_mid_chunk.mcap"])
    assert done.returncode != 0 and "Traceback" in done.stderr and "MCAPFormatError" in done.stderr


def _interrupt(args: list, out: Path, marker: Path) -> subprocess.CompletedProcess:
    """Start the stalling driver, wait until its first bytes are written, send SIGINT."""
    process = subprocess.Popen([sys.executable, str(DRIVER), str(marker), *map(str, args)], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        while not marker.exists():
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "the write never started"
            time.sleep(0.02)
        assert temp_files(out), "expected a partial temp file while the write stalls"
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    return subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr)


@pytest.mark.parametrize("old", [False, True], ids=["no-old-file", "old-file"])
@pytest.mark.parametrize("kind", ["mcap", "h5"])
def test_sigint_mid_write_leaves_old_file_or_none(tmp_path, good_files, kind, old):
    out = tmp_path / "out"
    out.mkdir()
    target = out / f"result.{kind}"
    if old:
        target.write_bytes(b"the previous result")
    if kind == "mcap":
        args = ["convert", good_files["bvh"], "-o", target]
    else:
        args = ["ik", good_files["mcap"], "--robots", "unitree_g1", "--h5", target, "--workers", "1"]
    source = Path(args[1])
    before = snapshot(source)
    done = _interrupt(args, out, tmp_path / "marker")
    assert done.returncode != 0
    assert "Traceback" not in done.stderr, done.stderr
    assert temp_files(out) == []
    if old:
        assert target.read_bytes() == b"the previous result"
    else:
        assert leftovers(out) == []
    assert snapshot(source) == before


def test_sigint_real_convert(tmp_path):
    """No patching: a long clip, SIGINT as soon as its temp file appears."""
    from adamorph.io.mcap_human import read_human_mcap

    text = (DATA / "bandai_walk_normal.bvh").read_text()
    head, _, motion = text.partition("MOTION")
    lines = motion.strip().splitlines()
    frames = lines[2:] * 20  # ~5,800 frames, a few seconds of work
    source = tmp_path / "long.bvh"
    source.write_text(f"{head}MOTION\nFrames: {len(frames)}\nFrame Time: 0.0333333\n" + "\n".join(frames) + "\n")
    out = tmp_path / "out"
    out.mkdir()
    target = out / "long.mcap"
    command = [str(ADAMORPH)] if ADAMORPH.exists() else [sys.executable, "-m", "adamorph_cli.main"]
    process = subprocess.Popen(command + ["convert", str(source), "-o", str(target)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    while not temp_files(out) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert "Traceback" not in stderr, stderr
    assert temp_files(out) == []
    if target.exists():  # the signal came after the rename: then the file is complete
        assert read_human_mcap(target)[0].num_frames == len(frames)
    else:
        assert leftovers(out) == [] and process.returncode != 0


def test_sigint_to_the_parent_of_convert_workers_leaves_no_temp_file(tmp_path, good_files):
    """Only the parent gets SIGINT; the pool then ends its workers with SIGTERM, which must still
    unwind the worker's half-written output (adamorph.worker_pool.WorkerPool)."""
    source = tmp_path / "in"
    source.mkdir()
    for k in range(4):
        (source / f"clip{k}.bvh").write_bytes(Path(good_files["bvh"]).read_bytes())
    out = tmp_path / "out"
    done = _interrupt(["convert", source, "-o", out, "--workers", "2"], out, tmp_path / "marker")
    assert done.returncode != 0
    assert "Traceback" not in done.stderr, done.stderr
    deadline = time.monotonic() + 10  # the workers exit just after the parent
    while temp_files(out) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert temp_files(out) == []


# Each pool task blocks SIGTERM in the worker's main thread and leaves an unblocked thread
# behind, so a SIGTERM can only land on that thread (as it sometimes did on OpenBLAS's threads).
# With both tasks done, one idle worker reads the task pipe holding the queue's lock and the
# other waits for that lock: the one Pool.terminate must end with SIGTERM. In a subprocess,
# since the bug was a hang.
_SIDE_THREAD_SCENARIO = """
import os, signal, threading, time
from pathlib import Path
from adamorph.worker_pool import WorkerPool

def task(k):
    threading.Thread(target=time.sleep, args=(60,), daemon=True).start()
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    time.sleep(0.3)
    return os.getpid()

def state(pid):
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return "gone"
    return next(l.split()[1] for l in status.splitlines() if l.startswith("State:"))

with WorkerPool(2) as pool:
    pids = set(pool.imap_unordered(task, range(2)))
    assert len(pids) == 2, pids
    time.sleep(0.5)
    waiting = [p for p in pids if "futex" in Path(f"/proc/{p}/wchan").read_text()]
    assert len(waiting) == 1, [Path(f"/proc/{p}/wchan").read_text() for p in pids]
    os.kill(waiting[0], signal.SIGTERM)
    deadline = time.monotonic() + 5
    while state(waiting[0]) not in ("Z", "gone") and time.monotonic() < deadline:
        time.sleep(0.05)
    survived = state(waiting[0]) not in ("Z", "gone")
    if survived:
        os.kill(waiting[0], signal.SIGKILL)  # let the pool close
print("survived" if survived else "ended")
"""


def test_idle_worker_ends_when_sigterm_lands_on_a_side_thread():
    """A Python SIGTERM handler runs in the main thread only: when the kernel handed the signal
    to another thread, an idle worker blocked on the task queue's lock never woke and
    `Pool.terminate` waited forever (1 run in ~15 of a 12-robot `ik`). Between tasks a worker
    keeps SIGTERM's default action, which ends the process whichever thread receives it."""
    done = subprocess.run([sys.executable, "-c", _SIDE_THREAD_SCENARIO], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ended", done.stdout


def _raises_on_sigterm(_: int) -> str:
    import os

    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
    except SystemExit:
        return "unwound"
    return "not interrupted"


def test_sigterm_during_a_task_unwinds_it():
    """...while a task runs, SIGTERM still raises SystemExit, which removes a half-written output."""
    from adamorph.worker_pool import WorkerPool

    with WorkerPool(1) as pool:
        assert list(pool.imap_unordered(_raises_on_sigterm, [0])) == ["unwound"]
