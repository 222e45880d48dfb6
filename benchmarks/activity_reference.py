"""How much of the activity PCC a smooth retarget can reach: the teacher's activity PCC next to
the human's own motion, smoothed, scored against the human.

The human side of the activity PCC holds the capture's frame-to-frame variation (marker noise,
impact spikes at foot strikes). A retarget with smoothness terms cannot reproduce it. The
reference below copies the human's joint rotations *exactly* and smooths them in time by a
Gaussian of sigma frames. It then scores them like a retarget (same joints, same envelope).
No retarget that smooths as much can beat that.

Usage:
  python benchmarks/activity_reference.py CLIP.bvh [CLIP.bvh ...] [--robots all] [--list FILE --root DIR]

``--list`` reads clip paths (relative to ``--root``), one per line. The first half of the list and
the second are reported separately when ``--split`` is given (e.g. 12 walks, then 12 runs).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from adamorph.metrics import evaluate, smoothed_human_activity_pcc
from adamorph.motion.load import load_motion
from adamorph.robots.registry import get_robot, load_registry
from adamorph.teacher import TeacherSolver, build_targets

SIGMAS = (0.5, 1.0, 1.5, 2.0)  # frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("clips", nargs="*", type=Path)
    parser.add_argument("--list", type=Path, help="file with one clip path per line")
    parser.add_argument("--root", type=Path, default=Path("."), help="folder the --list paths are relative to")
    parser.add_argument("--robots", default="all", help="comma-separated names, or all")
    parser.add_argument("--split", action="store_true", help="report the two halves of the clip list separately")
    parser.add_argument("--no-teacher", action="store_true", help="only the references (fast)")
    args = parser.parse_args()
    paths = list(args.clips)
    if args.list:
        paths += [args.root / line.strip() for line in args.list.read_text().splitlines() if line.strip()]
    if not paths:
        parser.error("give clips or --list")
    names = sorted(load_registry()) if args.robots == "all" else args.robots.split(",")
    clips = [load_motion(p) for p in tqdm(paths, desc="loading clips", leave=False)]
    # robot -> rows of [teacher, reference at each sigma], one row per clip
    table: dict[str, list[list[float]]] = {}
    for name in tqdm(names, desc="robots"):
        robot = get_robot(name)
        rows = []
        for clip in clips:
            teacher = float("nan")
            if not args.no_teacher:
                targets = build_targets(clip, robot)
                traj = TeacherSolver(robot).solve(targets)
                teacher = evaluate(clip, robot, traj, targets.planted_points(), check_self_collision=False)["activity_pcc"]
            rows.append([teacher] + [smoothed_human_activity_pcc(clip, robot, s) for s in SIGMAS])
        table[name] = rows
    halves = [("all clips", slice(None))]
    if args.split:
        half = len(clips) // 2
        halves = [(f"clips 1-{half}", slice(0, half)), (f"clips {half + 1}-{len(clips)}", slice(half, None))]
    header = "teacher  " + "  ".join(f"ref {s:g}f" for s in SIGMAS)
    for label, part in halves:
        print(f"\nactivity PCC, median over {label} (ref s f: the human's own motion smoothed by sigma = s frames)")
        print(f"{'robot':24s} {header}")
        for name, rows in table.items():
            med = np.nanmedian(np.array(rows)[part], axis=0)
            print(f"{name:24s} {med[0]:7.3f}  " + "  ".join(f"{v:7.3f}" for v in med[1:]))


if __name__ == "__main__":
    main()
