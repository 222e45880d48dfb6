"""Every bad file of the corpus, through every command that reads it: one clean line, exit 2.

For each (file, command): exit code 2, exactly one stderr line ``adamorph: error: FILE: ...`` naming
the file (and the expected problem), no traceback, nothing left in the output folder (no temp
files either), and the input byte-identical with the same mtime. A few odd-but-legal files may
instead succeed for some commands; then their output must be complete and readable.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

import pytest
from reliability_helpers import (clean_error_problems, commands_for, fresh_dir, leftovers, may_succeed, run_cli,
                                 snapshot, temp_files)

TALLY: Counter = Counter()  # (command, "tried" | "clean" | "succeeded") -> count, for the summary
KINDS = ("bvh", "npz", "mcap", "h5", "model", "ckpt")
KINDS_RUN: set[str] = set()


def check_success(command: str, out: Path) -> list[str]:
    """A tolerated success must leave complete, readable output and no temp files."""
    from adamorph.io.hdf5 import read_robot_h5
    from adamorph.io.mcap_human import read_human_mcap

    problems = [f"temp file left: {t}" for t in temp_files(out)]
    try:
        if command == "convert":
            read_human_mcap(out / "clip.mcap")
        elif command == "convert-dir":
            (written,) = (out / "converted").glob("*.mcap")
            read_human_mcap(written)
        elif command in ("ik", "retarget"):
            read_robot_h5(out / "clip.h5")
        elif command == "dataset":
            from adamorph.model.training_set import TrainingSet

            TrainingSet.load(out / "dataset")
        elif command == "metrics":
            json.loads((out / "metrics.json").read_text())
    except Exception as exc:  # noqa: BLE001 - reported as a problem
        problems.append(f"output unreadable after success: {exc}")
    return problems


def run_case(case, source: Path, command: str, args: list, out: Path) -> list[str]:
    before = snapshot(source)
    outcome = run_cli(args)
    TALLY[(command, "tried")] += 1
    if outcome.exit_code == 0 and may_succeed(case, command):
        TALLY[(command, "succeeded")] += 1
        problems = check_success(command, out)
    else:
        problems = clean_error_problems(outcome, [source] if case.names_file else [], case.expect)
        problems += [f"left behind: {item}" for item in leftovers(out)]
        if not problems:
            TALLY[(command, "clean")] += 1
    if snapshot(source) != before:
        problems.append("input file was modified")
    return problems


@pytest.mark.parametrize("kind", KINDS)
def test_corpus_gives_clean_errors(corpus, tmp_path, kind):
    directory, cases = corpus
    failures = []
    for case in (c for c in cases if c.kind == kind):
        source = directory / case.file
        for command, args in commands_for(case, source, tmp_path / "out").items():
            fresh_dir(tmp_path / "out")
            for problem in run_case(case, source, command, args, tmp_path / "out"):
                failures.append(f"{case.name} [{command}]: {problem}")
    KINDS_RUN.add(kind)
    assert not temp_files(directory)
    assert not failures, "\n".join(failures)


def test_corpus_is_big_enough(corpus):
    _, cases = corpus
    kinds = Counter(c.kind for c in cases)
    assert len(cases) >= 40
    assert kinds["bvh"] >= 20 and kinds["npz"] >= 15 and kinds["mcap"] >= 10 and kinds["model"] >= 5
    assert kinds["h5"] >= 5 and kinds["ckpt"] >= 5


def test_tally_covers_every_command(corpus, tmp_path):
    """After the corpus run: each command ran on every file it reads, every run ended in a clean
    error or a tolerated success, and each command refused at least one file cleanly (tolerated
    successes alone would leave its error path untested). The counts go to the JSON file
    ADAMORPH_RELIABILITY_TALLY names, if set."""
    if KINDS_RUN != set(KINDS):
        pytest.skip("needs test_corpus_gives_clean_errors for every kind in the same session")
    directory, cases = corpus
    expected = Counter(command for case in cases for command in commands_for(case, directory / case.file, tmp_path))
    table = {command: {what: TALLY[(command, what)] for what in ("tried", "clean", "succeeded")}
             for command in sorted(expected)}
    assert {command: counts["tried"] for command, counts in table.items()} == dict(expected)
    unaccounted = {command: counts for command, counts in table.items()
                   if counts["clean"] + counts["succeeded"] != counts["tried"]}
    assert not unaccounted, unaccounted
    never_refused = [command for command, counts in table.items() if counts["clean"] == 0]
    assert not never_refused, table
    target = os.environ.get("ADAMORPH_RELIABILITY_TALLY")
    if target:
        Path(target).write_text(json.dumps(table, indent=1, sort_keys=True))
