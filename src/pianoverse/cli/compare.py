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
        list[str] | None,
        Opt(
            "--dataset-root",
            help="A local dataset folder: DIR for the recipe's (first) dataset, or NAME=DIR for one of its "
            "datasets (repeatable); overrides the recipe's root.",
        ),
    ] = None,
    cells: Annotated[
        list[str] | None,
        Opt(
            "--cells",
            help="Run only the cells whose folder name (cells/<model>__<size>[__<dataset>][__seed<N>]) matches "
            "this shell glob (repeatable), e.g. --cells '*__seed1000'; the table has those cells. A later run "
            "without it skips them.",
        ),
    ] = None,
) -> None:
    """Train each cell (model x dataset x training-set size x seed), evaluate in- and out-of-distribution,
    tabulate over seeds beside the paper's figures (resumable)."""
    from pianoverse.pipelines.compare import CompareError, load_compare_recipe, run_compare, select_cells

    with reported(ValueError, FileNotFoundError, RuntimeError, code=USAGE):
        cfg = load_compare_recipe(recipe)
        if out is not None:
            cfg.out = str(out)
        for given in dataset_root or []:
            name, sep, root = given.partition("=")
            if not sep:
                name, root = "", given
            if sep and name not in cfg.datasets:
                raise CompareError(
                    f"--dataset-root {given}: the recipe has no dataset {name!r} ({list(cfg.datasets)})"
                )
            (cfg.datasets[name] if sep else cfg.dataset)["root"] = root
        if cells:
            select_cells(cfg, cells)
        result = run_compare(cfg)
    typer.echo(result.markdown)
    typer.echo(
        f"wrote {result.files['md']}, {result.files['csv']}, {result.files['json']}, {result.files['png']}"
    )


def register(app: typer.Typer) -> None:
    app.command("compare")(compare_command)
