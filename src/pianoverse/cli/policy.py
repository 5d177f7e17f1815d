"""``pianoverse policy``: push a trained policy to the Hub, download one, list the presets."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from pianoverse.cli.common import USAGE, fail, reported

policy_app = typer.Typer(
    help="Policies (fmt, fm_unet, ddim_unet): Hub push/download, presets.", no_args_is_help=True
)


@policy_app.command("push")
def push(
    folder: Path = typer.Argument(
        ..., help="A pretrained_model folder (config.json, model.safetensors, processors)."
    ),
    repo_id: str = typer.Option(..., "--repo-id", help="ORG/NAME on the Hub."),
    revision: str | None = typer.Option(None, "--revision", help="Branch to upload to (created if missing)."),
    tag: str | None = typer.Option(None, "--tag", help="Tag the uploaded commit (e.g. v1.0)."),
    private: bool = typer.Option(False, "--private", help="Create the repo private."),
    evals: list[Path] = typer.Option(
        [],
        "--eval",
        help="An eval_info.json, or a folder with eval_*/eval_info.json (a compare cell): the card's eval table. "
        "Repeatable.",
    ),
) -> None:
    """Upload a policy folder with a model card filled from policies/MODEL_CARD_TEMPLATE.md."""
    from huggingface_hub.errors import HfHubHTTPError

    from pianoverse.policies.hub import push_policy

    with reported(
        FileNotFoundError, HfHubHTTPError, code=USAGE
    ):  # and PolicyLoadError / CardEvalError: exit 2
        commit = push_policy(folder, repo_id, revision=revision, tag=tag, private=private, evals=evals)
    typer.echo(
        f"pushed {folder} to {repo_id}@{revision or 'main'} (commit {commit}{', tag ' + tag if tag else ''})"
    )


@policy_app.command("download")
def download(
    repo_id: str = typer.Argument(..., help="ORG/NAME on the Hub."),
    revision: str | None = typer.Option(None, "--revision", help="Branch, tag or commit."),
    out: Path | None = typer.Option(None, "--out", help="Folder to write to (default: the Hub cache)."),
) -> None:
    """Fetch a pretrained policy: config, safetensors weights, processors and model card."""
    from pianoverse.policies.hub import download_policy

    # PolicyDownloadError (no such repo or revision, no Hub): exit 1, as `dataset pull`;
    # PolicyLoadError (the repo holds something that is not a loadable policy): bad input, exit 2
    with reported():
        path = download_policy(repo_id, revision=revision, out=out)
    typer.echo(str(path))


@policy_app.command("presets")
def presets() -> None:
    """List the policy presets (policies/presets/*.json) that recipes refer to."""
    from pianoverse.resources import presets_dir

    presets = presets_dir()
    if not presets.is_dir():
        fail(f"{presets}: presets folder not found (a broken install: reinstall pianoverse)")
    for p in sorted(presets.glob("*.json")):
        data = json.loads(p.read_text())
        typer.echo(f"{p.stem:18s} {data.get('type', '?'):10s} {data.get('_comment', '')}")


def register(app: typer.Typer) -> None:
    app.add_typer(policy_app, name="policy")
