"""Expected errors are one ``error:`` line with the exit code the CLI promises: 1 = the work failed, 2 = bad input."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from pianoverse.cli import app
from pianoverse.cli.common import FAILED, USAGE


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


def test_dataset_pull_offline_is_one_clear_line(runner: CliRunner, tmp_path: Path) -> None:
    from huggingface_hub import constants

    assert constants.HF_HUB_OFFLINE  # tests run offline (conftest)
    res = runner.invoke(app, ["dataset", "pull", "nobody/no-such-dataset", "--out", str(tmp_path / "ds")])
    assert res.exit_code == FAILED, res.output
    assert "error: dataset nobody/no-such-dataset@v3.0" in res.stderr and "not reachable" in res.stderr
    assert "Traceback" not in res.output and "LocalEntryNotFoundError" not in res.output
    assert not (tmp_path / "ds").exists()


@pytest.mark.parametrize(
    ("error", "says"),
    [("RepositoryNotFoundError", "no such dataset repo"), ("RevisionNotFoundError", "has no revision")],
)
def test_dataset_pull_missing_repo_or_revision(
    runner: CliRunner, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, error: str, says: str
) -> None:
    import httpx
    import huggingface_hub
    from huggingface_hub import errors

    def missing(*args, **kwargs):
        response = httpx.Response(404, request=httpx.Request("GET", "http://127.0.0.1/api/datasets/org/gone"))
        raise getattr(errors, error)("404 Client Error", response=response)

    monkeypatch.setattr(huggingface_hub, "snapshot_download", missing)
    res = runner.invoke(
        app, ["dataset", "pull", "org/gone", "--out", str(tmp_path / "ds"), "--revision", "v9"]
    )
    assert res.exit_code == FAILED and says in res.stderr and "Traceback" not in res.output


def test_bad_input_exits_2(runner: CliRunner, tmp_path: Path) -> None:
    res = runner.invoke(app, ["dataset", "build", str(tmp_path / "nocard"), "--out", str(tmp_path / "o")])
    assert res.exit_code == USAGE and "not a dataset card directory" in res.stderr
    res = runner.invoke(app, ["songs", "list", "--split", "sideways"])
    assert res.exit_code == USAGE and res.stderr.startswith("error: ")
