"""``adamorph metrics``: score robot motion files (from `ik`, later `retarget`) against their human."""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from adamorph.errors import InputError
from adamorph_cli.tables import print_metrics, result_console


@click.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--robots", "robot_names", multiple=True, default=("all",), show_default=True,
              help="Score only these robots (repeat or comma-separate) or 'all' in the file.")
@click.option("--human", "human_path", type=click.Path(path_type=Path, dir_okay=False),
              help="The source clip (convert's MCAP, BVH or npz) for files without the full human pose.")
@click.option("--fps", default=30.0, show_default=True, help="Frame rate when --human is BVH/npz.")
@click.option("--json", "json_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Also write every figure as JSON (one entry per file).")
@click.option("--plot", "plot_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Write the consistency figure (root speed and activity over time, PCC bars): .png/.pdf/.svg. "
                   "One FILE only.")
@click.option("--self-collision/--no-self-collision", default=True, show_default=True,
              help="Count self-collision frames (MuJoCo contacts; the slowest metric).")
def metrics(files: tuple[Path, ...], robot_names: tuple[str, ...], human_path: Path | None, fps: float,
            json_path: Path | None, plot_path: Path | None, self_collision: bool) -> None:
    """Score robot trajectories against the human motion they retarget.

    FILES are outputs of `adamorph ik` (.mcap or .h5; later also `adamorph retarget`), or
    dataset folders from `adamorph dataset build` (every clip scored; the table gives each
    robot's medians over the clips, --plot box plots of both PCCs per robot). Every figure is
    recomputed from the trajectories: keypoint error against the scaled human targets,
    the paper's root-speed and whole-body-activity PCCs, joint-limit violations, foot skating
    while planted, ground penetration, p95 jerk and self-collision frames. A median row
    summarises several robots. Bad files are reported and skipped; the exit code is 2 if any failed.

    \b
    Examples:
      adamorph metrics out/walk_robots.mcap
      adamorph metrics out/walk.h5 --robots unitree_g1,booster_t1 --plot out/walk_metrics.png
      adamorph metrics out/*.h5 --json out/metrics.json --no-self-collision
      adamorph metrics out/dataset --plot out/dataset_pcc.png --no-self-collision
    """
    from adamorph.io.atomic import atomic_output, refuse_overwriting_inputs  # noqa: PLC0415 - heavy imports after --help
    from adamorph.motion.load import load_human  # noqa: PLC0415
    from adamorph.motion.load import LoadOptions  # noqa: PLC0415
    from adamorph.scoring import DatasetQualityReport, reports_json, score_dataset, score_file, summary_row  # noqa: PLC0415

    if plot_path is not None and len(files) != 1:
        raise InputError(f"{plot_path}: --plot draws one file's robots; give exactly one FILE (got {len(files)})")
    inputs = list(files) + ([human_path] if human_path else [])
    for target in filter(None, (json_path, plot_path)):
        refuse_overwriting_inputs(target, inputs)
        if not target.parent.exists():
            raise InputError(f"{target}: output directory {target.parent} does not exist")
    if plot_path is not None and plot_path.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise InputError(f"{plot_path}: --plot must end in .png, .pdf or .svg")
    human = None
    if human_path is not None:
        if not human_path.is_file():
            raise InputError(f"{human_path}: no such file")
        human = load_human(human_path, LoadOptions(fps=fps))
    wanted = [r for item in robot_names for r in item.split(",") if r]
    reports, failed = [], []
    console = Console(stderr=True)
    with Progress(TextColumn("scoring"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[name]}"), console=console, transient=True,
                  disable=len(files) < 2) as bar:
        task = bar.add_task("metrics", total=len(files), name="")
        for path in files:
            bar.update(task, name=path.name)
            robots = None if wanted in ([], ["all"]) else wanted
            try:
                if path.is_dir():
                    reports.append(score_dataset(path, robots, self_collision,
                                                 progress=lambda done, total: bar.update(task, name=f"{path.name} {done}/{total}")))
                elif not path.is_file():
                    raise InputError(f"{path}: no such file")
                else:
                    reports.append(score_file(path, human, robots, self_collision))
            except InputError as exc:
                if len(files) == 1:
                    raise
                failed.append(str(exc))
            bar.update(task, advance=1)
    out = result_console()
    for report in reports:
        if isinstance(report, DatasetQualityReport):
            print_metrics(out, report.medians(), f"{report.folder}: median over {len(report.clips)} clips "
                                                 f"({report.frames:,} frames)")
            continue
        clip = report.clip
        summary = summary_row(report.metrics) if len(report.metrics) > 1 else None
        print_metrics(out, report.metrics, f"{report.source}: {clip.name}, {clip.num_frames} frames at "
                                           f"{clip.fps:g} fps", summary)
    if json_path is not None and reports:
        with atomic_output(json_path) as stream:
            stream.write(reports_json(reports).encode())
        click.echo(f"wrote {json_path}")
    if plot_path is not None and reports:
        from adamorph.viz.plots import consistency_figure, dataset_consistency_figure  # noqa: PLC0415

        if isinstance(reports[0], DatasetQualityReport):
            dataset_consistency_figure(reports[0], plot_path)
        else:
            consistency_figure(reports[0], plot_path)
        click.echo(f"wrote {plot_path}")
    if failed:
        for reason in failed:
            click.echo(f"adamorph: error: {reason}", err=True)
        click.echo(f"{len(reports)} scored, {len(failed)} failed", err=True)
        raise SystemExit(2)
