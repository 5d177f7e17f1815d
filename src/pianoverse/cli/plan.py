"""``pianoverse specialist plan``: compute a plan specialist for one song (no training), resumably."""

from __future__ import annotations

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
) -> None:
    """Plan the whole song (fingering, hand paths), then learn its corrections on the simulator.

    Writes metrics.json with the key F1 of every iteration; the best iteration is the one saved. A killed run
    continues from its last finished iteration when run again with the same --out.
    """
    from rich.console import Console

    from pianoverse.control.plan.config import PlanConfig
    from pianoverse.control.plan.store import compute

    console = Console()
    with reported(ValueError, FileNotFoundError, code=USAGE):
        cfg = PlanConfig.from_json(options) if options else PlanConfig()
        if iterations is not None:
            cfg = PlanConfig.from_dict({**cfg.to_dict(), "iterations": iterations})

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
