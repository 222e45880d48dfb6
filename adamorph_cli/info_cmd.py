"""``adamorph info``."""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console
from rich.table import Table


@click.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path, dir_okay=False))
def info(files: tuple[Path, ...]) -> None:
    """Show topics, message counts, duration, fps, subject and metadata of MCAP logs.

    \b
    Examples:
      adamorph info out/bandai_walk.mcap
      adamorph info out/*.mcap
    """
    from adamorph.io.mcap_human import summarize_mcap  # noqa: PLC0415

    console = Console()
    for path in files:
        summary = summarize_mcap(path)
        console.print(f"[bold]{path}[/bold]")
        overview = Table(show_header=False, box=None, pad_edge=False)
        for key in ("clip_name", "subject", "duration_s", "fps", "message_count", "chunk_count"):
            value = summary.get(key)
            if value not in (None, ""):
                overview.add_row(key, f"{value:.3f}" if isinstance(value, float) else str(value))
        console.print(overview)
        topics = Table("topic", "schema", "messages", title="channels", title_justify="left")
        for topic in summary["topics"]:
            topics.add_row(topic["topic"], topic["schema"], str(topic["message_count"]))
        console.print(topics)
        meta = Table("key", "value", title="metadata", title_justify="left")
        for name, record in summary.get("metadata", {}).items():
            for key, value in record.items():
                meta.add_row(f"{name}.{key}", value)
        console.print(meta)
