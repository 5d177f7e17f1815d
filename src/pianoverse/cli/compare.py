"""``pianoverse compare RECIPE.yaml``: the scaling study (models x training-set sizes), resumable."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pianoverse.cli.common import USAGE, reported

Opt = typer.Option


def compare_command(
    recipe: Annotated[
        Path, typer.Argument(help="A comparison recipe (recipes/compare.yaml, compare_cpu.yaml).")
    ],
    out: Annotated[Path | None, Opt("--out", help="Output dir (default: the recipe's out).")] = None,
    dataset_root: Annotated[
        Path | None, Opt("--dataset-root", help="Local dataset folder (overrides the recipe's dataset.root).")
    ] = None,
) -> None:
    """Train each model on each training-set size, evaluate in- and out-of-distribution, tabulate (resumable)."""
    from pianoverse.pipelines.compare import load_compare_recipe, run_compare

    with reported(ValueError, FileNotFoundError, RuntimeError, code=USAGE):
        cfg = load_compare_recipe(recipe)
        if out is not None:
            cfg.out = str(out)
        if dataset_root is not None:
            cfg.dataset["root"] = str(dataset_root)
        result = run_compare(cfg)
    typer.echo(result.markdown)
    typer.echo(
        f"wrote {result.files['md']}, {result.files['csv']}, {result.files['json']}, {result.files['png']}"
    )


def register(app: typer.Typer) -> None:
    app.command("compare")(compare_command)
