"""Checkpoints: one ``.safetensors`` file, weights plus a JSON header.

The header's ``adamorph`` entry is a JSON object: format and version, the model config, the
feature statistics (standardisation), every robot with its joint names and ranges and its start
pose prior, the robot registry hash, the dataset's settings hash, the train/validation split, the
training steps and the git commit. safetensors never executes pickled code, so loading a file
from anywhere is safe. Written atomically (temp file + rename).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from adamorph.errors import InputError
from adamorph.model.training_set import FeatureStatistics
from adamorph.model.network import AdaMorph, ModelConfig

FORMAT = "adamorph-checkpoint"
FORMAT_VERSION = 1
SUFFIX = ".safetensors"
DEFAULT_NAME = "adamorph_small.safetensors"


class CheckpointError(InputError):
    """A checkpoint cannot be used: missing, damaged, or built for other robots."""


@dataclass
class Checkpoint:
    path: Path
    model: AdaMorph
    stats: FeatureStatistics
    meta: dict

    @property
    def robots(self) -> list[str]:
        return list(self.model.robot_names)

    @property
    def name(self) -> str:
        return self.path.stem

    @property
    def sha256(self) -> str:
        return self.meta.get("_sha256", "")

    @property
    def producer(self) -> str:
        """What outputs record as their producer: the checkpoint's name and content hash."""
        return f"adamorph-model {self.name} sha256:{self.sha256[:16]}"

    def robot_info(self, robot: str) -> dict:
        return self.meta["robots"][robot]


def default_checkpoint_path() -> Path:
    """The model shipped inside the package."""
    return Path(str(resources.files("adamorph.model").joinpath(f"default/{DEFAULT_NAME}")))


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).parent)
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def export_checkpoint(model: AdaMorph, stats: FeatureStatistics, info, path: str | Path, steps: int,
                      extra: dict | None = None) -> Path:
    """Write ``path`` (.safetensors added) from a model, its statistics and the run's ``RunInfo``
    (or any object with ``to_json()``); returns the path."""
    from safetensors.torch import save  # noqa: PLC0415

    path = Path(path)
    if path.suffix != SUFFIX:
        path = path.with_name(path.name + SUFFIX)
    run = info.to_json() if hasattr(info, "to_json") else dict(info)
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, **run, "robot_order": list(model.robot_names),
            "statistics": stats.to_json(), "steps": int(steps), "git_commit": git_commit(), **(extra or {})}
    tensors = {k: v.detach().contiguous().clone() for k, v in model.state_dict().items()}
    blob = save(tensors, metadata={"adamorph": json.dumps(meta)})
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(blob)
    tmp.replace(path)
    return path


def load_checkpoint(path: str | Path | None = None) -> Checkpoint:
    """A checkpoint file (default: the shipped model), as an eval-mode model on the CPU."""
    from safetensors import SafetensorError  # noqa: PLC0415
    from safetensors.torch import load  # noqa: PLC0415

    path = Path(path) if path is not None else default_checkpoint_path()
    try:
        blob = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such checkpoint file") from None
    except IsADirectoryError:
        raise CheckpointError(f"{path}: is a folder, not a checkpoint file") from None
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read the checkpoint ({exc.strerror or exc})") from None
    try:
        header_len = int.from_bytes(blob[:8], "little")
        header = json.loads(blob[8:8 + header_len])
        meta = json.loads(header["__metadata__"]["adamorph"])
        tensors = load(blob)
    except (SafetensorError, ValueError, KeyError, TypeError, UnicodeDecodeError, MemoryError):
        raise CheckpointError(f"{path}: not an adamorph checkpoint, or the file is truncated or damaged") from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an adamorph checkpoint")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {meta.get('format_version')}, this adamorph "
                              f"reads {FORMAT_VERSION}")
    meta["_sha256"] = hashlib.sha256(blob).hexdigest()
    try:
        cfg = ModelConfig.from_dict(meta["model"])
        robots = {r: len(meta["robots"][r]["joint_names"]) for r in meta["robot_order"]}
        model = AdaMorph(cfg, robots)
        model.load_state_dict(tensors, strict=True)
        stats = FeatureStatistics.from_json(meta["statistics"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: inconsistent adamorph checkpoint ({str(exc).splitlines()[0]})") from None
    return Checkpoint(path=path, model=model.eval(), stats=stats, meta=meta)


def check_robots(checkpoint: Checkpoint, wanted: list[str], registry: dict[str, tuple[tuple[str, ...], np.ndarray]]
                 ) -> None:
    """Refuse robots the checkpoint does not know, and robots whose joints (names or ranges)
    in the registry in use differ from those it was trained on. ``registry``: name ->
    (joint names, (N, 2) ranges) of the robot files in use."""
    unknown = [r for r in wanted if r not in checkpoint.robots]
    if unknown:
        raise CheckpointError(f"{checkpoint.path}: no robot {', '.join(unknown)} in this checkpoint "
                              f"(it knows: {', '.join(checkpoint.robots)})")
    for robot in wanted:
        if robot not in registry:
            raise CheckpointError(f"{checkpoint.path}: robot {robot} is not in the robot registry in use")
        names, ranges = registry[robot]
        info = checkpoint.robot_info(robot)
        if list(names) != list(info["joint_names"]):
            raise CheckpointError(f"{checkpoint.path}: built for another robot registry ({robot}'s joints differ "
                                  f"from robots/{robot}.toml's model); retrain or adapt the checkpoint")
        if "joint_range" in info and not np.allclose(np.asarray(info["joint_range"]), ranges, atol=1e-6):
            raise CheckpointError(f"{checkpoint.path}: built for another robot registry ({robot}'s joint ranges "
                                  f"differ); retrain or adapt the checkpoint")
