"""``adamorph prompts``: the learned robot prompts, as the paper analyses them."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.option("--checkpoint", type=click.Path(path_type=Path), default=None,
              help="Model checkpoint (default: the model shipped with adamorph).")
@click.option("-o", "--output", type=click.Path(path_type=Path, file_okay=False), required=True,
              help="Folder for prompt_cosine.png, prompt_cosine.csv and prompt_tsne.png.")
def prompts(checkpoint: Path | None, output: Path) -> None:
    """Cosine-similarity matrix of the robots' pooled prompts and a t-SNE of all prompt tokens.

    \b
    Examples:
      adamorph prompts -o out/prompts
      adamorph prompts --checkpoint runs/small/model.safetensors -o out/prompts_small
    """
    from adamorph.model.checkpoint import load_checkpoint  # noqa: PLC0415
    from adamorph.viz.prompts import write_prompt_analysis  # noqa: PLC0415

    for path in write_prompt_analysis(load_checkpoint(checkpoint), output):
        click.echo(f"wrote {path}")
