"""Clips/s of `dataset build` and `retarget FOLDER` on the process pool and on Ray, 1 and 2 workers.

    python benchmarks/scaling.py CORPUS [--clips 20] [--max-frames 200] [--robots unitree_g1,booster_t1]

Takes the first ``--clips`` BVH files of CORPUS (sorted by path) with at most ``--max-frames``
frames, and runs every command as a fresh process (start-up, robot loading and, with --ray, a
local Ray's start included) into its own folder: ``--workers N`` on the fork pool, then
``--workers N --ray`` (a local Ray with one CPU per core, N tasks in flight). Prints clips/s
= clips / wall time, the Ray start-up alone, and whether every mode wrote the same bytes.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from adamorph.dataset.build import find_sources

CLI = [sys.executable, "-m", "adamorph_cli.main"]


def bvh_frames(path: Path) -> int:
    with open(path) as handle:
        for line in handle:
            if line.startswith("Frames:"):
                return int(line.split()[1])
    return 0


def timed(args: list[str]) -> float:
    start = time.perf_counter()
    done = subprocess.run(args, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{done.stderr}")
    return seconds


def folder_bytes(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("corpus", type=Path)
    parser.add_argument("--clips", type=int, default=20)
    parser.add_argument("--max-frames", type=int, default=200)
    parser.add_argument("--robots", default="unitree_g1,booster_t1")
    args = parser.parse_args()

    chosen = [p for p in find_sources([args.corpus]) if p.suffix == ".bvh" and bvh_frames(p) <= args.max_frames]
    chosen = chosen[:args.clips]
    frames = sum(bvh_frames(p) for p in chosen)
    work = Path(tempfile.mkdtemp(prefix="adamorph-scaling-"))
    corpus = work / "clips"
    corpus.mkdir()
    for path in chosen:
        (corpus / path.name).symlink_to(path)
    print(f"{len(chosen)} clips, {frames} source frames, robots {args.robots}, in {work}")
    ray_start = timed([sys.executable, "-c", "import ray; ray.init(include_dashboard=False); ray.shutdown()"])
    print(f"Ray start-up and shut-down alone: {ray_start:.1f} s")
    timed([*CLI, "dataset", "build", str(corpus), "-o", str(work / "warm"), "--robots", args.robots,
           "--limit", "1", "--workers", "1"])  # fills numba's and the robot model caches
    jobs = {"dataset build": ["dataset", "build", str(corpus), "--robots", args.robots],
            "retarget FOLDER": ["retarget", str(corpus), "--robots", args.robots]}
    for job, command in jobs.items():
        outputs = {}
        for ray in (False, True):
            for workers in (1, 2):
                name = f"{job.split()[0]}-{'ray' if ray else 'pool'}{workers}"
                seconds = timed([*CLI, *command, "-o", str(work / name), "--workers", str(workers),
                                 *(["--ray"] if ray else [])])
                outputs[name] = folder_bytes(work / name)
                print(f"{job:16s} {'ray ' if ray else 'pool'} {workers} worker(s): {seconds:6.1f} s, "
                      f"{len(chosen) / seconds:5.2f} clips/s", flush=True)
        same = all(files == next(iter(outputs.values())) for files in outputs.values())
        print(f"{job}: every mode wrote the same bytes: {same}")


if __name__ == "__main__":
    main()
