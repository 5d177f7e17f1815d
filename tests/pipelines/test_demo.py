"""The demo recipe: it parses, points at real files, and picks in-distribution and held-out songs."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from pianoverse.pipelines.demo import (
    DemoConfig,
    DemoError,
    DemoFailed,
    dagger_seed,
    demo_songs,
    stage_dataset,
)
from pianoverse.resources import demo_recipe

ROOT = Path(__file__).resolve().parents[2]


def test_default_recipe_points_at_real_files(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.chdir(tmp_path)  # the packaged recipe works from any directory
    cfg = DemoConfig.load(demo_recipe())
    assert demo_recipe().read_text() == (ROOT / "recipes" / "demo.yaml").read_text()  # one source
    assert (cfg.dataset_card / "build.yaml").is_file()
    assert cfg.train_recipe.is_file()
    assert cfg.train_steps > 0 and cfg.ood_count > 0
    assert cfg.dagger.rounds > 0  # the demo runs DAgger on its FMT


def test_the_default_demo_runs_dagger_on_the_training_recipes_seed() -> None:
    """``pianoverse demo`` and ``pianoverse demo --seed N`` (N the training recipe's seed) are the same run: the
    training uses the recipe's seed either way, and so do the DAgger rounds."""
    from pianoverse.train.recipe import load_recipe

    cfg = DemoConfig.load(demo_recipe())
    recipe_seed = load_recipe(cfg.train_recipe).train["seed"]
    assert cfg.seed is None and dagger_seed(cfg) == recipe_seed
    assert dagger_seed(DemoConfig.load(demo_recipe(), seed=recipe_seed)) == recipe_seed
    assert dagger_seed(DemoConfig.load(demo_recipe(), seed=7)) == 7


def test_a_training_recipe_without_a_seed_gives_dagger_lerobot_trains_default(tmp_path: Path) -> None:
    """No ``train.seed``: lerobot-train runs on its default seed, and the DAgger rounds follow it."""
    from lerobot.configs.train import TrainPipelineConfig

    recipe = ROOT / "recipes" / "train_fmt_cpu.yaml"
    seedless = tmp_path / "train_fmt_cpu.yaml"
    text = re.sub(r"\n  seed: \d+", "", recipe.read_text())
    text = text.replace("preset: ../", f"preset: {ROOT}/")  # the preset path is relative to the recipe
    seedless.write_text(text)
    assert "seed:" not in text
    cfg = dataclasses.replace(DemoConfig.load(demo_recipe()), train_recipe=seedless)
    assert dagger_seed(cfg) == TrainPipelineConfig.__dataclass_fields__["seed"].default


def test_bad_dagger_block_names_the_file_and_field(tmp_path: Path) -> None:
    text = re.sub(r"\n  rounds: \d+", "\n  rounds: -1", (ROOT / "recipes" / "demo.yaml").read_text())
    bad = tmp_path / "demo.yaml"
    bad.write_text(text)
    with pytest.raises(DemoError, match=rf"{bad}: dagger: need rounds >= 0"):
        DemoConfig.load(bad)


def test_a_dataset_of_another_spec_is_not_reused(tmp_path: Path) -> None:
    """A demo folder holding a dataset built from another card (or an older expert) is refused, not reused."""
    from rich.console import Console

    cfg = DemoConfig.load(demo_recipe(), out=tmp_path / "demo")
    stale = cfg.out / "rp1m-plus-plus-tiny"
    (stale / "meta").mkdir(parents=True)
    (stale / "meta" / "info.json").write_text("{}")
    with pytest.raises(DemoFailed, match="dataset stage: .*is not this spec's build"):
        stage_dataset(Console(quiet=True), cfg)


def test_bad_recipe_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "demo.yaml"
    bad.write_text("out: x\ntrain: {}\n")
    with pytest.raises(DemoError, match=str(bad)):
        DemoConfig.load(bad)
    with pytest.raises(DemoError, match="not found"):
        DemoConfig.load(tmp_path / "missing.yaml")


def test_demo_songs_split_in_and_ood(monkeypatch: pytest.MonkeyPatch) -> None:
    from pianoverse.music import catalog

    monkeypatch.chdir(ROOT)
    cfg = DemoConfig.load(demo_recipe())
    songs = demo_songs(cfg)
    groups = [g for g, _ in songs]
    assert groups.count("ood") == cfg.ood_count and groups.count("in") >= 1
    by_id = {s.id: s for s in catalog().segments}
    for group, task in songs:
        if group == "ood":
            assert by_id[task].split == "ood"
    assert len({t for _, t in songs}) == len(songs)


def test_child_processes_filter_the_known_warnings(monkeypatch: pytest.MonkeyPatch) -> None:
    import subprocess
    import sys

    from pianoverse.pipelines.demo import quiet_env

    monkeypatch.setenv("PYTHONWARNINGS", "default")
    code = "import warnings; warnings.warn(\"'audioop' is deprecated and slated for removal\", DeprecationWarning)"
    res = subprocess.run([sys.executable, "-c", code], env=quiet_env(), capture_output=True, text=True)
    assert res.returncode == 0 and "audioop" not in res.stderr
    loud = subprocess.run(
        [sys.executable, "-W", "default", "-c", code], capture_output=True, text=True
    )  # the same warning unfiltered: the test can fail
    assert "audioop" in loud.stderr
