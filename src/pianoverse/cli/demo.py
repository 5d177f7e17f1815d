"""``pianoverse demo``: the README's main job."""

from __future__ import annotations

from pathlib import Path

import typer

from pianoverse.cli.common import reported


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(
        recipe: Path | None = typer.Option(
            None, "--recipe", help="Demo recipe (stages and sizes; default: the packaged recipes/demo.yaml)."
        ),
        out: Path | None = typer.Option(None, "--out", help="Output folder (default: the recipe's `out`)."),
        seed: int | None = typer.Option(
            None,
            "--seed",
            help="The FMT's training and DAgger seed (default: the recipe's train.seed, else the training "
            "recipe's). Its training, DAgger, eval and summary go to <out>/<stage>_seed<N>; the dataset and the "
            "reference rows are shared.",
        ),
    ) -> None:
        """Catalogue → specialists → RP1M → DAgger → RP1M++ → FMT → eval in/OOD → report, on built-in defaults."""
        from pianoverse.pipelines.demo import run_demo

        with reported():  # a bad recipe or folder (DemoError): exit 2; a failed stage (DemoFailed): exit 1
            run_demo(recipe, out, seed=seed)
