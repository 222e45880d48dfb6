"""``adamorph render``."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.argument("file", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--robot", "robot", required=True, metavar="NAME|all",
              help="Robot to render, a comma-separated list, or 'all' for a grid of every robot in the file.")
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="Output .mp4 (written atomically).")
@click.option("--width", type=int, default=640, show_default=True, help="Width of each robot's tile, pixels.")
@click.option("--height", type=int, default=480, show_default=True, help="Height of each robot's tile, pixels.")
@click.option("--png-every", type=int, default=0, metavar="N",
              help="Also save every N-th frame as OUTPUT_<frame>.png (0: none).")
def render(file: Path, robot: str, output: Path, width: int, height: int, png_every: int) -> None:
    """Offscreen MuJoCo video of robots following their trajectories, with a tracking camera.

    FILE is an HDF5 robot file or an MCAP with robots. Uses MUJOCO_GL=egl (osmesa fallback).

    \b
    Examples:
      adamorph render out/walk.h5 --robot unitree_g1 -o out/walk_g1.mp4
      adamorph render out/walk.h5 --robot all -o out/walk_all.mp4 --width 320 --height 400 --png-every 30
    """
    from tqdm import tqdm  # noqa: PLC0415

    from adamorph.errors import InputError  # noqa: PLC0415
    from adamorph.viz.render import render_video  # noqa: PLC0415
    from adamorph.viz.scene import load_scene, select_robots  # noqa: PLC0415

    if width < 16 or height < 16:
        raise InputError(f"--width/--height: at least 16 pixels, got {width}x{height}")
    if png_every < 0:
        raise InputError(f"--png-every: must be >= 0, got {png_every}")
    scene = load_scene(file)
    names = select_robots(scene, [robot])
    with tqdm(total=scene.num_frames, unit="frame", desc=f"render {output.name}", leave=False) as bar:
        summary = render_video(scene, names, output, width, height, png_every, progress=bar.update)
    width_px, height_px = summary["size"]
    click.echo(f"{file} -> {output} ({summary['frames']} frames, {len(names)} robot(s), {width_px}x{height_px}, "
               f"MUJOCO_GL={summary['backend']})")
    for still in summary["stills"]:
        click.echo(f"  still: {still}")
