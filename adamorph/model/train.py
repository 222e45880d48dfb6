"""Training loop (paper, Method E and Implementation Details).

Every optimizer step is a batch of ONE robot, cycling through the robots (round-robin). The loss
is L_inst + lambda(s) (L_rot + L_traj) with lambda ramping linearly from 0; the teacher-forcing
ratio decays linearly over the run. AdamW, linear warm-up then cosine decay.

A run folder holds ``state.pt`` (everything ``--resume`` needs: weights, optimizer, scheduler,
the window sampler's and torch's RNG states, the step, the history; written atomically every
``checkpoint_every`` steps), ``model.safetensors`` + ``model.json`` (the exported checkpoint,
see ``checkpoint``), ``history.json`` and ``curves.png``. A resumed run draws the same windows
and dropout masks as an uninterrupted one, so it ends with the same weights.

Data parallel: under ``torchrun`` every rank draws the same global batch and takes its own
contiguous slice; DistributedDataParallel averages the gradients (gloo on CPU, NCCL on GPUs).
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from adamorph.model import losses
from adamorph.model.checkpoint import export_checkpoint
from adamorph.model.training_set import FeatureStatistics, TrainingSet, WindowSampler, split_clips, start_priors
from adamorph.model.network import AdaMorph, ModelConfig, config_from_dict, load_config, read_config_file

STATE_FILE = "state.pt"


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 6000
    window: int = 64  # frames per training window
    batch: int = 64  # windows per step (global, over all ranks)
    lr: float = 1e-3
    warmup: int = 300  # steps of linear warm-up
    weight_decay: float = 0.01
    lambda_max: float = 1.0  # weight of L_rot + L_traj at the end of its ramp
    lambda_ramp: float = 0.3  # fraction of the run over which lambda ramps up
    grad_clip: float = 1.0
    validation_fraction: float = 0.05  # content+style groups held out
    validate_every: int = 500
    checkpoint_every: int = 100
    seed: int = 0

    @classmethod
    def from_dict(cls, values: dict) -> TrainConfig:
        return config_from_dict(cls, values, "training")


def load_train_config(name_or_path: str) -> TrainConfig:
    """The TrainConfig of a shipped config by name or of a TOML file."""
    return TrainConfig.from_dict(read_config_file(name_or_path).get("train", {}))


def lr_factor(step: int, warmup: int, total: int) -> float:
    """Linear warm-up to 1, then cosine decay to 0 at ``total``."""
    if step < warmup:
        return (step + 1) / warmup
    progress = (step - warmup) / max(1, total - warmup)
    return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


class Standardizer:
    """Moves arrays between physical units and the network's standardised space (torch)."""

    def __init__(self, stats: FeatureStatistics) -> None:
        self.stats = stats
        t = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
        self.x_mean, self.x_std = t(stats.x_mean), t(stats.x_std)
        self.y_mean = {r: t(v) for r, v in stats.y_mean.items()}
        self.y_std = {r: t(v) for r, v in stats.y_std.items()}

    def x(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.x_mean) / self.x_std

    def y(self, y: torch.Tensor, robot: str) -> torch.Tensor:
        return (y - self.y_mean[robot]) / self.y_std[robot]

    def y_physical(self, y: torch.Tensor, robot: str) -> torch.Tensor:
        return y * self.y_std[robot] + self.y_mean[robot]


def window_losses(model: torch.nn.Module, standardizer: Standardizer, batch: dict[str, np.ndarray], robot: str,
                  fps: float, weight: float, forcing: np.ndarray) -> dict[str, torch.Tensor]:
    """All loss terms of one robot's batch; ``total`` = L_inst + weight * (L_rot + L_traj)."""
    x = standardizer.x(torch.from_numpy(batch["x"]))
    target = standardizer.y(torch.from_numpy(batch["y"]), robot)
    mask = torch.from_numpy(batch["mask"])
    pred = model(x, torch.from_numpy(batch["betas"]), [robot])[0]
    out = {"inst": losses.instantaneous_loss(pred, target, mask)}
    physical = standardizer.y_physical(pred, robot)
    gt_pos, gt_rot = torch.from_numpy(batch["root_pos"]), torch.from_numpy(batch["root_rot"])
    positions, rotations = losses.integrate_root(physical[..., 0:3], physical[..., 3:6], gt_pos[:, 0], gt_rot[:, 0],
                                                 1.0 / fps, gt_rot, torch.from_numpy(forcing))
    out["rot"] = losses.rotation_consistency_loss(rotations, gt_rot, mask)
    out["traj"] = losses.trajectory_consistency_loss(positions, gt_pos, mask)
    out["total"] = out["inst"] + weight * (out["rot"] + out["traj"])
    return out


@dataclass
class RunInfo:
    """What a run records about itself (saved in state.pt and the exported checkpoint)."""

    model: ModelConfig
    train: TrainConfig
    dataset: str
    dataset_settings_hash: str
    registry_hash: str
    robots: dict[str, dict]  # name -> {"joint_names": [...], "joint_range": [[lo, hi], ...]}
    split: dict[str, list[str]]  # "train" / "validation" clip ids

    def to_json(self) -> dict:
        return {"model": self.model.to_dict(), "train": asdict(self.train), "dataset": self.dataset,
                "dataset_settings_hash": self.dataset_settings_hash, "registry_hash": self.registry_hash,
                "robots": self.robots, "split": self.split}


def _rank_world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def _atomic_torch_save(obj: object, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as handle:
        handle.write(buffer.getvalue())
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


class Trainer:
    """One training run in ``run_dir`` over a loaded ``TrainingSet``."""

    def __init__(self, data: TrainingSet, run_dir: str | Path, model_config: ModelConfig | str = "small",
                 train_config: TrainConfig | None = None, registry_hash: str = "",
                 dataset_settings_hash: str = "", base=None, replace_robots: bool = False) -> None:
        """``base`` (a ``checkpoint.Checkpoint``): adapt it instead, training only the prompt
        banks and heads of ``data``'s robots on all of ``data``'s clips (``model.extend``)."""
        self.data = data
        self.run_dir = Path(run_dir)
        self.rank, self.world = _rank_world()
        cfg = load_config(model_config) if isinstance(model_config, str) else model_config
        tcfg = train_config or (load_train_config(model_config) if isinstance(model_config, str) else TrainConfig())
        if tcfg.batch % self.world:
            raise ValueError(f"batch {tcfg.batch} does not split evenly over {self.world} processes")
        cfg = base.model.cfg if base is not None else replace(cfg, betas_dim=int(data.betas.shape[1]))
        if base is None:
            train_clips, val_clips = split_clips(data.clip_ids, tcfg.validation_fraction, tcfg.seed)
        else:  # the clips were chosen from the base's training split already
            train_clips, val_clips = list(range(len(data.clip_ids))), []
        self.train_clips, self.val_clips = train_clips, val_clips
        self.stats = FeatureStatistics.of(data, train_clips)
        priors = start_priors(data, train_clips)
        robots = {r: {"joint_names": list(data.joint_names[r]), "joint_range": data.joint_ranges[r].tolist(),
                      "start_prior": priors[r]} for r in data.robots}
        split = {"train": [data.clip_ids[c] for c in train_clips], "validation": [data.clip_ids[c] for c in val_clips]}
        dofs = {r: data.y[r].shape[1] - 9 for r in data.robots}
        torch.manual_seed(tcfg.seed)  # same initial weights on every rank
        if base is None:
            self.model = AdaMorph(cfg, dofs)
            parameters = list(self.model.parameters())
        else:
            from adamorph.model.extend import extend_model, trainable_parameters  # noqa: PLC0415

            self.stats = FeatureStatistics(base.stats.x_mean, base.stats.x_std,  # the shared input space stays
                                           {**base.stats.y_mean, **self.stats.y_mean},
                                           {**base.stats.y_std, **self.stats.y_std})
            robots = {**{r: v for r, v in base.meta["robots"].items() if r not in robots}, **robots}
            split = {**base.meta["split"], **{f"adaptation/{r}": split["train"] for r in data.robots}}
            registry_hash = registry_hash or base.meta.get("registry_hash", "")
            self.model = extend_model(base.model, dofs, replace=replace_robots)
            parameters = trainable_parameters(self.model, list(dofs))
        self.standardizer = Standardizer(self.stats)
        self.info = RunInfo(model=cfg, train=tcfg, dataset=str(data.folder), dataset_settings_hash=dataset_settings_hash,
                            registry_hash=registry_hash, robots=robots, split=split)
        self.optimizer = torch.optim.AdamW(parameters, lr=tcfg.lr, weight_decay=tcfg.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, lambda s: lr_factor(s, tcfg.warmup, tcfg.steps))
        self.sampler = WindowSampler(data, train_clips, tcfg.window, seed=tcfg.seed)
        self.step = 0
        self.history: list[dict] = []
        torch.manual_seed(tcfg.seed + 1 + self.rank)  # dropout masks, per rank
        self.ddp = None
        if self.world > 1:
            from torch.nn.parallel import DistributedDataParallel  # noqa: PLC0415

            self.ddp = DistributedDataParallel(self.model, find_unused_parameters=True)

    @property
    def config(self) -> TrainConfig:
        return self.info.train

    def state(self) -> dict:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "scheduler": self.scheduler.state_dict(), "sampler": json.dumps(self.sampler.state()),
                "torch_rng": torch.get_rng_state(), "step": self.step, "history": json.dumps(self.history),
                "info": json.dumps(self.info.to_json())}

    def save_state(self) -> None:
        if self.rank == 0:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            _atomic_torch_save(self.state(), self.run_dir / STATE_FILE)

    def resume(self) -> bool:
        """Continue from ``run_dir/state.pt`` if there is one (weights-only load: no pickled code)."""
        path = self.run_dir / STATE_FILE
        if not path.exists():
            return False
        state = torch.load(path, weights_only=True)
        stored = json.loads(state["info"])
        if stored["split"] != self.info.split or stored["model"] != self.info.model.to_dict():
            raise ValueError(f"{path}: the run was started with another model config or dataset split")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.sampler.set_state(json.loads(state["sampler"]))
        torch.set_rng_state(state["torch_rng"])
        self.step = int(state["step"])
        self.history = json.loads(state["history"])
        return True

    def train_step(self) -> dict[str, float]:
        cfg = self.config
        robot = self.data.robots[self.step % len(self.data.robots)]
        windows = self.sampler.draw(cfg.batch)
        forcing = self.sampler.rng.random(cfg.batch) < losses.teacher_forcing_ratio(self.step, cfg.steps)
        share = cfg.batch // self.world
        mine = slice(self.rank * share, (self.rank + 1) * share)
        batch = self.data.padded_batch(windows[mine], cfg.window, robot)
        weight = losses.curriculum_weight(self.step, int(cfg.lambda_ramp * cfg.steps), cfg.lambda_max)
        self.model.train()
        parts = window_losses(self.ddp or self.model, self.standardizer, batch, robot, self.data.fps, weight,
                              forcing[mine])
        self.optimizer.zero_grad(set_to_none=True)
        parts["total"].backward()
        if cfg.grad_clip:
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.scheduler.step()
        self.step += 1
        return {"robot": robot, "lambda": weight, **{k: float(v.detach()) for k, v in parts.items()}}

    @torch.no_grad()
    def validation_losses(self, windows_per_robot: int = 64) -> dict[str, float]:
        """Mean L_inst / L_rot / L_traj per robot on fixed windows of the validation clips."""
        if not self.val_clips:
            return {}
        sampler = WindowSampler(self.data, self.val_clips, self.config.window, seed=12345)
        windows = sampler.draw(windows_per_robot)
        self.model.eval()
        out: dict[str, float] = {}
        for robot in self.data.robots:
            batch = self.data.padded_batch(windows, self.config.window, robot)
            parts = window_losses(self.model, self.standardizer, batch, robot, self.data.fps,
                                  self.config.lambda_max, np.zeros(len(windows), dtype=bool))
            for key in ("inst", "rot", "traj"):
                out[f"val_{key}/{robot}"] = float(parts[key])
        for key in ("inst", "rot", "traj"):
            out[f"val_{key}"] = float(np.mean([v for k, v in out.items() if k.startswith(f"val_{key}/")]))
        return out

    def export(self, name: str = "model") -> Path:
        return export_checkpoint(self.model, self.stats, self.info, self.run_dir / name, steps=self.step)

    def run(self, on_step: Callable[[int, dict], None] | None = None,
            validate: Callable[[Trainer], dict[str, float]] | None = None,
            stop_after_s: float | None = None) -> list[dict]:
        """Train to ``config.steps`` (from wherever a resume left off). ``validate(trainer)``
        (rank 0, every ``validate_every`` steps and at the end) returns extra figures to log,
        e.g. per-robot PCCs of clips decoded end to end."""
        cfg = self.config
        started = time.perf_counter()
        while self.step < cfg.steps:
            tick = time.perf_counter()
            record = {"step": self.step + 1, **self.train_step(), "seconds": time.perf_counter() - tick,
                      "lr": self.scheduler.get_last_lr()[0]}
            last = self.step == cfg.steps
            if self.rank == 0 and (self.step % cfg.validate_every == 0 or last):
                record.update(self.validation_losses())
                if validate is not None:
                    record.update(validate(self))
            self.history.append(record)
            if self.step % cfg.checkpoint_every == 0 or last:
                self.save_state()
            if on_step is not None:
                on_step(self.step, record)
            if stop_after_s is not None and time.perf_counter() - started > stop_after_s:
                self.save_state()
                break
        if self.rank == 0:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / "history.json").write_text(json.dumps(self.history))
        return self.history
