"""``adamorph adapt``: a new robot in a trained checkpoint, in minutes, without retraining.

    corpus clips of the checkpoint's training split (a subset) --teacher--> labels for the new robot
    --train its prompt bank + output head only (``model.extend``)--> NEW_CKPT = old robots unchanged + new

The labelling uses the dataset build (resumable, one process per core) into WORK/train and
WORK/validation (validation clips come from the checkpoint's own held-out split, so the new
robot is scored on motion the shared model never saw); the training run lives in WORK/run and
resumes exactly with ``resume``. The new checkpoint is written atomically.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from adamorph.dataset.build import build_dataset, clip_ids, find_sources
from adamorph.dataset.format import INDEX_FILE
from adamorph.errors import InputError
from adamorph.model.checkpoint import Checkpoint, export_checkpoint
from adamorph.model.training_set import TrainingSet
from adamorph.model.train import TrainConfig, Trainer
from adamorph.robots.registry import get_robot, registry_hash


@dataclass(frozen=True)
class AdaptSettings:
    train_clips: int = 600
    validation_clips: int = 24
    steps: int = 800
    batch: int = 64
    lr: float = 3e-3
    workers: int | None = None


def corpus_sources(checkpoint: Checkpoint, corpus: list[Path] | None) -> list[Path]:
    """Clip files to label: ``corpus`` (files / folders), else the sources listed in the index
    of the dataset the checkpoint was trained on, if that folder is still there."""
    if corpus:
        return find_sources(corpus)
    index = Path(checkpoint.meta.get("dataset", "")) / INDEX_FILE
    if not index.is_file():
        raise InputError(f"{checkpoint.path}: its training dataset ({checkpoint.meta.get('dataset')}) is not here; "
                         f"give the motion corpus with --corpus")
    return [Path(c["source"]) for c in json.loads(index.read_text())["clips"] if Path(c["source"]).is_file()]


def choose_clips(sources: list[Path], checkpoint: Checkpoint, settings: AdaptSettings) -> tuple[list[Path], list[Path]]:
    """Evenly spaced clips of the checkpoint's training split, and of its validation split."""
    ids = dict(zip(clip_ids(sources), sources))
    split = checkpoint.meta.get("split", {})

    def pick(names: list[str], count: int) -> list[Path]:
        present = [ids[n] for n in names if n in ids]
        if count <= 0 or not present:
            return []
        return [present[int(k)] for k in np.unique(np.linspace(0, len(present) - 1, min(count, len(present))).round())]

    train = pick(split.get("train", []), settings.train_clips)
    if not train:
        raise InputError(f"{checkpoint.path}: none of the corpus clips is in the checkpoint's training split "
                         f"(is --corpus the corpus it was trained on?)")
    return train, pick(split.get("validation", []), settings.validation_clips)


def check_adaptable(robot: str, checkpoint: Checkpoint, replace_robot: bool = False):
    """The robot's model, after refusing what cannot be adapted: an unknown or broken robot file,
    a robot the checkpoint has (unless ``replace_robot``), kept robots whose joints changed."""
    model = get_robot(robot)  # a bad robot file is its own one-line error
    if robot in checkpoint.robots and not replace_robot:
        raise InputError(f"{checkpoint.path}: already has robot {robot} (pass --replace to train it again)")
    from adamorph.retarget import resolve_model_robots  # noqa: PLC0415 - checks the kept robots' joints

    kept = [r for r in checkpoint.robots if r != robot]
    if kept:
        resolve_model_robots(checkpoint, kept)
    return model


def adapt_robot(robot: str, checkpoint: Checkpoint, output: Path, work: Path, corpus: list[Path] | None = None,
                settings: AdaptSettings = AdaptSettings(), replace_robot: bool = False, resume: bool = False,
                on_label: Callable[[str, int, int], None] | None = None,
                on_step: Callable[[int, dict], None] | None = None) -> tuple[Path, Trainer]:
    """Label, train the new robot's prompt and head, write ``output``; returns it and the trainer."""
    model = check_adaptable(robot, checkpoint, replace_robot)
    if not resume and (work / "run" / "state.pt").exists():
        raise InputError(f"{work}: holds an adaptation run already; pass --resume to continue it")
    train_sources, val_sources = choose_clips(corpus_sources(checkpoint, corpus), checkpoint, settings)
    for name, sources in (("train", train_sources), ("validation", val_sources)):
        if sources:
            report = build_dataset(sources, work / name, [robot], workers=settings.workers,
                                   progress=(lambda c, d, t, n=name: on_label(n, d, t)) if on_label else None)
            if not (report.built or report.kept):
                raise InputError(f"{work / name}: no clip could be labelled for {robot}")
    data = TrainingSet.load(work / "train", robots=[robot])
    tcfg = TrainConfig(steps=settings.steps, batch=settings.batch, lr=settings.lr, warmup=min(50, settings.steps // 10),
                       window=checkpoint.meta.get("train", {}).get("window", 64), validate_every=10**9,
                       checkpoint_every=100, lambda_ramp=0.0,
                       lambda_max=checkpoint.meta.get("train", {}).get("lambda_max", 1.0))
    trainer = Trainer(data, work / "run", train_config=tcfg, registry_hash=registry_hash([*checkpoint.robots, robot]), base=checkpoint,
                      replace_robots=replace_robot)
    if resume:
        trainer.resume()
    trainer.run(on_step=on_step)
    info = trainer.info
    # The checkpoint keeps naming the corpus dataset it was trained on (the next `adapt` finds its
    # clips, both splits, there), not this robot's label folder.
    info = replace(info, dataset=checkpoint.meta.get("dataset", info.dataset),
                   dataset_settings_hash=checkpoint.meta.get("dataset_settings_hash", info.dataset_settings_hash),
                   split={**info.split, f"adaptation_validation/{robot}": [p.stem for p in val_sources]})
    path = export_checkpoint(trainer.model, trainer.stats, info, output, steps=int(checkpoint.meta.get("steps", 0)),
                             extra={"train": checkpoint.meta.get("train", {}), "adapted": {**checkpoint.meta.get("adapted", {}),
                                                robot: {"steps": trainer.step, "clips": len(train_sources), "labels": str(work / "train"),
                                                        "dof": model.dof, "settings": settings.__dict__}}})
    return path, trainer
