"""``--ray [ADDRESS]``: run a command's per-clip jobs as Ray tasks (``adamorph.ray_pool``)."""

from __future__ import annotations

from pathlib import Path

import click


def _check_address(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    if value is None:
        return None
    if value and Path(value).exists():  # `--ray data -o out` took the input folder as the address
        raise click.BadParameter(f"--ray: {value!r} is a file or folder, not a Ray address; put --ray after the "
                                 f"inputs, or write --ray=ADDRESS")
    from adamorph.ray_pool import check_reachable, import_ray  # noqa: PLC0415

    import_ray()  # missing Ray or a dead address: a one-line error before any work starts
    if value:
        check_reachable(value)
    return value


ray_option = click.option(
    "--ray", "ray_address", is_flag=False, flag_value="", default=None, metavar="[ADDRESS]",
    callback=_check_address,
    help="Run the clips as Ray tasks: alone, a local Ray (or the cluster RAY_ADDRESS names); with an "
         "address, that cluster (auto, ray://HOST:10001). --workers then caps the tasks in flight. "
         "Needs `pip install 'adamorph[ray]'` and the same paths on every node.")
