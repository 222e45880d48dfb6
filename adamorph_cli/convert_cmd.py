"""``adamorph convert``."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from adamorph.convert import convert_files
from adamorph.errors import InputError
from adamorph.motion.load import DEFAULT_FPS, MAX_OUTPUT_FPS, LoadOptions, find_motion_files


@click.command()
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path),
              help="Output directory (one MCAP per clip), or a .mcap path for a single input file.")
@click.option("--fps", default=DEFAULT_FPS, show_default=True, type=float,
              help="Output frame rate; rotations are SLERP-resampled, positions linearly.")
@click.option("--joint-map", type=click.Path(path_type=Path, dir_okay=False),
              help="TOML joint map for a BVH rig the shipped maps do not know.")
@click.option("--units", help="BVH file units: m, cm, mm, in, or metres per unit (overrides the map).")
@click.option("--up-axis", type=click.Choice(["y", "z"]), help="BVH up axis (default: map, else detected).")
@click.option("--body-model-dir", type=click.Path(path_type=Path, file_okay=False),
              help="Folder with your SMPL/SMPL-H/SMPL-X model files for the exact body "
                   "(default: embedded SMPL-X skeleton calibration).")
@click.option("--source-fps", type=float, help="Frame rate of AMASS files that do not store one.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes converting files in parallel (default: one per CPU core).")
def convert(inputs: tuple[Path, ...], output: Path, fps: float, joint_map: Path | None, units: str | None,
            up_axis: str | None, body_model_dir: Path | None, source_fps: float | None, workers: int | None) -> None:
    """Convert BVH capture logs and AMASS npz files into MCAP logs.

    INPUTS are files or directories (searched recursively for .bvh and .npz). Bad files are
    reported and skipped; the exit code is 2 if any file failed.

    \b
    Examples:
      adamorph convert examples/data/bandai_walk.bvh -o out/
      adamorph convert ~/amass/CMU/ -o out/cmu --fps 30
      adamorph convert take.bvh -o take.mcap --joint-map my_rig.toml --units cm
    """
    if not 0 < fps <= MAX_OUTPUT_FPS:  # also refuses nan
        raise InputError(f"--fps: frame rate must be between 0 and {MAX_OUTPUT_FPS:g} Hz, got {fps:g}")
    for item in inputs:
        if not item.exists():
            raise InputError(f"{item}: no such file or directory")
    sources = find_motion_files(list(inputs))
    if not sources:
        raise InputError(f"{', '.join(map(str, inputs))}: no .bvh or .npz files found")
    single_file = output.suffix.lower() == ".mcap"
    if single_file and len(sources) != 1:
        raise InputError(f"{output}: a .mcap output takes exactly one input file, got {len(sources)}")
    output_dir = output.parent if single_file else output
    created_dir = False
    if not output_dir.exists():
        if single_file:
            raise InputError(f"{output_dir}: output directory does not exist")
        output_dir.mkdir(parents=True)
        created_dir = True
    elif not output_dir.is_dir():
        raise InputError(f"{output_dir}: output is a file, not a directory (give a folder, or a .mcap name)")
    options = LoadOptions(fps=fps, joint_map=str(joint_map) if joint_map else None, units=units,
                          up_axis=up_axis, body_model_dir=str(body_model_dir) if body_model_dir else None,
                          source_fps=source_fps)
    console = Console(stderr=True)
    with Progress(TextColumn("converting"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  TextColumn("{task.fields[name]}"), console=console, transient=True,
                  disable=len(sources) < 2) as bar:
        task = bar.add_task("convert", total=len(sources), name="")
        report = convert_files(sources, output_dir, options, single_output=output if single_file else None,
                               workers=workers or os.cpu_count() or 1,
                               progress=lambda p: bar.update(task, advance=1, name=p.name))
    for source, target, frames in report.converted:
        click.echo(f"{source} -> {target} ({frames} frames at {fps:g} fps)")
    if report.failed:
        if created_dir and not report.converted:
            with contextlib.suppress(OSError):
                output_dir.rmdir()  # leave nothing behind when nothing was converted
        for _, reason in report.failed:
            click.echo(f"adamorph: error: {reason}", err=True)
        if len(sources) > 1:
            click.echo(f"{len(report.converted)} converted, {len(report.failed)} failed", err=True)
        raise SystemExit(2)
