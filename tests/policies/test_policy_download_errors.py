"""``pianoverse policy download`` fails the way ``pianoverse dataset pull`` does: one ``error:`` line, exit 1, for a
missing repo, a missing revision and an unreachable Hub (offline mode, or no server at the address); a policy
downloaded before is found in the local cache when the Hub is gone, by ``policy download`` and ``eval``."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from fixtures.hub import local_hub, use_endpoint
from typer.testing import CliRunner

from pianoverse.cli import app
from pianoverse.cli.common import FAILED


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    """The local Hub server with one small FMT policy at ``pianoverse-test/fmt-dl`` (tag v1.0)."""
    from pianoverse.policies.hub import push_policy
    from pianoverse.testing import untrained_fmt

    folder = untrained_fmt(tmp_path_factory.mktemp("policy") / "p", dim=32, n_layers=1, n_heads=4)
    with local_hub(tmp_path_factory.mktemp("hub")) as endpoint, use_endpoint(endpoint):
        push_policy(folder, "pianoverse-test/fmt-dl", tag="v1.0")
        yield endpoint


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh Hub cache for the test (the user's is left alone)."""
    from huggingface_hub import constants

    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hf_cache"))
    return tmp_path / "hf_cache"


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again when the block ends: nothing listens there


def _both(args_tail: list[str], tmp_path: Path, revision: str | None = None) -> tuple:
    """``policy download`` and ``dataset pull`` of the same repo id, in this process's Hub settings."""
    rev = ["--revision", revision] if revision else []
    runner = CliRunner()
    policy = runner.invoke(app, ["policy", "download", *args_tail, *rev, "--out", str(tmp_path / "p")])
    dataset = runner.invoke(app, ["dataset", "pull", *args_tail, *rev, "--out", str(tmp_path / "d")])
    return policy, dataset


def _one_line(res) -> str:
    assert "Traceback" not in res.output and isinstance(res.exception, SystemExit), res.exception
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    return lines[0]


def test_offline_is_one_line_like_dataset_pull(tmp_path, cache):
    from huggingface_hub import constants

    assert constants.HF_HUB_OFFLINE  # tests run offline (conftest)
    policy, dataset = _both(["nobody/nothing"], tmp_path)
    assert policy.exit_code == dataset.exit_code == FAILED, policy.output
    line = _one_line(policy)
    assert line == "error: policy nobody/nothing@main: cannot download it: the Hub is not reachable " \
        "(HF_HUB_OFFLINE is set) and it is not in the local cache"  # fmt: skip
    assert (
        line.split(": ", 2)[2] == _one_line(dataset).split(": ", 2)[2]
    )  # same words after what was asked for


def test_no_network_is_one_line_like_dataset_pull(tmp_path, cache):
    with use_endpoint(
        f"http://127.0.0.1:{_closed_port()}"
    ):  # online mode, nothing listening: httpx.ConnectError
        policy, dataset = _both(["nobody/nothing"], tmp_path)
    assert policy.exit_code == dataset.exit_code == FAILED, policy.output
    assert _one_line(policy) == (
        "error: policy nobody/nothing@main: cannot download it: the Hub is not reachable and it is not in the "
        "local cache"
    )
    assert not (tmp_path / "p").exists()


def test_missing_repo_and_revision(hub, tmp_path, cache):
    policy, dataset = _both(["nobody/nothing"], tmp_path)
    assert policy.exit_code == dataset.exit_code == FAILED, policy.output
    assert _one_line(policy) == (
        "error: policy nobody/nothing@main: no such model repo on the Hub (or it is private: log in first)"
    )
    res = CliRunner().invoke(app, ["policy", "download", "pianoverse-test/fmt-dl", "--revision", "v9"])
    assert res.exit_code == FAILED, res.output
    assert _one_line(res) == (
        "error: policy pianoverse-test/fmt-dl@v9: the repo has no revision 'v9' (a tag, branch or commit)"
    )


def test_cached_policy_is_used_when_the_hub_is_gone(hub, tmp_path, cache):
    res = CliRunner().invoke(app, ["policy", "download", "pianoverse-test/fmt-dl"])
    assert res.exit_code == 0, res.output
    first = Path(res.stdout.strip())
    assert (first / "model.safetensors").is_file() and str(first).startswith(str(cache))
    with use_endpoint(f"http://127.0.0.1:{_closed_port()}"):
        again = CliRunner().invoke(app, ["policy", "download", "pianoverse-test/fmt-dl"])
        from pianoverse.eval.policy import resolve_dir

        assert again.exit_code == 0, again.output
        assert Path(again.stdout.strip()) == first
        assert resolve_dir("pianoverse-test/fmt-dl") == first  # what `eval --policy ORG/NAME` loads
