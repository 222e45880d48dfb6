"""``adamorph robots``: list the registry, add a robot from a user's MJCF/URDF."""

from __future__ import annotations

import json
from pathlib import Path

import click
from rich.console import Console
from rich.table import Table


@click.group(invoke_without_command=True)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@click.pass_context
def robots(ctx: click.Context, as_json: bool) -> None:
    """List registered robots: name, DoF, height, mass, source package, licence.

    \b
    Examples:
      adamorph robots
      adamorph robots --json
      adamorph robots add my_robot.urdf --name my_robot
    """
    if ctx.invoked_subcommand is not None:
        return
    from adamorph.robots.registry import get_robot, load_registry  # noqa: PLC0415

    rows = []
    for name in sorted(load_registry()):
        robot = get_robot(name)
        rows.append({"name": name, "dof": robot.dof, "height_m": round(robot.height, 3),
                     "mass_kg": round(robot.mass, 1), "maker": robot.spec.maker,
                     "source": robot.spec.asset.package or robot.spec.asset.describe(), "licence": robot.spec.licence})
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    table = Table("robot", "DoF", "height m", "mass kg", "maker", "source", "licence")
    for row in rows:
        table.add_row(row["name"], str(row["dof"]), f"{row['height_m']:.2f}", f"{row['mass_kg']:.1f}",
                      row["maker"], row["source"], row["licence"])
    Console().print(table)


@robots.command("add")
@click.argument("model_file")
@click.option("--name", required=True, help="Robot name (file stem of robots/<name>.toml).")
@click.option("--out-dir", type=click.Path(path_type=Path, file_okay=False),
              help="Where to write the starter file (default: the registry folder).")
@click.option("--maker", default="unknown", show_default=True)
@click.option("--licence", default="unknown", show_default=True)
@click.option("--force", is_flag=True, help="Overwrite an existing robot file of that name.")
def add(model_file: str, name: str, out_dir: Path | None, maker: str, licence: str, force: bool) -> None:
    """Write and validate a starter robot file from your own MJCF or URDF.

    The body map is guessed from the kinematic tree: the two lowest chains are the legs, the two
    reaching furthest sideways the arms, knees and elbows are found by where their joints sit
    (names break ties and tell left from right). Review the map, weights, scales and rest
    offsets in the written file.

    MODEL_FILE may also name a model of the optional network sources, which download it on first
    use (pip install mujoco-menagerie / robot_descriptions; a network is needed once):
    mujoco_menagerie:ROBOT[/ENTRY] or robot_descriptions:MODULE[/PATH_ATTRIBUTE].

    \b
    Examples:
      adamorph robots add ~/models/my_humanoid.urdf --name my_humanoid --maker ACME
      adamorph robots add mujoco_menagerie:fourier_n1 --name fourier_n1 --maker Fourier
      adamorph robots add robot_descriptions:h1_2_mj_description --name unitree_h1_2 --maker Unitree
    """
    from adamorph.errors import InputError  # noqa: PLC0415
    from adamorph.robots.registry import default_robots_dir  # noqa: PLC0415
    from adamorph.robots.add_robot import network_asset, write_starter_robot_file  # noqa: PLC0415

    model: Path | str = model_file
    if network_asset(model_file) is None:
        model = Path(model_file)
        if not model.is_file():
            raise InputError(f"{model_file}: no such file")
    if not name.replace("_", "").isalnum():
        raise InputError(f"--name: {name!r} must be letters, digits and underscores")
    target_dir = out_dir or default_robots_dir()
    if (target_dir / f"{name}.toml").exists() and not force:
        raise InputError(f"{target_dir / (name + '.toml')}: robot file exists (use --force to overwrite)")
    path = write_starter_robot_file(model, name, target_dir, maker=maker, licence=licence)
    click.echo(f"wrote {path} (validated); edit its [map.*] weights and offsets, then `adamorph ik ... --robots {name}`")


DEFAULT_CALIBRATION_CLIPS = ("bandai_walk_normal.bvh", "bandai_wave_right_hand.bvh")


@robots.command("calibrate")
@click.argument("names", nargs=-1)
@click.option("--clip", "clips", multiple=True, type=click.Path(path_type=Path, dir_okay=False),
              help="Human clips to calibrate on (BVH, npz or convert's MCAP; repeatable). "
                   "Default: the shipped walk and wave clips.")
@click.option("--rounds", default=3, show_default=True, help="Fixed-point rounds.")
@click.option("--dry-run", is_flag=True, help="Print the points, do not write the robot files.")
def calibrate(names: tuple[str, ...], clips: tuple[Path, ...], rounds: int, dry_run: bool) -> None:
    """Measure where on each mapped link its SMPL joint sits and store it as `point_m`.

    Solves the clips with the teacher, moves each tracked point by its mean body-frame residual,
    and repeats (see adamorph/teacher/calibrate.py). NAMES are robot names or 'all' (default).

    \b
    Examples:
      adamorph robots calibrate my_humanoid
      adamorph robots calibrate all --clip out/bandai_walk_normal.mcap --rounds 4
    """
    from adamorph.motion.load import load_human  # noqa: PLC0415
    from adamorph.robots.registry import default_robots_dir, get_robot  # noqa: PLC0415
    from adamorph.teacher.batch import resolve_robot_names  # noqa: PLC0415
    from adamorph.teacher.calibrate import calibrate_points, write_points  # noqa: PLC0415

    examples = Path(__file__).resolve().parents[1] / "examples" / "data"
    sources = list(clips) or [examples / name for name in DEFAULT_CALIBRATION_CLIPS]
    humans = [load_human(path) for path in sources]
    for name in resolve_robot_names(names or ("all",)):
        robot = get_robot(name)
        points, history = calibrate_points(robot, humans, rounds=rounds)
        errors = " -> ".join(f"{e * 1000:.1f}" for e in history)
        click.echo(f"{name}: mean keypoint error {errors} mm")
        if not dry_run:
            write_points(default_robots_dir() / f"{name}.toml", robot.mapped_smpl_joints, points)
