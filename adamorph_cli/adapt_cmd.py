"""``adamorph adapt``: add a robot to a trained checkpoint without retraining the others."""

from __future__ import annotations

from pathlib import Path

import click

from adamorph.errors import InputError


@click.command()
@click.option("--robot", required=True, help="A registered robot (see `adamorph robots`, `adamorph robots add`).")
@click.option("--checkpoint", type=click.Path(path_type=Path), default=None,
              help="Checkpoint to extend (default: the model shipped with adamorph).")
@click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False), required=True,
              help="The new checkpoint (.safetensors): every old robot unchanged plus the new one.")
@click.option("--corpus", type=click.Path(path_type=Path, exists=True), multiple=True,
              help="Motion clips (files or folders) to label; default: the sources of the checkpoint's dataset.")
@click.option("--work", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Labels and run state (default: OUTPUT's name + '.work').")
@click.option("--clips", type=int, default=600, show_default=True, help="Training clips to label for the robot.")
@click.option("--validation-clips", type=int, default=24, show_default=True,
              help="Held-out clips (the checkpoint's validation split) labelled to score the result.")
@click.option("--steps", type=int, default=800, show_default=True, help="Optimizer steps (prompt + head only).")
@click.option("--workers", type=int, default=None, help="Labelling processes (default: one per CPU core).")
@click.option("--replace", "replace_robot", is_flag=True, help="Train the robot again if the checkpoint has it.")
@click.option("--resume", is_flag=True, help="Continue an interrupted adaptation in --work.")
def adapt(robot: str, checkpoint: Path | None, output: Path, corpus: tuple[Path, ...], work: Path | None, clips: int,
          validation_clips: int, steps: int, workers: int | None, replace_robot: bool, resume: bool) -> None:
    """Add ROBOT to a trained model: label a subset of the corpus for it with the teacher, then
    train only its prompt bank and output head (the shared network and every other robot stay
    frozen, so their outputs do not change).

    \b
    Examples:
      adamorph robots add ~/models/my_humanoid.urdf --name my_humanoid && adamorph robots calibrate my_humanoid
      adamorph adapt --robot my_humanoid -o out/with_my_humanoid.safetensors
      adamorph retarget clip.bvh --robots all --checkpoint out/with_my_humanoid.safetensors -o clip_robots.mcap
    """
    from tqdm import tqdm  # noqa: PLC0415

    from adamorph.adaptation import AdaptSettings, adapt_robot, check_adaptable  # noqa: PLC0415
    from adamorph.model.checkpoint import load_checkpoint  # noqa: PLC0415
    from adamorph.validation import load_labelled_clips, medians, score_model  # noqa: PLC0415

    if output.suffix != ".safetensors":
        raise InputError(f"{output}: the new checkpoint must end in .safetensors")
    if not output.parent.exists():
        raise InputError(f"{output}: output directory {output.parent} does not exist")
    base = load_checkpoint(checkpoint)
    if output.resolve() == base.path.resolve():
        raise InputError(f"{output}: would overwrite the checkpoint it extends; choose another -o")
    check_adaptable(robot, base, replace_robot)  # before any progress bar: errors stay one line
    work = work or output.with_name(output.stem + ".work")
    settings = AdaptSettings(train_clips=clips, validation_clips=validation_clips, steps=steps, workers=workers)
    bars: dict[str, tqdm] = {}

    def on_label(name: str, done: int, total: int) -> None:
        if name not in bars:
            bars[name] = tqdm(total=total, desc=f"labelling {name} clips", unit="clip")
        bars[name].update(done - bars[name].n)

    def on_step(step: int, record: dict) -> None:  # the bar opens with the first step: errors before stay one line
        if "train" not in bars:
            bars["train"] = tqdm(total=steps, desc=f"adapting {robot}", unit="step")
        bars["train"].n = step
        bars["train"].set_postfix({"L_inst": f"{record['inst']:.4f}"}, refresh=True)

    path, _ = adapt_robot(robot, base, output, work, list(corpus) or None, settings, replace_robot, resume,
                          on_label, on_step)
    for bar in bars.values():
        bar.close()
    click.echo(f"wrote {path} ({len(load_checkpoint(path).robots)} robots)")
    if (work / "validation").is_dir():
        from adamorph.dataset.format import read_index  # noqa: PLC0415

        ids = [c["id"] for c in read_index(work / "validation")["clips"]]
        figures = medians(score_model(load_checkpoint(path), load_labelled_clips(work / "validation", ids, [robot]),
                                      [robot]))[robot]
        click.echo(f"{robot} on {len(ids)} held-out clips (model / teacher): root-speed PCC "
                   f"{figures['model/root_speed_pcc']:.3f} / {figures['teacher/root_speed_pcc']:.3f}, activity PCC "
                   f"{figures['model/activity_pcc']:.3f} / {figures['teacher/activity_pcc']:.3f}, joint RMSE "
                   f"{figures['model/joint_rmse_rad']:.3f} rad")
