"""Read any human input (convert's MCAP, BVH, AMASS npz) and label it with teacher robot motion."""

from __future__ import annotations

import json
from pathlib import Path

from adamorph.metrics import evaluate
from adamorph.motion.clip import HumanClip
from adamorph.motion.load import LoadOptions, load_motion
from adamorph.robots.registry import get_robot, registry_hash
from adamorph.teacher.batch import TeacherResult


def load_human(path: Path, options: LoadOptions = LoadOptions()) -> HumanClip:
    """A HumanClip from an MCAP written by ``convert`` or straight from a BVH / npz file."""
    if path.suffix.lower() == ".mcap":
        from adamorph.io.mcap_human import read_human_mcap  # noqa: PLC0415

        return read_human_mcap(path)[0]
    return load_motion(path, options)


def metrics_table(clip: HumanClip, results: dict[str, TeacherResult]) -> dict[str, dict[str, float]]:
    table = {}
    for name, result in results.items():
        row = evaluate(clip, get_robot(name), result.trajectory, result.targets.planted_points())
        row["robot_frames_per_s"] = clip.num_frames / result.seconds if result.seconds > 0 else float("nan")
        table[name] = row
    return table


def output_attributes(source: Path, table: dict[str, dict[str, float]]) -> dict[str, str]:
    return {"source_file": str(source), "producer": "teacher", "registry_hash": registry_hash(),
            "metrics_json": json.dumps(table)}
