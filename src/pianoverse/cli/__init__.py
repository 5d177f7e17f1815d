"""The ``pianoverse`` command: a thin layer over the library, one module per command group.

Each group module exposes ``register(app)``; heavy imports (torch, lerobot, mujoco) happen inside the
commands, so ``pianoverse --help`` stays fast.
"""

from __future__ import annotations

import importlib

import typer

from pianoverse import __version__

app = typer.Typer(
    name="pianoverse",
    help="Dexterous robotic piano playing at scale: songs, env, specialists, datasets, policies, eval.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Order = the pipeline order shown by --help.
_GROUPS = [
    "songs",
    "env",
    "specialist",
    "dataset",
    "train",
    "policy",
    "eval",
    "compare",
    "follow",
    "harmony",
    "demo",
]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"pianoverse {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version."
    ),
) -> None:
    """pianoverse command line."""


for _name in _GROUPS:
    importlib.import_module(f"pianoverse.cli.{_name}").register(app)
