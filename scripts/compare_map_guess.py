#!/usr/bin/env python
"""Compare the body map that ``adamorph robots add`` guesses with hand-checked robot files.

For each robot file, the guess runs on the file's own compiled model and every [map.*] entry
and foot whose body differs (or that only one side has) is counted:

    python scripts/compare_map_guess.py                       # every registered robot (robots/*.toml)
    python scripts/compare_map_guess.py /work/newrobots/robots/icub.toml --markdown

A file whose model does not load is reported and skipped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from adamorph.errors import InputError
from adamorph.robots.map_guess import guess_body_map
from adamorph.robots.registry import load_robot_file, robot_files



def map_differences(path: Path) -> tuple[int, list[str], list[str]]:
    """(hand-checked map entries, differing map entries, differing feet) for one robot file."""
    robot = load_robot_file(path)
    checked = {t.smpl_joint: t.body for t in robot.spec.body_map}
    checked_feet = {f.side: f.body for f in robot.spec.feet}
    guess, feet = guess_body_map(robot.model, robot.tree)
    differ = [f"{j}: {guess.get(j)} (file: {checked.get(j)})" for j in sorted(set(checked) | set(guess))
              if guess.get(j) != checked.get(j)]
    differ_feet = [f"{s}: {feet[s]} (file: {checked_feet[s]})" for s in ("left", "right") if feet[s] != checked_feet[s]]
    return len(checked), differ, differ_feet


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", type=Path)
    parser.add_argument("--markdown", action="store_true", help="one table row per robot")
    args = parser.parse_args(argv)
    files = args.files or robot_files()
    total = 0
    for path in files:
        try:
            entries, differ, differ_feet = map_differences(path)
        except InputError as exc:
            print(f"{path.stem}: skipped ({exc})")
            continue
        total += len(differ)
        if args.markdown:
            print(f"| {path.stem} | {entries} | {len(differ)} | {len(differ_feet)} | {'; '.join(differ)} |")
        else:
            print(f"{path.stem:24s} entries {entries:2d}  differ {len(differ):2d}  feet {len(differ_feet)}  "
                  + "; ".join(differ))
    print(f"total differing map entries: {total}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
