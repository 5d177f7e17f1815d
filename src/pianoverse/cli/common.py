"""What every command group shares: the one error exit (``fail``) and the exit codes.

Exit codes, the same in every group: 0 = done, ``FAILED`` (1) = the work failed (a build, a download, a
rejected file, a failed check), ``USAGE`` (2) = bad usage or input (a flag, a config, a path, a song). Expected
errors print one ``error: ...`` line on stderr, never a traceback.
"""

from __future__ import annotations

from typing import NoReturn

import typer

FAILED = 1
USAGE = 2


def fail(message: str, code: int = FAILED) -> NoReturn:
    """Print ``error: message`` (red, stderr) and exit with ``code`` (FAILED or USAGE)."""
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code)
