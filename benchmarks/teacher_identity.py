"""Does a change to the teacher keep its output? `adamorph ik` on every shipped clip for every robot.

    python benchmarks/teacher_identity.py write OUT_DIR          # one HDF5 per clip (the real CLI)
    python benchmarks/teacher_identity.py compare REF_DIR NEW_DIR  # max |difference| of every array
    python benchmarks/teacher_identity.py fixture                  # the small reference pytest checks

Run ``write`` before a change and again after, into another folder, then ``compare`` the two.
``compare`` prints each dataset's largest absolute difference and exits 1 where any exceeds
--tolerance (default 1e-9) or where the files hold different datasets or shapes.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np

REPO = Path(__file__).resolve().parents[1]
CLIPS = sorted((REPO / "examples/data").glob("*.bvh"))
# tests/teacher/test_teacher_reference.py: short shipped clips, robots with different trees
# (G1: no joint outside the solve; G1 with hands: fingers held out of it; TALOS: most bodies).
FIXTURE = REPO / "tests/teacher/data/teacher_reference.npz"
FIXTURE_CLIPS = ("bandai_run_normal", "bandai_bye_normal")
FIXTURE_ROBOTS = ("unitree_g1", "unitree_g1_with_hands", "pal_talos")


def write(out_dir: Path, workers: int | None) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    for clip in CLIPS:
        target = out_dir / f"{clip.stem}.h5"
        command = [sys.executable, "-m", "adamorph_cli.main", "ik", str(clip), "--robots", "all", "--h5", str(target)]
        if workers:
            command += ["--workers", str(workers)]
        start = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": str(REPO)})
        print(f"{clip.stem}: {time.perf_counter() - start:.1f} s -> {target}")


def numba_target_cpu() -> str:
    """The CPU numba compiles for: NUMBA_CPU_NAME, else the host's."""
    import llvmlite.binding  # noqa: PLC0415
    import numba  # noqa: PLC0415

    return numba.config.CPU_NAME or llvmlite.binding.get_host_cpu_name()


def write_fixture(path: Path) -> None:
    """root_pos, root_quat_wxyz, dof_pos of every FIXTURE_ROBOTS x FIXTURE_CLIPS solve, plus the CPU
    that produced them (the reassociated float32 kernels round differently on other SIMD widths)."""
    from adamorph.motion.load import load_motion  # noqa: PLC0415
    from adamorph.robots.registry import get_robot  # noqa: PLC0415
    from adamorph.teacher import retarget_with_teacher  # noqa: PLC0415

    arrays: dict[str, np.ndarray] = {"cpu": np.array(numba_target_cpu())}
    for clip_name in FIXTURE_CLIPS:
        clip = load_motion(REPO / "examples/data" / f"{clip_name}.bvh")
        for robot_name in FIXTURE_ROBOTS:
            trajectory = retarget_with_teacher(clip, get_robot(robot_name))
            for field in ("root_pos", "root_quat_wxyz", "dof_pos"):
                arrays[f"{clip_name}/{robot_name}/{field}"] = getattr(trajectory, field)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KB)")


def _datasets(path: Path) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as h5:
        h5.visititems(lambda name, item: arrays.__setitem__(name, item[()]) if isinstance(item, h5py.Dataset) else None)
    return arrays


def compare(reference: Path, new: Path, tolerance: float) -> int:
    worst, failures = 0.0, []
    for ref_file in sorted(reference.glob("*.h5")):
        ref, got = _datasets(ref_file), _datasets(new / ref_file.name)
        if ref.keys() != got.keys():
            failures.append(f"{ref_file.name}: datasets differ: {sorted(ref.keys() ^ got.keys())}")
            continue
        for name in sorted(ref):
            a, b = ref[name], got[name]
            if a.shape != b.shape or a.dtype != b.dtype:
                failures.append(f"{ref_file.name}:{name}: {a.shape} {a.dtype} vs {b.shape} {b.dtype}")
                continue
            if a.dtype.kind not in "fiub":
                if not np.array_equal(a, b):
                    failures.append(f"{ref_file.name}:{name}: differs")
                continue
            diff = float(np.max(np.abs(a.astype(float) - b.astype(float)))) if a.size else 0.0
            worst = max(worst, diff)
            print(f"{ref_file.name}:{name}: max |diff| {diff:.3g}")
            if not diff <= tolerance:
                failures.append(f"{ref_file.name}:{name}: max |diff| {diff:.3g} > {tolerance:g}")
    print(f"largest difference over all arrays: {worst:.3g}")
    for line in failures:
        print("FAIL", line)
    return 1 if failures else 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="mode", required=True)
    w = sub.add_parser("write")
    w.add_argument("out_dir", type=Path)
    w.add_argument("--workers", type=int, default=None)
    c = sub.add_parser("compare")
    c.add_argument("reference", type=Path)
    c.add_argument("new", type=Path)
    c.add_argument("--tolerance", type=float, default=1e-9)
    f = sub.add_parser("fixture")
    f.add_argument("path", type=Path, nargs="?", default=FIXTURE)
    args = parser.parse_args()
    if args.mode == "write":
        write(args.out_dir, args.workers)
    elif args.mode == "fixture":
        write_fixture(args.path)
    else:
        sys.exit(compare(args.reference, args.new, args.tolerance))


if __name__ == "__main__":
    main()
