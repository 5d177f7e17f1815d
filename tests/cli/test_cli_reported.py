"""``with reported(...)``: the types it is given besides PianoverseError, exits passing through, and real commands
that meet an expected error printing one ``error:`` line with its exit code."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from pianoverse.cli import app
from pianoverse.cli.common import FAILED, USAGE, fail, reported

REPO = Path(__file__).resolve().parents[2]


def _one_command(raise_it) -> typer.Typer:
    cmd = typer.Typer()

    @cmd.command()
    def go() -> None:
        raise_it()

    return cmd


def test_also_types_get_the_given_code_and_exits_pass_through() -> None:
    def third_party() -> None:
        with reported(OSError, code=FAILED):
            raise OSError("disk full")

    res = CliRunner().invoke(_one_command(third_party), [])
    assert res.exit_code == FAILED and res.stderr == "error: disk full\n"

    def inner_fail() -> None:
        with reported(RuntimeError, code=FAILED):  # typer.Exit is a RuntimeError: it must not be re-reported
            fail("first message", USAGE)

    res = CliRunner().invoke(_one_command(inner_fail), [])
    assert res.exit_code == USAGE and res.stderr == "error: first message\n"

    def unexpected() -> None:
        with reported():
            raise KeyError("a bug, not an expected error")

    res = CliRunner().invoke(_one_command(unexpected), [])
    assert isinstance(res.exception, KeyError)  # a bug still surfaces as itself


@pytest.mark.parametrize(
    ("args", "code", "says"),
    [
        (["train", "{tmp}/missing.yaml"], USAGE, "recipe file"),
        (["compare", "{tmp}/missing.yaml"], USAGE, "missing.yaml"),
        (
            ["compare", "{repo}/recipes/compare_scale_cpu.yaml", "--cells", "nope*"],
            USAGE,
            "['nope*'] match(es) no cell",
        ),
        (["demo", "--recipe", "{tmp}/missing.yaml"], USAGE, "demo recipe not found"),
        (["songs", "show", "seg-000000000000", "--no-build"], USAGE, "unknown segment id"),
        (["env", "info", "--song", "seg-000000000000"], USAGE, "seg-000000000000"),
    ],
)
def test_commands_print_one_line(tmp_path: Path, args: list[str], code: int, says: str) -> None:
    res = CliRunner().invoke(app, [a.format(tmp=tmp_path, repo=REPO) for a in args])
    assert res.exit_code == code, res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], res.stderr
