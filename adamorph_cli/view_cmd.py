"""``adamorph view``."""

from __future__ import annotations

import time
from pathlib import Path

import click

from adamorph.errors import InputError


@click.command()
@click.argument("file", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--save", "save", type=click.Path(path_type=Path, dir_okay=False),
              help="Write a Rerun .rrd recording here (atomically) instead of opening a viewer.")
@click.option("--web", is_flag=True, help="Serve Rerun's web viewer on localhost (no internet needed) and print its URL.")
@click.option("--robots", multiple=True, metavar="NAMES",
              help="Robots to show (repeat or comma-separate; default: every robot in the file).")
@click.option("--layout", type=click.Choice(["grid", "overlay"]), default="grid", show_default=True,
              help="grid: human and robots side by side; overlay: robots drawn on the human.")
@click.option("--no-surface", is_flag=True, help="Skeleton only: skip the mannequin body surface.")
@click.option("--web-port", type=int, default=9090, show_default=True, help="HTTP port of the web viewer.")
@click.option("--grpc-port", type=int, default=9876, show_default=True, help="Port of the data (gRPC) server.")
@click.option("--serve-seconds", type=float, default=None, hidden=True,
              help="With --web: stop after this many seconds (default: until Ctrl-C).")
def view(file: Path, save: Path | None, web: bool, robots: tuple[str, ...], layout: str, no_surface: bool,
         web_port: int, grpc_port: int, serve_seconds: float | None) -> None:
    """Show a clip and its robots in Rerun: skeleton, body surface, every robot's meshes, curves.

    FILE is an MCAP from `adamorph convert` / `adamorph ik`, or an HDF5 robot file.
    With neither --save nor --web the desktop viewer is spawned; without a display
    the web viewer is served instead.

    \b
    Examples:
      adamorph view out/walk.mcap
      adamorph view out/walk.h5 --robots unitree_g1,booster_t1 --layout overlay
      adamorph view out/walk.h5 --save out/walk.rrd
      adamorph view out/walk.h5 --web
    """
    from adamorph.viz.scene import load_scene, select_robots  # noqa: PLC0415 - rerun is slow to import
    from adamorph.viz.viewer import has_display, save_rrd, serve_web, spawn_viewer  # noqa: PLC0415

    if save is not None and web:
        raise InputError("--save and --web: choose one")
    scene = load_scene(file)
    names = select_robots(scene, robots)
    surface = not no_surface
    if save is not None:
        stats = save_rrd(scene, save, names, layout, surface)
        click.echo(f"{file} -> {save} ({stats.frames} frames, {len(names)} robots, "
                   f"logged in {stats.seconds['total']:.2f} s)")
        return
    if not web and has_display():
        stats = spawn_viewer(scene, names, layout, surface)
        click.echo(f"{file}: sent {stats.frames} frames, {len(names)} robots to the viewer")
        return
    if not web:
        click.echo("no display found: serving the web viewer instead (use --save OUT.rrd for a file)", err=True)
    rec, url, stats = serve_web(scene, names, layout, web_port, grpc_port, surface)
    click.echo(f"{file}: {stats.frames} frames, {len(names)} robots, logged in {stats.seconds['total']:.2f} s")
    click.echo(f"web viewer: {url}", err=False)
    click.echo("(Ctrl-C to stop)", err=True)
    try:
        deadline = None if serve_seconds is None else time.monotonic() + serve_seconds
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        rec.disconnect()
