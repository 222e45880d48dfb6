#!/usr/bin/env python
"""Long fuzz runs of the BVH, npz and MCAP readers, and a clean-corpus conversion run.

Fuzz mode (the default): the same targets and mutations as tests/reliability/test_fuzz.py, with
many more examples and a fresh random seed each run (hypothesis shrinks any failure to a small
input and prints it, with the seed to replay it):

    /work/venv/bin/python scripts/fuzz_long.py                      # 5,000 examples per reader
    /work/venv/bin/python scripts/fuzz_long.py --examples 50000 --target bvh
    /work/venv/bin/python scripts/fuzz_long.py --seed 1234          # replay a reported run

Every example must load (with finite values) or fail with an ``InputError`` subclass; the run
prints per reader how many examples loaded and how many gave the clean error, and exits 1 on
the first crash.

Corpus mode: run ``adamorph convert DIR -o OUT`` in a subprocess over whole folders of real
captures and report how many clips converted, how many failed cleanly, and whether the process
crashed (a traceback or an exit code other than 0/2):

    /work/venv/bin/python scripts/fuzz_long.py --corpus \\
        /work/data/Bandai-Namco-Research-Motiondataset-1/data \\
        /work/data/Bandai-Namco-Research-Motiondataset-2/data --out /tmp/corpus_run
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
import traceback
import warnings
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "reliability"))
sys.path.insert(0, str(ROOT))


def fuzz(target: str, examples: int, seed: int | None) -> bool:
    from fuzz_targets import TARGETS
    from hypothesis import HealthCheck, given, seed as hypothesis_seed, settings

    check, strategy = TARGETS[target]
    outcomes: Counter = Counter()

    @settings(max_examples=examples, deadline=None, database=None, print_blob=True,
              suppress_health_check=list(HealthCheck))
    @given(strategy())
    def run(data: bytes) -> None:
        outcomes[check(data)] += 1

    if seed is not None:
        run = hypothesis_seed(seed)(run)
    start = time.perf_counter()
    warnings.filterwarnings("ignore", message="Generating overly large repr")
    try:
        run()
    except Exception as exc:  # noqa: BLE001 - hypothesis has printed the shrunk example
        print(f"{target}: CRASH after {sum(outcomes.values())} examples: {type(exc).__name__}: {exc}"[:2000])
        for error in getattr(exc, "exceptions", [exc]):
            lines = traceback.format_exception(error)
            print("".join(line if len(line) < 400 else line[:400] + "...\n" for line in lines[-12:]))
        return False
    seconds = time.perf_counter() - start
    summary = ", ".join(f"{k}: {v}" for k, v in sorted(outcomes.items()))
    print(f"{target}: {sum(outcomes.values())} examples in {seconds:.0f} s, no crash ({summary})")
    return True


def corpus_run(folders: list[Path], out: Path, keep: bool) -> bool:
    """`adamorph convert` over whole folders: count converted clips, clean failures, crashes."""
    sources = sorted(p for folder in folders for p in folder.rglob("*") if p.suffix.lower() in (".bvh", ".npz"))
    shutil.rmtree(out, ignore_errors=True)
    adamorph = Path(sys.executable).with_name("adamorph")
    command = [str(adamorph)] if adamorph.exists() else [sys.executable, "-m", "adamorph_cli.main"]
    start = time.perf_counter()
    done = subprocess.run(command + ["convert", *map(str, folders), "-o", str(out)], capture_output=True, text=True)
    seconds = time.perf_counter() - start
    converted = len(list(out.rglob("*.mcap"))) if out.exists() else 0
    errors = [line for line in done.stderr.splitlines() if line.startswith("adamorph: error: ")]
    crashed = done.returncode not in (0, 2) or "Traceback" in done.stderr
    temp = sorted(str(p) for p in out.rglob(".*.tmp*")) if out.exists() else []
    print(f"corpus: {len(sources)} clips in {len(folders)} folder(s), {seconds:.0f} s: {converted} converted, "
          f"{len(errors)} clean errors, exit code {done.returncode}, "
          f"{'CRASHED' if crashed else 'no crash'}, {len(temp)} temp files left")
    for line in errors[:20]:
        print("  " + line)
    if crashed:
        print(done.stderr[-4000:])
    if not keep:
        shutil.rmtree(out, ignore_errors=True)
    return not crashed and not temp and converted + len(errors) == len(sources)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--target", choices=["bvh", "npz", "mcap", "all"], default="all")
    parser.add_argument("--examples", type=int, default=5000, help="examples per reader (default 5000)")
    parser.add_argument("--seed", type=int, help="hypothesis seed (default: random)")
    parser.add_argument("--corpus", nargs="+", type=Path, metavar="DIR", help="corpus mode: folders of captures")
    parser.add_argument("--out", type=Path, default=Path("/tmp/adamorph_corpus_run"), help="corpus mode output")
    parser.add_argument("--keep", action="store_true", help="corpus mode: keep the converted files")
    args = parser.parse_args(argv)
    if args.corpus:
        return 0 if corpus_run(args.corpus, args.out, args.keep) else 1
    targets = ["bvh", "npz", "mcap"] if args.target == "all" else [args.target]
    results = [fuzz(t, args.examples, args.seed) for t in targets]
    return 0 if all(results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
