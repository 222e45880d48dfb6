"""``adamorph retarget``: the main job, human motion onto every robot with the unified model."""

from __future__ import annotations

import time
from pathlib import Path

import click

from adamorph.errors import InputError
from adamorph_cli.ray_option import ray_option
from adamorph_cli.tables import print_metrics, result_console

SUFFIXES = (".mcap", ".bvh", ".npz")


@click.command()
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--robots", "robot_names", default="all", show_default=True,
              help="'all' (every robot of the checkpoint) or a comma list of names.")
@click.option("-o", "--output", type=click.Path(path_type=Path),
              help="One input: the MCAP to write (human + every robot). Several inputs or a folder: the "
                   "output folder (one .mcap and one .h5 per clip).")
@click.option("--h5", "h5_path", type=click.Path(path_type=Path, dir_okay=False),
              help="One input: the HDF5 to write (the `ik` layout).")
@click.option("--checkpoint", type=click.Path(path_type=Path), default=None,
              help="Model checkpoint (.safetensors); default: the model shipped with adamorph.")
@click.option("--causal", is_flag=True, help="Run the streaming path frame by frame (as teleoperation would).")
@click.option("--no-ground", is_flag=True, help="Keep the dead-reckoned root as predicted (no foot grounding).")
@click.option("--pin-feet", is_flag=True, help="Also stop planted feet from sliding (the root follows the legs; "
                                               "less skating, a less faithful root speed).")
@click.option("--fps", default=30.0, show_default=True, help="Frame rate when an input is BVH/npz.")
@click.option("--workers", type=int, default=None, help="Processes for a folder (default: one per CPU core).")
@ray_option
def retarget(inputs: tuple[Path, ...], robot_names: str, output: Path | None, h5_path: Path | None,
             checkpoint: Path | None, causal: bool, no_ground: bool, pin_feet: bool, fps: float,
             workers: int | None, ray_address: str | None) -> None:
    """Retarget human motion onto robots with the unified AdaMorph model.

    INPUTS: human MCAPs from `adamorph convert`, or BVH / AMASS npz files (converted on the fly),
    or folders of them. The encoder runs once per clip and the decoder for all robots in one pass;
    each root path is dead-reckoned from the predicted velocities and the feet are grounded with
    the teacher's contact detection. Writes the same HDF5 / MCAP layout as `adamorph ik`, so
    `metrics`, `view` and `render` read the outputs.

    \b
    Examples:
      adamorph retarget examples/data/bandai_walk_normal.bvh --robots all -o out/walk_model.mcap --h5 out/walk_model.h5
      adamorph retarget out/walk.mcap --robots unitree_g1,unitree_h1 --h5 out/walk_g1_h1.h5
      adamorph retarget ~/mocap/ -o out/mocap_robots --workers 2             # a folder: one bar, bad files listed
      adamorph retarget /shared/mocap -o /shared/mocap_robots --ray auto     # a folder as Ray tasks on a cluster
      adamorph retarget take.bvh -o take_robots.mcap --causal --checkpoint runs/small/model.safetensors
    """
    from adamorph.retarget import load_model  # noqa: PLC0415 - heavy imports after --help

    for item in inputs:
        if not item.exists():
            raise InputError(f"{item}: no such file or directory")
    ckpt, robots = load_model(str(checkpoint) if checkpoint else None, robot_names)
    single = len(inputs) == 1 and inputs[0].is_file()
    if single:
        if ray_address is not None:
            raise InputError("--ray: one clip runs here; --ray is for several inputs or a folder")
        _one_clip(inputs[0], ckpt, robots, output, h5_path, causal, not no_ground, fps, pin_feet)
    else:
        if h5_path is not None:
            raise InputError("--h5: with several inputs or a folder, give the output folder with -o")
        if output is None:
            raise InputError("-o: give the output folder for several inputs or a folder")
        _many_clips(inputs, ckpt, robots, output, causal, not no_ground, fps, workers, pin_feet, ray_address)


def _one_clip(source: Path, ckpt, robots: list[str], output: Path | None, h5_path: Path | None, causal: bool,
              ground: bool, fps: float, pin_feet: bool = False) -> None:
    from adamorph.io.atomic import refuse_overwriting_inputs  # noqa: PLC0415
    from adamorph.motion.load import LoadOptions, load_human  # noqa: PLC0415
    from adamorph.retarget import check_clip, retarget_clip, score, stream_clip, write_outputs  # noqa: PLC0415

    if output is None and h5_path is None:
        output, h5_path = Path(f"{source.stem}_robots.mcap"), Path(f"{source.stem}_robots.h5")
    for target in filter(None, (output, h5_path)):
        refuse_overwriting_inputs(target, [source])
        if not target.parent.exists():
            raise InputError(f"{target}: output directory {target.parent} does not exist")
    if output is not None and output.suffix.lower() != ".mcap":
        raise InputError(f"{output}: -o must end in .mcap for one input")
    if output is not None and h5_path is not None and output.resolve() == h5_path.resolve():
        raise InputError(f"{h5_path}: --h5 and -o name the same file")
    clip = load_human(source, LoadOptions(fps=fps))
    check_clip(clip, str(source))
    start = time.perf_counter()
    result = stream_clip(clip, ckpt, robots) if causal else retarget_clip(clip, ckpt, robots, ground, pin_feet)
    seconds = time.perf_counter() - start
    table = score(clip, result)
    write_outputs(str(source), clip, result, ckpt, table, output, h5_path)
    for target in filter(None, (output, h5_path)):
        click.echo(f"wrote {target}")
    print_metrics(result_console(), table,
                  f"{clip.name}: {clip.num_frames} frames x {len(robots)} robots with {ckpt.name} "
                  f"({'streaming' if causal else 'batch'}), {clip.num_frames * len(robots) / seconds:,.0f} "
                  f"robot-frames/s")


def _many_clips(inputs, ckpt, robots, folder: Path, causal: bool, ground: bool, fps: float,
                workers: int | None, pin_feet: bool = False, ray_address: str | None = None) -> None:
    from rich.console import Console  # noqa: PLC0415
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn  # noqa: PLC0415

    from adamorph.motion.load import find_motion_files  # noqa: PLC0415
    from adamorph.retarget import RetargetJob, retarget_files  # noqa: PLC0415

    sources = list(dict.fromkeys(find_motion_files(list(inputs), SUFFIXES)))
    if not sources:
        raise InputError(f"{', '.join(map(str, inputs))}: no .mcap, .bvh or .npz files found")
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    stems = [s.stem for s in sources]
    if len(set(stems)) != len(stems):
        raise InputError(f"{folder}: two inputs share a file name; retarget them into separate folders")
    jobs = [RetargetJob(s, folder / f"{s.stem}.mcap", folder / f"{s.stem}.h5", causal, ground, fps, pin_feet)
            for s in sources]
    failed, frames = [], 0
    start = time.perf_counter()
    with Progress(TextColumn("retarget"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[name]}"), console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("clips", total=len(jobs), name="")
        for source, count, error in retarget_files(jobs, ckpt, robots, workers, ray_address):
            if error:
                failed.append(error)
            else:
                frames += count
            bar.update(task, advance=1, name=source.name)
    seconds = time.perf_counter() - start
    click.echo(f"{folder}: {len(jobs) - len(failed)} clips, {frames:,} frames x {len(robots)} robots "
               f"({frames * len(robots) / max(seconds, 1e-9):,.0f} robot-frames/s)")
    if failed:
        click.echo(f"{len(failed)} input(s) failed:", err=True)
        for line in failed:
            click.echo(f"  {line}", err=True)
        raise SystemExit(2)
