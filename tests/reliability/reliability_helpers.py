"""Shared helpers of the reliability tests (and of scripts/fuzz_long.py): run the CLI, check errors."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from click.testing import CliRunner

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "examples" / "data"
sys.path.insert(0, str(ROOT / "tests" / "bad_inputs"))

import make_corpus  # noqa: E402  (tests/bad_inputs/make_corpus.py)

ERROR_PREFIX = "adamorph: error: "
ADAMORPH = Path(sys.executable).with_name("adamorph")


@dataclass
class Outcome:
    exit_code: int
    stdout: str
    stderr: str
    exception: BaseException | None  # an exception the CLI let escape (never SystemExit)

    @property
    def error_lines(self) -> list[str]:
        """stderr as a terminal shows it: a progress bar erased with carriage returns is gone."""
        shown = (line.split("\r")[-1] for line in self.stderr.split("\n"))
        return [line for line in shown if line.strip()]


def run_cli(args: list[str], env: dict[str, str] | None = None) -> Outcome:
    """The ``adamorph`` command in-process (click's CliRunner), stdout and stderr apart."""
    from adamorph_cli.main import cli

    result = CliRunner().invoke(cli, [str(a) for a in args], env=env, catch_exceptions=True)
    escaped = result.exception if not isinstance(result.exception, SystemExit) else None
    return Outcome(result.exit_code, result.stdout, result.stderr, escaped)


def run_subprocess(args: list[str], timeout: float = 120, **kwargs) -> subprocess.CompletedProcess:
    """The installed ``adamorph`` entry point as a real process (exit code, tracebacks, signals)."""
    command = [str(ADAMORPH)] if ADAMORPH.exists() else [sys.executable, "-m", "adamorph_cli.main"]
    return subprocess.run(command + [str(a) for a in args], capture_output=True, text=True, timeout=timeout,
                          **kwargs)


def clean_error_problems(outcome: Outcome, must_mention: list[str] = (), expect: str | None = None) -> list[str]:
    """What is wrong with ``outcome`` as a clean bad-input error (empty list: nothing)."""
    problems = []
    if outcome.exception is not None:
        problems.append(f"escaped {type(outcome.exception).__name__}: {outcome.exception}")
    if outcome.exit_code != 2:
        problems.append(f"exit code {outcome.exit_code}")
    lines = outcome.error_lines
    if len(lines) != 1:
        problems.append(f"{len(lines)} stderr lines: {lines[:4]}")
    if "Traceback" in outcome.stderr:
        problems.append("traceback on stderr")
    if lines and not lines[0].startswith(ERROR_PREFIX):
        problems.append(f"stderr does not start with {ERROR_PREFIX!r}: {lines[0]!r}")
    text = lines[0] if lines else ""
    for fragment in must_mention:
        if str(fragment) not in text:
            problems.append(f"message does not name {fragment}: {text!r}")
    if expect and expect.lower() not in text.lower():
        problems.append(f"message lacks {expect!r}: {text!r}")
    return problems


def leftovers(directory: Path) -> list[str]:
    """Every file or folder under ``directory`` (temp files included)."""
    if not directory.exists():
        return []
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*"))


def temp_files(directory: Path) -> list[str]:
    """Our temp files (``.NAME.<hex>.tmp*``) anywhere under ``directory``."""
    return sorted(str(p) for p in directory.rglob(".*.tmp*"))


def snapshot(path: Path) -> tuple[str, int, int]:
    """(sha256, size, mtime_ns): the input must look exactly like this after every command."""
    data = path.read_bytes()
    stat = path.stat()
    return hashlib.sha256(data).hexdigest(), stat.st_size, stat.st_mtime_ns


def fresh_dir(path: Path) -> Path:
    shutil.rmtree(path, ignore_errors=True)
    path.mkdir(parents=True)
    return path


def commands_for(case: make_corpus.Case, source: Path, out: Path) -> dict[str, list[str]]:
    """The commands that read a corpus file of this kind, writing only under ``out``."""
    robot = "unitree_g1"
    if case.kind in ("bvh", "npz"):
        return {
            "convert": ["convert", source, "-o", out / "clip.mcap"],
            "convert-dir": ["convert", source, "-o", out / "converted"],
            "ik": ["ik", source, "--robots", robot, "--h5", out / "clip.h5", "--workers", "1"],
            "dataset": ["dataset", "build", source, "-o", out / "dataset", "--robots", robot, "--workers", "1"],
        }
    viz = {"view": ["view", source, "--save", out / "clip.rrd"],
           "metrics": ["metrics", source, "--no-self-collision", "--json", out / "metrics.json"],
           "render": ["render", source, "--robot", "all", "-o", out / "clip.mp4", "--width", "32", "--height", "32"]}
    if case.kind == "ckpt":
        walk = make_corpus.DATA / "bandai_walk_normal.bvh"
        return {"retarget": ["retarget", walk, "--checkpoint", source, "--robots", robot, "--h5", out / "clip.h5"],
                "prompts": ["prompts", "--checkpoint", source, "-o", out / "prompts"],
                "adapt": ["adapt", "--robot", "robotis_op3", "--replace", "--checkpoint", source, "-o",
                          out / "new.safetensors"]}
    if case.kind == "mcap":
        return {
            "info": ["info", source],
            "retarget": ["retarget", source, "--robots", robot, "--h5", out / "clip.h5"],
            "ik": ["ik", source, "--robots", robot, "--h5", out / "clip.h5", "--workers", "1"],
            "dataset": ["dataset", "build", source, "-o", out / "dataset", "--robots", robot, "--workers", "1"],
            **viz,
        }
    if case.kind == "h5":
        return viz
    return {"add": ["robots", "add", source, "--name", "corpus_probe", "--out-dir", out / "robots"]}


def may_succeed(case: make_corpus.Case, command: str) -> bool:
    base = command.split("-")[0]
    base = "ik" if base == "retarget" else base  # the same inputs, read by the same loader
    return "*" in case.may_succeed or base in case.may_succeed


def mount_tmpfs(directory: Path, options: str) -> bool:
    """Mount a tmpfs at ``directory`` (root only); False when this machine does not allow it."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    directory.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(directory)],
                          capture_output=True, timeout=20)
    return done.returncode == 0


def unmount(directory: Path) -> None:
    subprocess.run(["umount", str(directory)], capture_output=True, timeout=20)
