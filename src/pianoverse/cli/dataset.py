"""``pianoverse dataset``: build RP1M / RP1M++ from a dataset card, verify it, push it to / pull it from the Hub."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pianoverse.cli.common import FAILED, reported

dataset_app = typer.Typer(
    help="RP1M / RP1M++ LeRobot v3.0 datasets: build from dataset_cards/, verify, push, pull.",
    no_args_is_help=True,
)


def register(app: typer.Typer) -> None:
    app.add_typer(dataset_app, name="dataset")


@dataset_app.command("build")
def build_cmd(
    card_dir: Annotated[
        Path, typer.Argument(help="A dataset card folder, e.g. dataset_cards/rp1m-plus-plus-tiny")
    ],
    out: Annotated[
        Path, typer.Option("--out", help="Where the dataset appears (atomically) when it is done.")
    ],
    workers: Annotated[int, typer.Option("--workers", help="Songs built in parallel.")] = 1,
    backend: Annotated[str, typer.Option("--backend", help="'local' (process pool) or 'ray'.")] = "local",
    address: Annotated[
        str | None, typer.Option("--address", help="Ray cluster address (backend ray).")
    ] = None,
    work_dir: Annotated[
        Path | None, typer.Option("--work-dir", help="Shards and specialists (default <out>.work).")
    ] = None,
    clean_work: Annotated[
        bool, typer.Option("--clean-work", help="Delete the work dir after success.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Check the card and print what would be built; run nothing.")
    ] = False,
) -> None:
    """Build the dataset a card defines; rerun the same command to resume an interrupted build."""
    from pianoverse.data.build import build, plan

    if dry_run:
        with reported():  # a bad card (SpecError): exit 2; a build that cannot proceed (BuildError): exit 1
            p = plan(card_dir, out, work_dir)
        for key, value in p.items():
            typer.echo(f"{key:>36}: {', '.join(value) if isinstance(value, list) else value}")
        return
    with reported(FileNotFoundError, code=FAILED):
        res = build(
            card_dir,
            out,
            workers=workers,
            backend=backend,
            address=address,
            work_dir=work_dir,
            progress=not quiet,
            clean_work=clean_work,
        )
    rep = res.report
    if res.already_built:
        typer.echo(f"{res.out} is already built from this spec; nothing to do")
        return
    e = rep["episodes"]
    n_failed = sum(bool(s.get("failed")) for s in rep["songs"]["skipped"])
    failed = f", {n_failed} failed: rerun this command to retry them" if n_failed else ""
    typer.echo(
        f"built {rep['name']} {rep['version']} -> {res.out}: {rep['songs']['n_built']} songs "
        f"({rep['songs']['n_skipped']} skipped{failed}), {e['total']} episodes ({e['relabel']} relabelled), "
        f"{rep['frames']} frames, {rep['bytes']['per_frame']:.0f} B/frame; report: {res.out / 'build_report.md'}"
    )


@dataset_app.command("verify")
def verify_cmd(root: Annotated[Path, typer.Argument(help="A built dataset folder.")]) -> None:
    """Check schema, counts, episode ranges, stats, file checksums and the content (no NaN / Inf, no duplicated
    episodes, no normaliser dividing by a vanishing spread); non-zero exit on any problem."""
    from pianoverse.data.verify import verify

    problems = verify(root)
    if problems:
        for p in problems:
            typer.secho(p if p.startswith(str(root)) else f"{root}/{p}", fg=typer.colors.RED, err=True)
        raise typer.Exit(FAILED)
    typer.echo(f"{root}: ok")


@dataset_app.command("push")
def push_cmd(
    root: Annotated[Path, typer.Argument(help="A built dataset folder.")],
    repo_id: Annotated[str, typer.Option("--repo-id", help="ORG/NAME of the Hub dataset repo.")],
    private: Annotated[bool, typer.Option("--private")] = False,
    branch: Annotated[str | None, typer.Option("--branch")] = None,
) -> None:
    """Upload the dataset with its card and tag the commit v3.0 and <name>-v<version>."""
    from pianoverse.data.hub import push

    with reported():  # HubError: exit 1
        res = push(root, repo_id, private=private, branch=branch)
    typer.echo(f"pushed {root} -> {res['repo_id']} @ {res['commit'][:12]}, tags {', '.join(res['tags'])}")


@dataset_app.command("pull")
def pull_cmd(
    repo_id: Annotated[str, typer.Argument(help="ORG/NAME of the Hub dataset repo.")],
    out: Annotated[Path, typer.Option("--out")],
    revision: Annotated[
        str | None, typer.Option("--revision", help="A tag, branch or commit (default v3.0).")
    ] = None,
) -> None:
    """Download a dataset version, verify it and place it at --out."""
    from pianoverse.data.hub import pull

    with reported():  # HubError: exit 1
        path = pull(repo_id, out, revision=revision)
    typer.echo(f"pulled {repo_id}@{revision or 'v3.0'} -> {path}")
