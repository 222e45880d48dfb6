"""Streaming latency: one `Retargeter.step` for all robots, p50 / p99 after warm-up.

    python benchmarks/latency.py [--checkpoint CKPT] [--frames 600] [--no-ground] [--threads N] [--robots LIST]

Feeds the shipped walk frame by frame (as a teleoperation loop would) and times every step
after the first 30 (warm-up: allocations, the attention cache filling up).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from adamorph.motion.load import load_motion
from adamorph.retarget import Retargeter

WALK = Path(__file__).resolve().parents[1] / "examples" / "data" / "bandai_walk_normal.bvh"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--no-ground", action="store_true")
    parser.add_argument("--robots", default="all", help="'all' (the checkpoint's) or a comma list")
    args = parser.parse_args()
    if args.threads:
        import torch  # noqa: PLC0415

        torch.set_num_threads(args.threads)
    clip = load_motion(WALK)
    streamer = Retargeter(args.robots, clip.betas, clip.fps, args.checkpoint, ground=not args.no_ground,
                          stature_m=clip.stature_m)
    times = []
    for k in range(args.frames):
        t = k % clip.num_frames
        tick = time.perf_counter()
        streamer.step(clip.root_position[t], clip.root_rotation[t], clip.local_rotations[t])
        times.append(time.perf_counter() - tick)
    ms = np.array(times[30:]) * 1000
    print(f"{len(streamer.robots)} robots, {len(ms)} steps after warm-up"
          f"{' (no grounding)' if args.no_ground else ''}: p50 {np.percentile(ms, 50):.2f} ms, "
          f"p99 {np.percentile(ms, 99):.2f} ms, max {ms.max():.2f} ms")


if __name__ == "__main__":
    main()
