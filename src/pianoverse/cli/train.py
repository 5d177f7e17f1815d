"""``pianoverse train RECIPE.yaml [--resume] [--dry-run] [--key=value ...]`` (see pianoverse.train.recipe)."""

from __future__ import annotations

import os
from pathlib import Path

import typer

from pianoverse.cli.common import reported
from pianoverse.policies.checkpoint import LAST


def register(app: typer.Typer) -> None:
    @app.command("train", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
    def train(
        ctx: typer.Context,
        recipe: Path = typer.Argument(..., help="Recipe YAML, e.g. recipes/train_fmt_cpu.yaml."),
        resume: bool = typer.Option(False, "--resume", help=f"Continue from OUTPUT_DIR/{LAST}."),
        dry_run: bool = typer.Option(
            False,
            "--dry-run",
            help="Print the command that would run (lerobot-train or the train loop) and exit.",
        ),
    ) -> None:
        """Train a policy (fmt, fm_unet, ddim_unet) from a recipe; extra --key=value flags override it."""
        from pianoverse.train.recipe import command_line, run

        with reported():  # a bad recipe or flag (RecipeError, UnsupportedConfigError): exit 2
            if dry_run:
                typer.echo(command_line(recipe, ctx.args, resume))
                return
            out = run(recipe, ctx.args, resume)
        if os.environ.get("RANK", "0") == "0":  # under accelerate / torchrun, one line for the whole run
            typer.echo(f"checkpoints in {out / 'checkpoints'}")
