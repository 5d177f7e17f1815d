"""``pianoverse specialist``: train, evaluate, fan out and share per-song DroQ specialists.

Thin: each command parses flags into a :class:`pianoverse.rl.specialist.SpecialistConfig` (a recipe YAML plus
overrides) and calls the library.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer

from pianoverse.cli.common import FAILED, USAGE, fail, reported
from pianoverse.errors import PianoverseError

specialist_app = typer.Typer(
    name="specialist",
    help="Per-song specialists: DroQ (RP1M recipe: train, train-many, eval, push, pull) and plan (computed).",
    no_args_is_help=True,
)

# Huge, resume-only files stay local unless asked for.
CHECKPOINT_PATTERNS = ["checkpoints/*", "checkpoints/**"]


# Commands that take a recipe also take LeRobot-style field flags after their own: --residual.scale=0.03
EXTRA_FLAGS = {"allow_extra_args": True, "ignore_unknown_options": True}


@contextmanager
def _bad_input() -> Iterator[None]:
    """One ``error:`` line, no traceback: pianoverse's errors with their exit code (``reported``), and as bad
    input (exit 2) a ValueError, which a recipe or config.json the config reader rejects and a song the env
    cannot resolve raise."""
    with reported():
        try:
            yield
        except ValueError as e:
            if isinstance(e, PianoverseError):
                raise
            fail(str(e), USAGE)


def _config(recipe: Path | None, sets: list[str], **overrides: Any):
    from pianoverse.rl.specialist import load_recipe

    with _bad_input():
        return load_recipe(recipe, sets, **overrides)


def resolve_songs(selector: str) -> list[str]:
    """Song ids for a SELECTOR (:func:`pianoverse.music.select`); a bad one exits 2 naming the item."""
    from pianoverse.music.selector import SelectionError, select

    try:
        return select(selector)
    except SelectionError as e:
        fail(f"--songs {selector!r}: {e}", USAGE)


@specialist_app.command("train", context_settings=EXTRA_FLAGS)
def train_command(
    ctx: typer.Context,
    out: Annotated[
        Path,
        typer.Option("--out", help="Run directory (config.json, model.safetensors, curve, checkpoints)."),
    ],
    song: Annotated[
        str | None,
        typer.Option(
            "--song", help="Segment id, robopianist/<Piece> or a .mid path (default: the recipe's)."
        ),
    ] = None,
    recipe: Annotated[
        Path | None,
        typer.Option("--recipe", help="Recipe YAML (default: RP1M's, = recipes/specialist_droq.yaml)."),
    ] = None,
    steps: Annotated[int | None, typer.Option("--steps", help="Total env steps (RP1M: 8M).")] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", help="Run seed (torch, numpy and env resets).")
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue from the last checkpoint in --out.")
    ] = False,
    max_wall_time: Annotated[
        float | None, typer.Option("--max-wall-time", help="Stop (checkpointed) after this many seconds.")
    ] = None,
) -> None:
    """Train one specialist with a progress bar, periodic evaluation and atomic checkpoints.

    Any recipe field can be set after the flags, LeRobot-style: ``--residual.scale=0.03 --droq.batch_size=256``.
    """
    from rich.console import Console

    from pianoverse.rl.specialist import train

    cfg = _config(recipe, ctx.args, song=song, steps=steps, seed=seed, max_wall_time_s=max_wall_time)
    if not cfg.song and cfg.env_id.startswith("pianoverse/"):
        fail("no song: pass --song or set 'song' in the recipe", USAGE)
    with _bad_input():
        res = train(cfg, out, resume=resume)
    Console().print_json(json.dumps(res.metrics))


@specialist_app.command("eval")
def eval_command(
    path: Annotated[Path, typer.Argument(help="A specialist directory (config.json + model.safetensors).")],
    episodes: Annotated[int, typer.Option("--episodes", help="Episodes (seeds seed..seed+N-1).")] = 1,
    song: Annotated[
        str | None, typer.Option("--song", help="Evaluate on another song than the one it was trained on.")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the first episode.")] = 0,
    stochastic: Annotated[
        bool, typer.Option("--stochastic", help="Sample actions instead of the mean action.")
    ] = False,
    prior: Annotated[
        bool,
        typer.Option(
            "--prior",
            help="A residual specialist: also roll out its prior alone (zero residual), same seeds.",
        ),
    ] = False,
    offsets: Annotated[
        int,
        typer.Option(
            "--offsets",
            help="Evaluate from N fixed hand offsets evenly over robopianist's +-5 cm (one deterministic episode "
            "each, the training env otherwise) instead of --episodes seeds; 0 = off.",
            min=0,
        ),
    ] = 0,
) -> None:
    """Roll out a trained specialist (mean action) and print return and key precision / recall / F1.

    ``--prior`` puts a residual specialist's IK prior beside it, term by term: whether a residual's return gain
    is key presses or another reward term shows there.
    """
    import dataclasses

    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from pianoverse.rl.specialist import evaluate, load_specialist, make_env

    with _bad_input():
        sp = load_specialist(path)
    if prior and sp.config.residual is None:
        fail(f"--prior: {path} is a plain specialist; only a residual specialist has a prior", USAGE)
    cfg = dataclasses.replace(sp.config, song=song) if song else sp.config
    if offsets:
        if stochastic:
            fail("--offsets plays the mean action from each offset; drop --stochastic", USAGE)
        _offsets_table(sp, cfg, offsets, prior, path)
        return
    env = make_env(cfg)  # a residual specialist's env wraps its prior: there the residual actor acts alone
    actor = getattr(sp, "residual", sp)
    rng = np.random.default_rng(seed)
    rows = {
        "specialist": evaluate(
            lambda o: actor.act(o, deterministic=not stochastic, rng=rng), env, episodes, seed
        )
    }
    if prior:
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        rows["prior (zero residual)"] = evaluate(lambda o: zero, env, episodes, seed)
    env.close()
    console = Console()
    title = f"{path} on {cfg.song or cfg.env_id} ({episodes} episode(s))"
    first = rows["specialist"]
    terms = [k for k in first if k.startswith("eval_r_")]  # the reward terms: a table of their own
    for name, keys in ((title, [k for k in first if k not in terms]), ("reward terms (sums)", terms)):
        if keys:
            table = Table(title=name)
            for k in ["policy", *keys] if prior else keys:
                table.add_column(k)
            for label, m in rows.items():
                cells = [f"{m[k]:.4f}" for k in keys]
                table.add_row(*([label, *cells] if prior else cells))
            console.print(table)


def _offsets_table(sp, cfg, n: int, prior: bool, path: Path) -> None:
    """``specialist eval --offsets N``: per-offset F1 (and the prior's), then the grid's summary."""
    from rich.console import Console
    from rich.table import Table

    from pianoverse.env.options import offset_grid
    from pianoverse.rl.specialist import evaluate_offsets, summarise

    try:
        rows = evaluate_offsets(sp, offset_grid(n), prior=prior, config=cfg)
    except ValueError as e:
        fail(f"{path}: {e}", USAGE)
    table = Table(title=f"{path} on {cfg.song or cfg.env_id}: {n} hand offsets")
    policies = ["specialist", "prior"] if prior else ["specialist"]
    table.add_column("offset (m)")
    for p in policies:
        table.add_column(f"{p} F1 (P / R)")
    if prior:
        table.add_column("difference")
    for off in sorted({r["offset"] for r in rows}):
        by = {r["policy"]: r for r in rows if r["offset"] == off}
        cells = [f"{by[p]['f1']:.3f} ({by[p]['precision']:.2f} / {by[p]['recall']:.2f})" for p in policies]
        diff = [f"{by['specialist']['f1'] - by['prior']['f1']:+.3f}"] if prior else []
        table.add_row(f"{off:+.4f}", *cells, *diff)
    console = Console()
    console.print(table)
    s = summarise(rows)
    line = f"F1 mean {s['specialist_mean']:.3f}, median {s['specialist_median']:.3f}"
    if prior:
        line += (
            f"; prior mean {s['prior_mean']:.3f}, median {s['prior_median']:.3f}; difference "
            f"{s['diff_mean']:+.3f} +- {s['diff_se']:.3f} (SE), above the prior on {int(s['above_prior'])} of {n}"
        )
    console.print(line)


@specialist_app.command("train-many", context_settings=EXTRA_FLAGS)
def train_many_command(
    ctx: typer.Context,
    songs: Annotated[str, typer.Option("--songs", help="Split name, source, or comma-separated song ids.")],
    out: Annotated[Path, typer.Option("--out", help="Root dir: one subdir per song + manifest.json.")],
    workers: Annotated[int, typer.Option("--workers", help="Parallel songs (one core each).")] = 1,
    backend: Annotated[str, typer.Option("--backend", help="local (process pool) or ray.")] = "local",
    address: Annotated[
        str | None,
        typer.Option("--address", help="Ray cluster address (ray backend; default: start a local one)."),
    ] = None,
    steps: Annotated[int | None, typer.Option("--steps", help="Env steps per song.")] = None,
    recipe: Annotated[Path | None, typer.Option("--recipe", help="Recipe YAML shared by all songs.")] = None,
    retries: Annotated[int, typer.Option("--retries", help="Extra tries for a failing song.")] = 1,
    seed: Annotated[int | None, typer.Option("--seed", help="Run seed for every song.")] = None,
    accept_stopped: Annotated[
        bool,
        typer.Option(
            "--accept-stopped", help="Count runs stopped by max_wall_time_s as done instead of resuming them."
        ),
    ] = False,
) -> None:
    """Train many specialists at once; rerunning skips finished songs and resumes unfinished (and stopped) ones.

    Recipe fields can be set after the flags, as for ``train``: ``--residual.scale=0.03``.
    """
    from rich.console import Console
    from rich.table import Table

    from pianoverse.rl.specialist import train_many
    from pianoverse.runners import TaskError

    cfg = _config(recipe, ctx.args, steps=steps, seed=seed)
    ids = resolve_songs(songs)
    with _bad_input():
        try:
            manifest = train_many(
                ids,
                cfg,
                out,
                workers=workers,
                backend=backend,
                retries=retries,
                address=address,
                accept_stopped=accept_stopped,
            )
        except TaskError as e:
            fail(str(e), USAGE)
    table = Table(title=f"{out / 'manifest.json'}")
    for col in ("song", "status", "attempts", "f1", "error"):
        table.add_column(col)
    failed = 0
    for sid in ids:
        e = manifest["songs"][sid]
        f1 = (e.get("metrics") or {}).get("f1")
        err = (e.get("error") or "").strip().splitlines()
        table.add_row(sid, e["status"], str(e.get("attempts", 0)), "-" if f1 is None else f"{f1:.3f}",
                      err[0][:80] if err else "")  # fmt: skip
        failed += e["status"] not in (("done", "stopped") if accept_stopped else ("done",))
    Console().print(table)
    if failed:
        raise typer.Exit(FAILED)


@specialist_app.command("push")
def push_command(
    path: Annotated[Path, typer.Argument(help="A specialist directory.")],
    repo_id: Annotated[str, typer.Option("--repo-id", help="Hub model repo, ORG/NAME.")],
    private: Annotated[bool, typer.Option("--private", help="Create the repo as private.")] = False,
    with_checkpoints: Annotated[
        bool, typer.Option("--with-checkpoints", help="Also upload checkpoints/ (replay: GBs).")
    ] = False,
) -> None:
    """Upload a specialist (config, weights, curve, metrics) to a Hub model repo."""
    from huggingface_hub import HfApi

    from pianoverse.rl.specialist import load_specialist

    with _bad_input():
        load_specialist(path)  # refuse to push something that does not load
    api = HfApi()
    api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
    info = api.upload_folder(
        folder_path=str(path),
        repo_id=repo_id,
        repo_type="model",
        commit_message="Upload pianoverse DroQ specialist",
        ignore_patterns=None if with_checkpoints else CHECKPOINT_PATTERNS,
    )
    typer.echo(f"pushed {path} -> {repo_id} ({getattr(info, 'oid', info)})")


@specialist_app.command("pull")
def pull_command(
    repo_id: Annotated[str, typer.Argument(help="Hub model repo, ORG/NAME.")],
    out: Annotated[Path, typer.Option("--out", help="Directory to download the specialist into.")],
    revision: Annotated[str | None, typer.Option("--revision", help="Branch, tag or commit.")] = None,
) -> None:
    """Download a specialist from the Hub and check that it loads."""
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import HfHubHTTPError, LocalEntryNotFoundError

    from pianoverse.rl.specialist import load_specialist

    try:
        snapshot_download(repo_id, repo_type="model", revision=revision, local_dir=str(out),
                          ignore_patterns=CHECKPOINT_PATTERNS)  # fmt: skip
    except LocalEntryNotFoundError:
        fail(f"{repo_id}: the Hub is not reachable and the specialist is not in the local cache")
    except HfHubHTTPError as e:
        fail(f"{repo_id}: {str(e).splitlines()[0]}")
    try:
        sp = load_specialist(out)
    except (FileNotFoundError, ValueError) as e:
        fail(f"pulled {repo_id} but it does not load: {e}")
    typer.echo(
        f"pulled {repo_id} -> {out} (song {sp.config.song!r}, obs {sp.obs_dim}, action {sp.action_dim})"
    )


def register(app: typer.Typer) -> None:
    from pianoverse.cli.plan import plan_command

    specialist_app.command("plan")(plan_command)
    app.add_typer(specialist_app, name="specialist")
