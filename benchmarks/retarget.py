"""End-to-end speed of `adamorph retarget` (the unified model) beside `adamorph ik` (the teacher).

    python benchmarks/retarget.py [--minutes 10] [--checkpoint CKPT] [--skip-ik-long]

Both commands run as fresh processes (start-up, robot loading and model loading included) on
the same human MCAP, for all robots, writing MCAP and HDF5. Inputs: the shipped short clips
(converted to MCAP first) and a long clip made of the shipped walk played forwards and
backwards until it lasts ``--minutes`` (continuous, so it is valid motion). Prints
robot-frames/s = frames x robots / wall time of each command, and the model / teacher ratio,
all measured in this run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from adamorph.io.mcap_human import write_human_mcap
from adamorph.motion.clip import HumanClip
from adamorph.motion.features import compute_features
from adamorph.motion.load import load_motion

DATA = Path(__file__).resolve().parents[1] / "examples" / "data"
CLI = [sys.executable, "-m", "adamorph_cli.main"]


def write_clip(clip: HumanClip, path: Path) -> Path:
    features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
    _, joints = clip.global_joints()
    write_human_mcap(path, clip, features, joints, {"source_file": clip.source_file, "fps": f"{clip.fps:g}"})
    return path


def long_clip(minutes: float) -> HumanClip:
    """The shipped walk, forwards then backwards, repeated to ``minutes`` (no jumps)."""
    walk = load_motion(DATA / "bandai_walk_normal.bvh")
    order = np.concatenate([np.arange(walk.num_frames), np.arange(walk.num_frames - 2, 0, -1)])
    frames = int(minutes * 60 * walk.fps)
    index = np.resize(order, frames)
    return HumanClip(name=f"walk_{minutes:g}min", fps=walk.fps, root_position=walk.root_position[index],
                     root_rotation=walk.root_rotation[index], local_rotations=walk.local_rotations[index],
                     betas=walk.betas, rest_offsets=walk.rest_offsets, body_model=walk.body_model,
                     source_file=walk.source_file, stature_m=walk.stature_m)


def timed(args: list[str]) -> float:
    start = time.perf_counter()
    done = subprocess.run([*CLI, *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--skip-ik-long", action="store_true", help="do not run the teacher on the long clip")
    args = parser.parse_args()
    model = ["--checkpoint", args.checkpoint] if args.checkpoint else []
    from adamorph.robots.registry import load_registry  # noqa: PLC0415

    robots = len(load_registry())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        inputs = [(write_clip(load_motion(p), tmp / f"{p.stem}.mcap"), load_motion(p).num_frames)
                  for p in sorted(DATA.glob("*.bvh"))]
        big = long_clip(args.minutes)
        inputs.append((write_clip(big, tmp / f"{big.name}.mcap"), big.num_frames))
        timed(["retarget", str(inputs[0][0]), "--robots", "all", *model, "-o", str(tmp / "warm.mcap")])  # caches
        print(f"{'input':34}{'frames':>8}{'retarget rf/s':>16}{'ik rf/s':>12}{'ratio':>8}")
        for path, frames in inputs:
            seconds = timed(["retarget", str(path), "--robots", "all", *model, "-o", str(tmp / "m.mcap"),
                             "--h5", str(tmp / "m.h5")])
            model_rate = frames * robots / seconds
            ik_rate = float("nan")
            if not (args.skip_ik_long and path.stem == big.name):
                ik_rate = frames * robots / timed(["ik", str(path), "--robots", "all", "-o", str(tmp / "t.mcap"),
                                                    "--h5", str(tmp / "t.h5")])
            print(f"{path.stem:34}{frames:>8}{model_rate:>16,.0f}{ik_rate:>12,.0f}{model_rate / ik_rate:>8.1f}")


if __name__ == "__main__":
    main()
