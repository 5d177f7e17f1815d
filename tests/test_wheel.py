"""The wheel: built from this checkout, installed without ``-e`` into a scratch dir, used from outside the repo.

What a ``pip install`` user gets must hold the presets, the model-card template, the recipes and the tiny
dataset card (package data copied from the top-level folders by the build), and the commands must find them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.wheel


def _run(args: list[str], cwd: Path, env: dict[str, str], timeout: int = 120) -> str:
    res = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{args}: exit {res.returncode}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    return res.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    tmp = tmp_path_factory.mktemp("wheel")
    dist, scratch = tmp / "dist", tmp / "scratch"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    env = {**os.environ, "PIP_NO_INDEX": "1"}
    _run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(dist), str(ROOT)], ROOT, env, 300)
    (wheel,) = dist.glob("pianoverse-*.whl")
    _run([*pip, "install", "--no-deps", "--target", str(scratch), str(wheel)], tmp, env, 300)
    run_env = {**env, "PYTHONPATH": str(scratch), "HF_HUB_OFFLINE": "1", "PYTHONNOUSERSITE": "1"}
    return scratch, run_env


def test_wheel_carries_the_package_data(installed: tuple[Path, dict[str, str]]) -> None:
    scratch, _ = installed
    data = scratch / "pianoverse" / "_data"
    assert not any(p.is_symlink() for p in data.rglob("*")), "the wheel must hold files, not links"
    for rel in ("policies/presets", "recipes", "dataset_cards/rp1m-plus-plus-tiny"):
        src = sorted(p.relative_to(ROOT / rel) for p in (ROOT / rel).rglob("*") if p.is_file())
        got = sorted(p.relative_to(data / rel) for p in (data / rel).rglob("*") if p.is_file())
        assert got == src, rel
    assert (data / "policies" / "MODEL_CARD_TEMPLATE.md").read_text() == (
        ROOT / "policies" / "MODEL_CARD_TEMPLATE.md"
    ).read_text()
    assert not (scratch / "pianoverse" / "hub").exists()  # the Hub test server stays in tests/fixtures


def test_installed_commands_work_outside_the_repo(
    installed: tuple[Path, dict[str, str]], tmp_path: Path
) -> None:
    scratch, env = installed
    py = [sys.executable, "-c"]
    where = _run([*py, "import pianoverse; print(pianoverse.__file__)"], tmp_path, env)
    assert where.strip().startswith(str(scratch)), where  # the wheel's copy, not the editable checkout
    cli = [*py, "from pianoverse.cli import app; app()"]
    assert "songs" in _run([*cli, "--help"], tmp_path, env)
    songs = json.loads(_run([*cli, "songs", "list", "--source", "robopianist", "--json"], tmp_path, env))
    assert any(s["song_id"].startswith("robopianist") or s["source"] == "robopianist" for s in songs)
    presets = _run([*cli, "policy", "presets"], tmp_path, env)
    assert "fmt-cpu-small" in presets and "fmt" in presets
    card = _run([*py, "from pianoverse.resources import dataset_card; print(dataset_card())"], tmp_path, env)
    assert card.strip().startswith(str(scratch))
    out = _run(
        [*cli, "dataset", "build", card.strip(), "--out", str(tmp_path / "ds"), "--dry-run"], tmp_path, env
    )
    assert "rp1m-plus-plus-tiny" in out and "seg-2958ea084375" in out
    assert str(scratch) in out  # the specialist recipe was found in the package data
    assert not (tmp_path / "ds").exists()
