"""The unified model beside the teacher on held-out clips of a dataset, per robot.

    python benchmarks/model_quality.py CKPT --dataset DIR [--clips N] [--grounded] [--json OUT]

Takes the checkpoint's own validation split (whole content+style groups never trained on),
decodes every chosen clip end to end and scores model and teacher the same way
(``adamorph.validation``). Default: the model started from the teacher's first root pose and
not grounded (what the network itself predicts); ``--grounded`` runs the user's path instead
(``adamorph.retarget.retarget_clip``: the checkpoint's start prior and foot grounding).
Prints per-robot medians: root-speed and activity PCC (envelope and raw signals), joint RMSE
against the teacher, keypoint error, limit violations, skating, penetration.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from adamorph.model.checkpoint import load_checkpoint
from adamorph.scoring import score_trajectories
from adamorph.validation import FIGURES, load_labelled_clips, medians, score_model

COLUMNS = [("root_speed_pcc", "root PCC"), ("activity_pcc", "act PCC"), ("activity_pcc_raw", "act raw"),
           ("keypoint_error_mm", "kp mm"), ("foot_skate_mps", "skate"), ("penetration_mm", "pen mm"),
           ("limit_violations", "viol")]


PIN_FEET = False


def grounded_table(checkpoint, clips, robots) -> dict[str, dict[str, list]]:
    from adamorph.retarget import retarget_clip  # noqa: PLC0415

    table: dict[str, dict[str, list]] = {r: {} for r in robots}
    for item in clips:
        result = retarget_clip(item.clip, checkpoint, robots, pin_feet=PIN_FEET)
        scores = score_trajectories(item.clip, result.trajectories, item.clip_id, self_collision=False)
        for r in robots:
            for key in FIGURES:
                table[r].setdefault(f"model/{key}", []).append(scores[r].get(key, np.nan))
                table[r].setdefault(f"teacher/{key}", []).append(item.teacher_metrics[r].get(key, np.nan))
            error = result.trajectories[r].dof_pos - item.teacher[r].dof_pos
            table[r].setdefault("model/joint_rmse_rad", []).append(float(np.sqrt(np.mean(error ** 2))))
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint")
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--clips", type=int, default=0, help="validation clips to use, evenly spaced (0: all)")
    parser.add_argument("--robots", default="all")
    parser.add_argument("--grounded", action="store_true")
    parser.add_argument("--pin-feet", action="store_true", help="with --grounded: retarget's --pin-feet")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    global PIN_FEET
    PIN_FEET = args.pin_feet
    ckpt = load_checkpoint(args.checkpoint)
    robots = ckpt.robots if args.robots == "all" else args.robots.split(",")
    ids = ckpt.meta["split"]["validation"]
    labelled = [i for i in ids if (Path(args.dataset) / "clips" / f"{i}.h5").is_file()]
    if len(labelled) < len(ids):  # e.g. the held-out clips `adapt` labelled for a new robot
        print(f"{len(labelled)} of the {len(ids)} validation clips are labelled in {args.dataset}: scoring those")
        ids = labelled
    if args.clips:
        ids = ids[:: max(1, len(ids) // args.clips)][: args.clips]
    start = time.perf_counter()
    clips = load_labelled_clips(args.dataset, ids, robots)
    table = grounded_table(ckpt, clips, robots) if args.grounded else score_model(ckpt, clips, robots)
    result = medians(table)
    print(f"{ckpt.path} ({ckpt.meta['steps']} steps), {len(clips)} validation clips, "
          f"{'grounded (retarget path)' if args.grounded else 'teacher start, not grounded'}, "
          f"{time.perf_counter() - start:.0f} s")
    header = "robot".ljust(22) + "".join(f"{label:>18}" for _, label in COLUMNS) + f"{'joint RMSE':>12}"
    print(header)
    print(" " * 22 + "".join(f"{'model / teacher':>18}" for _ in COLUMNS))
    for r in robots + ["median"]:
        row = result[r] if r != "median" else {k: float(np.nanmedian([result[x][k] for x in robots]))
                                               for k in result[robots[0]]}
        cells = "".join(f"{row[f'model/{k}']:>9.3f}/{row[f'teacher/{k}']:<8.3f}" for k, _ in COLUMNS)
        print(r.ljust(22) + cells + f"{row['model/joint_rmse_rad']:>12.3f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump({"checkpoint": str(ckpt.path), "steps": ckpt.meta["steps"], "clips": ids,
                       "grounded": args.grounded, "medians": result,
                       "per_clip": {r: {k: list(map(float, v)) for k, v in row.items()} for r, row in table.items()}},
                      handle, indent=1)


if __name__ == "__main__":
    main()
