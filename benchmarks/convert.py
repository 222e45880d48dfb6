"""Conversion throughput on the Bandai Namco corpus: BVH -> MCAP and AMASS npz -> MCAP.

    python benchmarks/convert.py [--bvh-dir DIR] [--limit N] [--workers W] [--out-dir DIR]

BVH: every clip under DIR (default: the unpacked shared corpus) is converted to MCAP with the
library's `convert_files` and W worker processes, the code `adamorph convert DIR -o OUT` runs
(its final os.sync() included). Outputs go to a temporary folder under --out-dir (default: the
system temp folder, on disk here; a tmpfs such as /dev/shm measures the conversion without the
disk, whose write-back makes back-to-back runs on this VM vary by up to 20 %). AMASS: the same clips, first written as SMPL-H AMASS npz files (at 120 Hz, as
AMASS ships most sets, so the 120 -> 30 Hz SLERP resample is on the clock), then converted.
Prints input frames per second for both, measured in this one run.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import tempfile
import time
from pathlib import Path

import numpy as np

from adamorph.convert import convert_files
from adamorph.motion.amass import clip_to_amass_arrays
from adamorph.motion.load import find_motion_files, load_motion
from adamorph.motion.resample import resample_clip

DEFAULT_DIRS = [Path("/work/data/Bandai-Namco-Research-Motiondataset-1/data"),
                Path("/work/data/Bandai-Namco-Research-Motiondataset-2/data")]


def timed_convert(sources: list[Path], out_dir: Path, workers: int, frames_in: int) -> float:
    start = time.perf_counter()
    report = convert_files(sources, out_dir, workers=workers)
    elapsed = time.perf_counter() - start
    assert not report.failed, report.failed[:3]
    return frames_in / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bvh-dir", type=Path, nargs="*", default=[d for d in DEFAULT_DIRS if d.exists()])
    parser.add_argument("--limit", type=int, default=0, help="use only the first N clips (0: all)")
    parser.add_argument("--workers", type=int, default=mp.cpu_count())
    parser.add_argument("--out-dir", type=Path, default=None, help="where the temporary output folder goes")
    args = parser.parse_args()
    sources = find_motion_files(args.bvh_dir)
    sources = [s for s in sources if s.suffix.lower() == ".bvh"]
    if args.limit:
        sources = sources[: args.limit]
    if not sources:
        raise SystemExit("no BVH files found; unpack the shared corpus or pass --bvh-dir")
    frames = sum(int(s.read_text().split("Frames:", 1)[1].split(maxsplit=1)[0]) for s in sources)
    with tempfile.TemporaryDirectory(dir=args.out_dir) as tmp:
        tmp = Path(tmp)
        (tmp / "bvh").mkdir()
        bvh_rate = timed_convert(sources, tmp / "bvh", args.workers, frames)
        print(f"BVH -> MCAP:   {len(sources)} clips, {frames:,} frames, {args.workers} processes: "
              f"{bvh_rate:,.0f} frames/s")
        (tmp / "npz").mkdir()
        (tmp / "amass").mkdir()
        npz_frames = 0
        for source in sources:
            clip = resample_clip(load_motion(source), 120.0)
            np.savez(tmp / "npz" / f"{source.stem}.npz", **clip_to_amass_arrays(clip, "smplh"))
            npz_frames += clip.num_frames
        npz = sorted((tmp / "npz").glob("*.npz"))
        amass_rate = timed_convert(npz, tmp / "amass", args.workers, npz_frames)
        print(f"AMASS -> MCAP: {len(npz)} clips, {npz_frames:,} frames at 120 Hz (-> 30 Hz), "
              f"{args.workers} processes: {amass_rate:,.0f} input frames/s")


if __name__ == "__main__":
    main()
