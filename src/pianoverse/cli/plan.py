"""``pianoverse specialist plan``: compute a plan specialist for one song (no training), resumably."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from pianoverse.cli.common import USAGE, reported


def plan_command(
    song: Annotated[str, typer.Option("--song", help="Segment id, robopianist/<Piece> or a .mid path.")],
    out: Annotated[
        Path,
        typer.Option("--out", help="Plan directory (config.json, plan.npz, metrics.json); resumed if there."),
    ],
    iterations: Annotated[
        int | None,
        typer.Option("--iterations", min=0, help="Learning iterations after the plan (default 3)."),
    ] = None,
    options: Annotated[
        str | None,
        typer.Option("--plan-options", help="PlanConfig fields as JSON, e.g. '{\"slide_gain\": 0.5}'."),
    ] = None,
    recipe: Annotated[
        Path | None,
        typer.Option("--recipe", help="YAML of PlanConfig fields (recipes/specialist_plan.yaml); flags win."),
    ] = None,
) -> None:
    """Plan the whole song (fingering, hand paths), then learn its corrections on the simulator.

    Writes metrics.json with the key F1 of every iteration; the best iteration is the one saved. A killed run
    continues from its last finished iteration when run again with the same --out.
    """
    from rich.console import Console

    from pianoverse.config import read_mapping
    from pianoverse.control.plan.config import PlanConfig
    from pianoverse.control.plan.store import compute
    from pianoverse.errors import InputError

    console = Console()
    with reported(ValueError, FileNotFoundError, code=USAGE):
        fields = read_mapping(recipe, "plan recipe", InputError) if recipe is not None else {}
        if options:
            PlanConfig.from_json(options)  # one-line errors for bad JSON or unknown fields
            fields.update(json.loads(options))
        if iterations is not None:
            fields["iterations"] = iterations
        cfg = PlanConfig.from_dict(fields)

        def progress(it) -> None:
            console.print(
                f"iteration {it.index}: key F1 {it.f1:.3f}, onset F1 {it.onset_f1:.3f} ({it.cpu_s:.0f} CPU-s)"
            )

        saved = compute(song, out, cfg, progress=progress)
    best = saved.history[saved.best]
    console.print(
        f"{song}: best iteration {saved.best}, key F1 {best.f1:.3f}, onset F1 {best.onset_f1:.3f}; "
        f"{saved.cpu_s:.0f} CPU-s in all; wrote {out / 'metrics.json'}"
    )
