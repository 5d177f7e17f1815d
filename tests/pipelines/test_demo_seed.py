"""``pianoverse demo --seed N``: the FMT trains (and runs DAgger) with seed N in its own stage folders, so several
seeds of the demo share one dataset and can be compared. Nothing here trains: the training call is captured."""

from __future__ import annotations

from pathlib import Path

import pytest
from rich.console import Console
from typer.testing import CliRunner

from pianoverse.pipelines import demo
from pianoverse.resources import demo_recipe


def test_seed_sets_the_training_flag_and_the_stage_folders(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = []
    monkeypatch.setattr(demo, "train_followed", lambda recipe, overrides, resume, out, log, *a: calls.append(
        (overrides, out, log)))  # fmt: skip
    seeded = demo.DemoConfig.load(demo_recipe(), out=tmp_path, seed=7)
    plain = demo.DemoConfig.load(demo_recipe(), out=tmp_path)
    assert plain.seed is None and plain.run_dir("fmt") == tmp_path / "fmt"  # the default layout is unchanged
    for cfg in (seeded, plain):
        demo.stage_train(Console(quiet=True), cfg, tmp_path / "dataset")
    (seeded_flags, seeded_out, seeded_log), (plain_flags, plain_out, _) = calls
    assert "--seed=7" in seeded_flags and not any(f.startswith("--seed=") for f in plain_flags)
    assert seeded_out == tmp_path / "fmt_seed7" and seeded_log == tmp_path / "fmt_seed7.train.log"
    assert plain_out == tmp_path / "fmt"
    assert (
        seeded.run_dir("eval") == tmp_path / "eval_seed7"
        and seeded.run_dir("fmt_dagger").name == "fmt_dagger_seed7"
    )


def test_recipe_seed_and_its_check(tmp_path: Path) -> None:
    recipe = tmp_path / "demo.yaml"
    text = demo_recipe().read_text().replace("  batch_size: 64\n", "  batch_size: 64\n  seed: 3\n", 1)
    recipe.write_text(text.replace("recipes/", str(demo_recipe().parent) + "/").replace(
        "dataset_cards/", str(demo_recipe().parents[1] / "dataset_cards") + "/"))  # fmt: skip
    assert demo.DemoConfig.load(recipe).seed == 3
    assert demo.DemoConfig.load(recipe, seed=5).seed == 5  # the command line wins
    with pytest.raises(demo.DemoError, match="train.seed must be a non-negative integer"):
        demo.DemoConfig.load(recipe, seed=-1)


def test_cli_passes_the_seed(monkeypatch: pytest.MonkeyPatch) -> None:
    from fixtures.cli import group_app

    seen = {}
    monkeypatch.setattr(demo, "run_demo", lambda recipe, out, seed=None: seen.update(seed=seed))
    res = CliRunner().invoke(group_app("demo"), ["demo", "--seed", "2"])
    assert res.exit_code == 0, res.output
    assert seen == {"seed": 2}
