"""The one base of every error a user can meet, so the CLI can turn any of them into one line.

A library function raises a subclass; ``pianoverse.cli.common.reported`` catches :class:`PianoverseError` and
prints ``error: <message>`` with the class's exit code, never a traceback. The two families say whose fault it
was: :class:`InputError` (a flag, a file, a config, a song: exit 2) and :class:`WorkFailed` (the input was fine,
the work was not: a build, a download, a check: exit 1). Both also derive from the built-in type that callers
caught before (``ValueError``, ``RuntimeError``), so ``except ValueError`` keeps working.
"""

from __future__ import annotations

FAILED = 1  # the work failed
USAGE = 2  # bad usage or input


class PianoverseError(Exception):
    """Base of pianoverse's expected errors; ``exit_code`` is what the CLI exits with."""

    exit_code: int = USAGE


class InputError(PianoverseError, ValueError):
    """Bad input: a file, a field, a flag or a name that cannot be used as given."""

    exit_code = USAGE


class WorkFailed(PianoverseError, RuntimeError):
    """The input was valid, but the work it asked for failed."""

    exit_code = FAILED
