"""The ``adamorph`` command: parse arguments, call the library, print. Nothing else lives here."""

from __future__ import annotations

import sys

import click

from adamorph import __version__
from adamorph.errors import InputError, describe_os_error


class AdamorphGroup(click.Group):
    """Turns every bad-input error into one line on stderr and exit code 2 (tracebacks: --debug)."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except (InputError, OSError) as exc:
            if ctx.obj and ctx.obj.get("debug"):
                raise
            message = str(exc) if isinstance(exc, InputError) else describe_os_error(exc)
            click.echo(f"adamorph: error: {message}", err=True)
            ctx.exit(2)
        except click.BadParameter as exc:  # a value the user gave (a file where a folder goes, ...)
            if isinstance(exc, click.MissingParameter) or (ctx.obj and ctx.obj.get("debug")):
                raise  # a missing argument keeps click's usage text
            click.echo(f"adamorph: error: {' '.join(exc.format_message().split())}", err=True)
            ctx.exit(2)


@click.group(cls=AdamorphGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="adamorph")
@click.option("--debug", is_flag=True, help="Show full tracebacks instead of one-line errors.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """adamorph: retarget human motion onto many humanoid robots with one model.

    \b
    Examples:
      adamorph convert examples/data/walk.bvh -o out/
      adamorph info out/walk.mcap
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def _register() -> None:
    from adamorph_cli import (  # noqa: PLC0415 - avoid import cycles
        adapt_cmd, convert_cmd, dataset_cmd, ik_cmd, info_cmd, metrics_cmd, prompts_cmd, render_cmd, retarget_cmd,
        robots_cmd, train_cmd, view_cmd,
    )

    cli.add_command(convert_cmd.convert)
    cli.add_command(info_cmd.info)
    cli.add_command(ik_cmd.ik)
    cli.add_command(dataset_cmd.dataset)
    cli.add_command(metrics_cmd.metrics)
    cli.add_command(robots_cmd.robots)
    cli.add_command(view_cmd.view)
    cli.add_command(render_cmd.render)
    cli.add_command(train_cmd.train)
    cli.add_command(retarget_cmd.retarget)
    cli.add_command(prompts_cmd.prompts)
    cli.add_command(adapt_cmd.adapt)


_register()


def main() -> None:  # pragma: no cover - console entry point alternative
    sys.exit(cli())


if __name__ == "__main__":  # pragma: no cover
    main()
