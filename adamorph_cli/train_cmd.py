"""``adamorph train``: train the unified model on a dataset built by ``adamorph dataset build``."""

from __future__ import annotations

import os
from pathlib import Path

import click

from adamorph.errors import InputError


@click.command()
@click.argument("dataset_dir", metavar="DATASET", type=click.Path(path_type=Path))
@click.option("-o", "--output", "run_dir", type=click.Path(path_type=Path), required=True,
              help="Run folder: state.pt (for --resume), model.safetensors, history.json, curves.png.")
@click.option("--config", "config_name", default="small", show_default=True,
              help="Model + training config: 'small', 'paper' or a TOML file.")
@click.option("--steps", type=int, default=None, help="Optimizer steps (default: the config's).")
@click.option("--batch", type=int, default=None, help="Windows per step, over all processes (default: the config's).")
@click.option("--lr", type=float, default=None, help="Peak learning rate (default: the config's).")
@click.option("--resume", is_flag=True, help="Continue the run in OUTPUT exactly where its state.pt left off.")
@click.option("--time-limit", type=float, default=None, help="Stop (after saving) when this many minutes have run.")
@click.option("--validate-every", type=int, default=None, help="Steps between validations (default: the config's).")
@click.option("--checkpoint-every", type=int, default=None, help="Steps between saved run states (default: the config's).")
@click.option("--validation-clips", type=int, default=24, show_default=True,
              help="Held-out clips decoded end to end and scored at every validation (0: losses only).")
@click.option("--robots", "robot_names", default="all", show_default=True, help="Comma list of robots, or 'all'.")
@click.option("--threads", type=int, default=None, help="torch CPU threads (default: one per core).")
def train(dataset_dir: Path, run_dir: Path, config_name: str, steps: int | None, batch: int | None, lr: float | None,
          resume: bool, time_limit: float | None, validate_every: int | None, checkpoint_every: int | None,
          validation_clips: int,
          robot_names: str, threads: int | None) -> None:
    """Train the unified AdaMorph model on DATASET (see `adamorph dataset build`).

    One transformer for all robots; every step is a batch of one robot, cycling (round-robin).
    Validation clips (whole content+style groups, never seen in training) are decoded end to end
    and scored against the teacher. Data-parallel: `torchrun --nproc-per-node N -m adamorph_cli.main train ...`.

    \b
    Examples:
      adamorph train ~/datasets/bandai -o runs/small --config small
      adamorph train ~/datasets/bandai -o runs/small --resume                 # after Ctrl-C, a crash or kill -9
      adamorph train ~/datasets/bandai -o runs/quick --steps 200 --validation-clips 4
    """
    from dataclasses import replace  # noqa: PLC0415

    import torch  # noqa: PLC0415
    from tqdm import tqdm  # noqa: PLC0415

    from adamorph.model.checkpoint import DEFAULT_NAME  # noqa: PLC0415,F401
    from adamorph.model.training_set import TrainingSet  # noqa: PLC0415
    from adamorph.dataset.format import check_registry  # noqa: PLC0415
    from adamorph.model.train import STATE_FILE, Trainer, load_train_config  # noqa: PLC0415
    from adamorph.robots.registry import registry_hash  # noqa: PLC0415
    from adamorph.viz.plots import training_curves  # noqa: PLC0415

    rank, world = int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1))
    if world > 1:
        import torch.distributed as dist  # noqa: PLC0415

        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    if threads:
        torch.set_num_threads(threads)
    if not dataset_dir.is_dir():
        raise InputError(f"{dataset_dir}: no such dataset folder")
    try:
        train_config = load_train_config(config_name)
    except (OSError, ValueError) as exc:
        raise InputError(f"{config_name}: not a usable config ({exc})") from None
    changes = {k: v for k, v in (("steps", steps), ("batch", batch), ("lr", lr), ("validate_every", validate_every),
                                         ("checkpoint_every", checkpoint_every))
               if v is not None}
    train_config = replace(train_config, **changes)
    if (run_dir / STATE_FILE).exists() and not resume:
        raise InputError(f"{run_dir}: holds a run already; pass --resume to continue it or choose another -o")
    settings = check_registry(dataset_dir)
    robots = None if robot_names == "all" else [r.strip() for r in robot_names.split(",") if r.strip()]
    with tqdm(total=1, desc="loading dataset", disable=rank != 0, unit="clip") as bar:
        def loaded(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

        data = TrainingSet.load(dataset_dir, robots=robots, progress=loaded)
    trainer = Trainer(data, run_dir, config_name, train_config, registry_hash=registry_hash(data.robots),
                      dataset_settings_hash=str(settings.get("settings_hash", "")))
    if resume and trainer.resume() and rank == 0:
        click.echo(f"resumed {run_dir} at step {trainer.step}")
    validator = None
    if validation_clips and rank == 0 and trainer.val_clips:
        from adamorph.validation import ModelValidator  # noqa: PLC0415

        chosen = [data.clip_ids[c] for c in trainer.val_clips][:: max(1, len(trainer.val_clips) // validation_clips)]
        validator = ModelValidator(dataset_dir, chosen[:validation_clips], data.robots)
    if rank == 0:
        click.echo(f"{len(trainer.train_clips)} training clips, {len(trainer.val_clips)} validation clips; "
                   f"{sum(p.numel() for p in trainer.model.parameters()) / 1e6:.2f}M parameters; "
                   f"{train_config.steps} steps of {train_config.batch} x {train_config.window} frames")

    def validate(t: Trainer) -> dict[str, float]:
        figures = validator(t) if validator else {}
        t.export()
        return figures

    with tqdm(total=train_config.steps, initial=trainer.step, disable=rank != 0, unit="step",
              dynamic_ncols=True) as bar:
        def on_step(step: int, record: dict) -> None:
            bar.update(1)
            extra = {"L_inst": f"{record['inst']:.4f}", "L_rot": f"{record['rot']:.5f}",
                     "L_traj": f"{record['traj']:.4f}"}
            if "model/root_speed_pcc" in record:
                extra["val_root_pcc"] = f"{record['model/root_speed_pcc']:.3f}"
                extra["val_act_pcc"] = f"{record['model/activity_pcc']:.3f}"
            bar.set_postfix(extra, refresh=False)

        history = trainer.run(on_step=on_step, validate=validate if rank == 0 else None,
                              stop_after_s=time_limit * 60 if time_limit else None)
    if rank == 0:
        path = trainer.export()
        training_curves(history, run_dir / "curves.png")
        click.echo(f"step {trainer.step}: wrote {path} and {run_dir / 'curves.png'}")
