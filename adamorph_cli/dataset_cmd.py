"""``adamorph dataset``: label a motion corpus with the teacher for training, and inspect it."""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from adamorph.errors import InputError
from adamorph_cli.ray_option import ray_option


@click.group()
def dataset() -> None:
    """Build and inspect training datasets (human clips labelled by the teacher for every robot)."""


@dataset.command()
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Dataset folder (created; an existing one built with the same settings is resumed).")
@click.option("--robots", "robot_names", multiple=True, default=("all",), show_default=True,
              help="Robot names (repeat or comma-separate) or 'all'.")
@click.option("--fps", default=30.0, show_default=True, help="Frame rate the clips are resampled to.")
@click.option("--workers", type=int, default=None, help="Processes, one clip each (default: one per CPU core).")
@click.option("--limit", type=int, default=0, help="Only the first N clips (sorted), e.g. for a trial run.")
@click.option("--smoothing", type=click.FloatRange(min=0.0, min_open=True), default=1.0, show_default=True,
              help="Scale of the joints' velocity and acceleration weights: below 1 follows the "
                   "capture's fast detail more closely (higher activity PCC) at more jerk.")
@ray_option
def build(inputs: tuple[Path, ...], output: Path, robot_names: tuple[str, ...], fps: float, workers: int | None,
          limit: int, smoothing: float, ray_address: str | None) -> None:
    """Label every clip of INPUTS (files or folders of BVH / AMASS npz / convert's MCAP) with the
    teacher for every robot, one HDF5 file per clip under OUTPUT/clips.

    Resumable: after Ctrl-C, a crash or kill -9, run the same command again; finished clips are
    kept (checked against their source's sha256 and the dataset's settings) and the rest are
    labelled, with the same result as one uninterrupted run. Bad clips are listed at the end and
    the exit code is 2. A folder built with another robot registry, robot list, frame rate or
    teacher configuration is refused. With --ray the clips are Ray tasks on a local Ray or a
    cluster, with the same files and the same resumability.

    \b
    Examples:
      adamorph dataset build examples/data -o out/dataset --robots unitree_g1,booster_t1
      adamorph dataset build ~/bandai/data -o ~/datasets/bandai --robots all     # 408k frames: ~18 min on 2 cores
      adamorph dataset build /shared/bandai -o /shared/datasets/bandai --ray auto  # on a Ray cluster
    """
    from adamorph.dataset.build import build_dataset, find_sources  # noqa: PLC0415 - heavy imports after --help
    from adamorph.motion.load import MAX_OUTPUT_FPS, LoadOptions  # noqa: PLC0415
    from adamorph.teacher.batch import resolve_robot_names  # noqa: PLC0415
    from adamorph.teacher.solver import TeacherConfig  # noqa: PLC0415

    if not 0 < fps <= MAX_OUTPUT_FPS:
        raise InputError(f"--fps: frame rate must be between 0 and {MAX_OUTPUT_FPS:g} Hz, got {fps:g}")
    for item in inputs:
        if not item.exists():
            raise InputError(f"{item}: no such file or directory")
    sources = find_sources(inputs)
    if limit > 0:
        sources = sources[:limit]
    if not sources:
        raise InputError(f"{', '.join(map(str, inputs))}: no .bvh, .npz or .mcap files found")
    if output.exists() and not output.is_dir():
        raise InputError(f"{output}: exists and is not a folder")
    if not output.parent.exists():
        raise InputError(f"{output}: parent folder {output.parent} does not exist")
    target = output.resolve()
    folders = [i.resolve() for i in inputs if i.is_dir()]
    if any(target == f or f in target.parents for f in folders) or any(target in s.resolve().parents for s in sources):
        raise InputError(f"{output}: the dataset folder would be inside the inputs (or hold them); choose another -o")
    names = resolve_robot_names(robot_names)
    console = Console(stderr=True)
    with Progress(TextColumn("labelling"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn(), TextColumn("{task.fields[name]}"), console=console, transient=True) as bar:
        task = bar.add_task("build", total=None, name="")

        def progress(clip_id: str, done: int, total: int) -> None:
            bar.update(task, completed=done, total=total, name=clip_id)

        config = TeacherConfig().with_smoothing(smoothing) if smoothing != 1.0 else None
        report = build_dataset(sources, output, names, LoadOptions(fps=fps), config=config, workers=workers,
                               progress=progress, ray_address=ray_address,
                               strict=bool(click.get_current_context().obj.get("debug")))
    if report.built or report.kept:
        click.echo(f"{output}: {len(report.built)} clips labelled now, {len(report.kept)} kept from earlier runs, "
                   f"{report.frames:,} frames x {len(names)} robots ({report.seconds:.1f} s)")
    if report.failed:
        for _, reason in report.failed:
            click.echo(f"adamorph: error: {reason}", err=True)
        if len(sources) > 1:
            where = f" (listed in {output / 'index.json'})" if output.exists() else ""
            click.echo(f"{len(report.failed)} of {len(sources)} clips failed{where}", err=True)
        raise SystemExit(2)


@dataset.command()
@click.argument("folder", type=click.Path(path_type=Path, file_okay=False))
def info(folder: Path) -> None:
    """Summarise a dataset: settings, clips, frames, robots, failures, and whether its labels
    match the robot registry in use.

    \b
    Example:
      adamorph dataset info out/dataset
    """
    from adamorph.dataset.format import read_index, read_settings  # noqa: PLC0415
    from adamorph.robots.registry import registry_hash  # noqa: PLC0415

    if not folder.is_dir():
        raise InputError(f"{folder}: no such folder")
    settings = read_settings(folder)
    index = read_index(folder)
    frames = int(sum(c["frames"] for c in index["clips"]))
    fps = float(settings["fps"])
    grid = Table(show_header=False, title=str(folder), title_justify="left")
    current = settings.get("registry_hash") == registry_hash(settings["robots"])
    for key, value in (("clips", f"{len(index['clips'])}"), ("frames", f"{frames:,} ({frames / fps / 3600:.2f} h at {fps:g} fps)"),
                       ("robots", ", ".join(settings["robots"])), ("failed sources", str(len(index["failed"]))),
                       ("registry", "matches this installation" if current else "DIFFERS from this installation (rebuild)"),
                       ("settings hash", settings["settings_hash"][:16]), ("built by", settings.get("tool", "?"))):
        grid.add_row(key, value)
    Console().print(grid)
