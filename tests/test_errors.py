"""Every error a user can meet is a PianoverseError of one family, still the built-in type it always was, and the
CLI's ``reported()`` prints it as one ``error:`` line with its family's exit code."""

from __future__ import annotations

import importlib

import pytest
import typer
from typer.testing import CliRunner

from pianoverse.cli.common import reported
from pianoverse.errors import FAILED, USAGE, InputError, PianoverseError, WorkFailed

# (module, class, family, the built-in type callers caught before)
ERRORS = [
    ("pianoverse.config", "ConfigError", InputError, ValueError),
    ("pianoverse.train.recipe", "RecipeError", InputError, ValueError),
    ("pianoverse.train.loop", "UnsupportedConfigError", InputError, ValueError),
    ("pianoverse.pipelines.compare", "CompareError", InputError, ValueError),
    ("pianoverse.pipelines.demo", "DemoError", InputError, ValueError),
    ("pianoverse.pipelines.demo", "DemoFailed", WorkFailed, RuntimeError),
    ("pianoverse.policies.checkpoint", "PolicyLoadError", InputError, ValueError),
    ("pianoverse.follow.io", "FollowInputError", InputError, ValueError),
    ("pianoverse.music.selector", "SelectionError", InputError, ValueError),
    ("pianoverse.music.midi", "MidiError", InputError, ValueError),
    ("pianoverse.music.catalog", "UnknownSegmentError", InputError, KeyError),
    ("pianoverse.runners", "TaskError", InputError, RuntimeError),
    ("pianoverse.data.build_record", "BuildRecordError", InputError, ValueError),
    ("pianoverse.data.spec", "SpecError", InputError, ValueError),
    ("pianoverse.data.hub", "HubError", WorkFailed, RuntimeError),
    ("pianoverse.data.build", "BuildError", WorkFailed, RuntimeError),
]


def make(cls: type[Exception], message: str) -> Exception:
    """An instance with ``message`` as its text (MidiError and FollowInputError take (what, reason))."""
    try:
        return cls(message)
    except TypeError:
        return cls("x.mid", message)


@pytest.mark.parametrize(("module", "name", "family", "builtin"), ERRORS, ids=[e[1] for e in ERRORS])
def test_error_family_and_builtin_base(module: str, name: str, family: type, builtin: type) -> None:
    cls = getattr(importlib.import_module(module), name)
    err = make(cls, "the message")
    assert isinstance(err, PianoverseError) and isinstance(err, family) and isinstance(err, builtin)
    assert err.exit_code == (USAGE if family is InputError else FAILED)
    assert str(err).endswith("the message")  # no KeyError quoting


def test_the_two_families_are_disjoint() -> None:
    assert not issubclass(InputError, WorkFailed) and not issubclass(WorkFailed, InputError)
    assert InputError.exit_code == USAGE == 2 and WorkFailed.exit_code == FAILED == 1


def _one_command(raise_it) -> typer.Typer:
    cmd = typer.Typer()

    @cmd.command()
    def go() -> None:
        raise_it()

    return cmd


@pytest.mark.parametrize(("module", "name", "family", "builtin"), ERRORS, ids=[e[1] for e in ERRORS])
def test_every_error_is_one_line_with_its_exit_code(
    module: str, name: str, family: type, builtin: type
) -> None:
    cls = getattr(importlib.import_module(module), name)

    def raise_it() -> None:
        with reported():
            raise make(cls, "something is wrong")

    res = CliRunner().invoke(_one_command(raise_it), [])
    assert res.exit_code == cls.exit_code
    assert res.stderr.splitlines() == [f"error: {make(cls, 'something is wrong')}"]
    assert "Traceback" not in res.output
