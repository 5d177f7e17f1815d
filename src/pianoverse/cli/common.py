"""What every command group shares: the one error exit (``fail``, ``reported``) and the exit codes.

Exit codes, the same in every group: 0 = done, ``FAILED`` (1) = the work failed (a build, a download, a
rejected file, a failed check), ``USAGE`` (2) = bad usage or input (a flag, a config, a path, a song). Expected
errors print one ``error: ...`` line on stderr, never a traceback: every one of them derives from
:class:`pianoverse.errors.PianoverseError`, which carries its exit code.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import NoReturn

import click
import typer

from pianoverse.errors import FAILED, USAGE, PianoverseError

__all__ = ["FAILED", "USAGE", "fail", "reported"]


def fail(message: str, code: int = FAILED) -> NoReturn:
    """Print ``error: message`` (red, stderr) and exit with ``code`` (FAILED or USAGE)."""
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code)


@contextmanager
def reported(*also: type[Exception], code: int = USAGE) -> Iterator[None]:
    """Turn a :class:`PianoverseError` raised inside the block into ``fail(message, its exit code)``.

    ``also`` are other exception types (a third-party library's, a built-in one a command has always turned
    into one line) reported the same way with exit ``code``; a ``typer.Exit`` from inside passes through.
    """
    try:
        yield
    except PianoverseError as e:
        fail(str(e), e.exit_code)
    except (typer.Exit, typer.Abort, click.exceptions.Exit, click.exceptions.Abort):
        raise
    except also as e:
        fail(str(e), code)
