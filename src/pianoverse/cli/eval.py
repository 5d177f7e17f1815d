"""``pianoverse eval``: replay a policy over songs, write eval_info.json + report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pianoverse.cli.common import USAGE, reported

POLICY_HELP = (
    "Checkpoint dir / Hub repo (LeRobot fmt, fm_unet, ...), a specialist dir, or 'zero' / 'random' / 'ik'."
)


Opt = typer.Option


def eval_command(
    policy: Annotated[str | None, Opt("--policy", help=POLICY_HELP)] = None,
    songs: Annotated[
        str | None, Opt("--songs", help="Splits (in, ood-100, train-12) and/or task ids, comma-separated.")
    ] = None,
    out: Annotated[
        Path | None, Opt("--out", help="Output dir: eval_info.json, report.md/html, plots/.")
    ] = None,
    recipe: Annotated[
        Path | None, Opt("--recipe", help="An eval recipe (recipes/eval.yaml); flags override it.")
    ] = None,
    episodes: Annotated[
        int | None,
        Opt(
            "--episodes",
            help="Episodes per song (default 1). The env is deterministic: a deterministic policy plays the same "
            "episode each time unless the recipe's env sets randomize_hand_positions: true.",
        ),
    ] = None,
    workers: Annotated[int | None, Opt("--workers", help="Parallel worker processes (default 1).")] = None,
    batch_envs: Annotated[
        int | None,
        Opt(
            "--batch-envs",
            help="Episodes stepped in lockstep per process, one batched policy call (default 1).",
        ),
    ] = None,
    max_steps: Annotated[
        int | None, Opt("--max-steps", help="Cap each episode at this many control steps.")
    ] = None,
    video: Annotated[
        bool | None, Opt("--video/--no-video", help="MP4 of episode 0 of the first songs.")
    ] = None,
    audio: Annotated[
        bool | None, Opt("--audio/--no-audio", help="WAV of the played notes (fluidsynth).")
    ] = None,
    media_songs: Annotated[
        int | None, Opt("--media-songs", help="Songs that get video/audio (default 2).")
    ] = None,
    seed: Annotated[int | None, Opt("--seed", help="Seed of episode 0 (episode i uses seed + i).")] = None,
    device: Annotated[
        str | None, Opt("--device", help="torch device for LeRobot policies (default cpu).")
    ] = None,
    backend: Annotated[str | None, Opt("--backend", help="Runner backend: local (processes) or ray.")] = None,
    ik_options: Annotated[
        str | None,
        Opt("--ik-options", help="IKConfig fields of --policy ik as JSON, e.g. '{\"press_lead\": 2}'."),
    ] = None,
    report: Annotated[bool, Opt("--report/--no-report", help="Write report.md/html with plots.")] = True,
) -> None:
    """Replay a policy in the MuJoCo piano env and score it (per-step key P/R/F1, sustain, onsets)."""
    from pianoverse.eval.config import EvalConfig

    flags = {
        **{"policy": policy, "songs": songs, "out": str(out) if out else None, "episodes": episodes},
        **{
            "workers": workers,
            "batch_envs": batch_envs,
            "max_steps": max_steps,
            "video": video,
            "audio": audio,
            "media_songs": media_songs,
        },
        **{"seed": seed, "device": device, "backend": backend},
    }
    with reported(ValueError, FileNotFoundError, TypeError, RuntimeError, code=USAGE):
        if ik_options is not None:
            from pianoverse.control.ik import options_from_json

            flags["ik"] = options_from_json(ik_options)
        cfg = EvalConfig.from_yaml(recipe) if recipe else EvalConfig()
        cfg = cfg.override({k: v for k, v in flags.items() if v is not None})
        cfg.check()
        info = cfg.run(report=report)
    _print_summary(info, cfg.policy, Path(cfg.out), report)


def _print_summary(info: dict, policy: str, out: Path, report: bool) -> None:
    """The F1 columns of the summary table (the rest is in report.md) and the files written."""
    from rich.console import Console
    from rich.table import Table

    from pianoverse.eval.report import summary_table

    console = Console()
    rows = [r[:10] for r in summary_table(info)]
    table = Table(title=f"eval of {policy}")
    for col in ["split", "songs", "eps", "F1", "F1 med", "F1 SD songs", "F1 IQR", "F1 SD eps", "P", "R"]:
        table.add_column(col, no_wrap=True)
    for row in rows[1:]:
        table.add_row(*row)
    console.print(table)
    console.print(f"wrote {out / 'eval_info.json'}" + (f" and {out / 'report.md'}" if report else ""))


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_command)
