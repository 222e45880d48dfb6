"""``adamorph ik``: the optimisation teacher, for one clip and many robots."""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from adamorph.errors import InputError
from adamorph_cli.tables import print_metrics, result_console

@click.command()
@click.argument("source", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--robots", "robot_names", multiple=True, default=("all",), show_default=True,
              help="Robot names (repeat or comma-separate) or 'all'. See `adamorph robots`.")
@click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False),
              help="MCAP with the human and every robot (Foxglove/Rerun open it directly).")
@click.option("--h5", "h5_path", type=click.Path(path_type=Path, dir_okay=False),
              help="HDF5 with robots/<name>/root_pos, root_quat_wxyz, dof_pos (+ joint names, ranges).")
@click.option("--fps", default=30.0, show_default=True, help="Frame rate when SOURCE is BVH/npz.")
@click.option("--workers", type=int, default=None, help="Processes (default: one per CPU core).")
@click.option("--avoid-self-collision", is_flag=True,
              help="Push penetrating body pairs (arms vs torso/hips, foot vs foot) apart with MuJoCo "
                   "contacts. About 5-10x slower; fewer self-collision frames.")
@click.option("--smoothing", type=click.FloatRange(min=0.0, min_open=True), default=1.0, show_default=True,
              help="Scale of the joints' velocity and acceleration weights: below 1 follows the "
                   "capture's fast detail more closely (higher activity PCC) at more jerk.")
def ik(source: Path, robot_names: tuple[str, ...], output: Path | None, h5_path: Path | None, fps: float,
       workers: int | None, avoid_self_collision: bool, smoothing: float) -> None:
    """Retarget a clip onto robots with the optimisation teacher (whole-clip Levenberg-Marquardt).

    SOURCE is an MCAP from `adamorph convert`, or a BVH / AMASS npz file (converted on the fly).
    Prints per-robot quality metrics; writes MCAP (-o) and/or HDF5 (--h5).

    \b
    Examples:
      adamorph ik out/bandai_walk_normal.mcap --robots all -o out/walk_robots.mcap --h5 out/walk.h5
      adamorph ik examples/data/bandai_run_normal.bvh --robots unitree_g1,booster_t1 --h5 run.h5
      adamorph ik examples/data/bandai_wave_right_hand.bvh --robots unitree_h1 --h5 wave.h5 --avoid-self-collision
      adamorph ik examples/data/bandai_run_normal.bvh --robots all --h5 run_sharp.h5 --smoothing 0.5
    """
    from adamorph.io.atomic import refuse_overwriting_inputs  # noqa: PLC0415 - heavy imports after --help
    from adamorph.io.hdf5 import write_robot_h5  # noqa: PLC0415
    from adamorph.dataset.build import metrics_table, output_attributes  # noqa: PLC0415
    from adamorph.motion.load import load_human  # noqa: PLC0415
    from adamorph.motion.load import LoadOptions  # noqa: PLC0415
    from adamorph.teacher.batch import resolve_robot_names, run_teacher  # noqa: PLC0415
    from adamorph.teacher.solver import SELF_COLLISION_WEIGHT, TeacherConfig  # noqa: PLC0415

    if output is None and h5_path is None:
        raise InputError("ik: give -o OUT.mcap and/or --h5 OUT.h5 (nothing would be written)")
    for target in filter(None, (output, h5_path)):
        refuse_overwriting_inputs(target, [source])
        if not target.parent.exists():
            raise InputError(f"{target}: output directory {target.parent} does not exist")
    if output is not None and output.suffix.lower() != ".mcap":
        raise InputError(f"{output}: -o must end in .mcap")
    if not source.is_file():
        raise InputError(f"{source}: no such file")
    names = resolve_robot_names(robot_names)
    clip = load_human(source, LoadOptions(fps=fps))
    console = Console(stderr=True)
    with Progress(TextColumn("teacher"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[name]}"), console=console, transient=True) as bar:
        task = bar.add_task("ik", total=len(names), name="")
        config = TeacherConfig(self_collision_weight=SELF_COLLISION_WEIGHT if avoid_self_collision else 0.0)
        config = config.with_smoothing(smoothing) if smoothing != 1.0 else config
        results = run_teacher(clip, names, config, workers=workers,
                              progress=lambda n: bar.update(task, advance=1, name=n))
    table = metrics_table(clip, results)
    trajectories = [r.trajectory for r in results.values()]
    attrs = output_attributes(source, table)
    if h5_path is not None:
        write_robot_h5(h5_path, trajectories, human=clip, attrs=attrs)
        click.echo(f"wrote {h5_path}")
    if output is not None:
        from adamorph.io.mcap_robots import write_retarget_mcap  # noqa: PLC0415
        from adamorph.motion.features import compute_features  # noqa: PLC0415
        from adamorph.robots.registry import get_robot  # noqa: PLC0415

        features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
        _, joints = clip.global_joints()
        write_retarget_mcap(output, clip, features, joints, trajectories, {n: get_robot(n) for n in names},
                            {**attrs, "fps": f"{clip.fps:g}", "body_model": clip.body_model})
        click.echo(f"wrote {output}")
    print_metrics(result_console(), table, f"{clip.name}: {clip.num_frames} frames at {clip.fps:g} fps")
