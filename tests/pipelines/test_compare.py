"""The comparison runner: recipe checks, songs -> episodes, the cell loop, resume, and the table maths.

The trainer and evaluator are injected here (the shipped defaults train with lerobot-train and evaluate in
MuJoCo); one test still runs the real evaluator on a real policy ("zero") through the cell loop.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml

from pianoverse.eval.aggregate import PIANO_METRICS, EpisodeResult, build_eval_info, write_json_atomic
from pianoverse.pipelines.compare import (
    CompareError,
    load_compare_recipe,
    pianoverse_evaluator,
    run_compare,
    size_songs,
    write_cell_recipe,
)

REPO = Path(__file__).resolve().parents[2]
BY_SONG = {"s1": [0, 1], "s2": [2], "s3": [3, 4, 5]}
FRAMES = {0: 50, 1: 50, 2: 40, 3: 100, 4: 100, 5: 100}  # episode -> frames


def _recipe(tmp_path: Path, **extra) -> Path:
    train = tmp_path / "train_x.yaml"
    train.write_text(yaml.safe_dump({"preset": "preset.json", "train": {"dataset": {"repo_id": "x/y"}, "steps": 5,
                                     "output_dir": "ignored"}}))  # fmt: skip
    (tmp_path / "preset.json").write_text(json.dumps({"type": "fmt"}))
    raw = {
        "out": str(tmp_path / "out"),
        "dataset": {"repo_id": "pianoverse/tiny", "root": "/data/tiny"},
        "models": {"ddim": "train_x.yaml", "fmt": "train_x.yaml"},
        "train_sizes": [{"name": "one", "first": 1}, {"name": "two", "songs": "s1,s3"}],
        "budget": {"steps": 7},
        "train_overrides": {"policy.dim": 32},
        "eval": {"splits": {"in": "s1", "ood": "s2"}, "episodes": 1, "max_steps": 5},
        "baselines": ["zero"],
    }
    raw.update(extra)
    path = tmp_path / "compare.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


class FakeTrainer:
    """Records the calls; 'trains' by writing a checkpoint marker, so the test sees what each cell was given."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, list[str], list[int]]] = []

    def __call__(self, cell, cfg, songs, episodes):
        self.calls.append((cell.key, songs, episodes))
        self.budgets = {**getattr(self, "budgets", {}), cell.key: cell.budget}
        return Path("zero")


def fake_evaluator(quality: dict[str, float]):
    """F1 per song = a known value for each (checkpoint call order, split) so the table can be checked."""
    calls = []

    def evaluate(ckpt, selector, out, settings):
        calls.append((str(out), selector))
        f1 = quality[out.parent.name + "/" + out.name]
        res = []
        for i, song in enumerate(selector.split(",")):
            m = dict.fromkeys(PIANO_METRICS, 0.5)
            m["f1"] = f1 + 0.1 * i
            res.append(EpisodeResult(selector, song, 0, 0, 5, 1.0, 1.0, False, m))
        info = build_eval_info(res, 1.0)
        write_json_atomic(info, out / "eval_info.json")  # the evaluator contract: eval_info.json in out
        return info

    evaluate.calls = calls
    return evaluate


def test_recipe_errors_name_the_file(tmp_path):
    path = _recipe(tmp_path, bogus=1)
    with pytest.raises(CompareError, match=r"compare.yaml: unknown keys \['bogus'\]"):
        load_compare_recipe(path)
    path = _recipe(tmp_path, models={"fmt": "missing.yaml"})
    with pytest.raises(CompareError, match="models.fmt: training recipe 'missing.yaml' not found"):
        load_compare_recipe(path)
    path = _recipe(tmp_path, train_sizes=[{"name": "a", "first": 1, "songs": ["s1"]}])
    with pytest.raises(CompareError, match="exactly one of split / songs / first"):
        load_compare_recipe(path)
    with pytest.raises(CompareError, match=r"baselines \['best'\] are not known"):
        load_compare_recipe(_recipe(tmp_path, baselines=["best"]))
    with pytest.raises(CompareError, match="torch_threads must be a positive integer"):
        load_compare_recipe(_recipe(tmp_path, torch_threads=0))
    with pytest.raises(CompareError, match=r"no training budget for \['one', 'two'\]"):
        load_compare_recipe(_recipe(tmp_path, budget=None))
    with pytest.raises(CompareError, match="budget must be"):
        load_compare_recipe(_recipe(tmp_path, budget={"epochs": 2, "steps": 3}))
    with pytest.raises(CompareError, match="train_overrides must not set steps"):
        load_compare_recipe(_recipe(tmp_path, train_overrides={"steps": 7}))


def test_size_songs_and_cell_recipe(tmp_path):
    cfg = load_compare_recipe(_recipe(tmp_path))
    one, two = cfg.train_sizes
    assert size_songs(one, BY_SONG) == ["s1"]
    assert size_songs(two, BY_SONG) == ["s1", "s3"]
    with pytest.raises(CompareError, match="no episodes in the dataset"):
        size_songs(type(two)(name="bad", songs=["nope"]), BY_SONG)
    from pianoverse.pipelines.compare import Cell

    cell = Cell("fmt", two, tmp_path / "cell", budget=cfg.budget.resolve(400, 8))
    recipe = yaml.safe_load(write_cell_recipe(cell, cfg, [0, 1, 3, 4, 5]).read_text())
    assert recipe["train"]["dataset"] == {
        "repo_id": "pianoverse/tiny",
        "root": "/data/tiny",
        "episodes": [0, 1, 3, 4, 5],
    }
    assert recipe["train"]["steps"] == 7 and recipe["train"]["policy"]["dim"] == 32
    assert recipe["train"]["output_dir"] == str((tmp_path / "cell" / "train").resolve())
    assert Path(recipe["preset"]).is_file()  # made absolute: the cell recipe lives elsewhere
    from pianoverse.train.recipe import load_recipe

    assert load_recipe(tmp_path / "cell" / "train_recipe.yaml").preset == {"type": "fmt"}


def test_cell_loop_table_and_resume(tmp_path):
    cfg = load_compare_recipe(_recipe(tmp_path))
    quality = {"ddim__one/eval_in": 0.5, "ddim__one/eval_ood": 0.1, "ddim__two/eval_in": 0.6,
               "ddim__two/eval_ood": 0.2, "fmt__one/eval_in": 0.7, "fmt__one/eval_ood": 0.2,
               "fmt__two/eval_in": 0.8, "fmt__two/eval_ood": 0.4, "zero/eval_in": 0.05, "zero/eval_ood": 0.03}  # fmt: skip
    trainer, evaluator = FakeTrainer(), fake_evaluator(quality)
    result = run_compare(cfg, trainer=trainer, evaluator=evaluator, by_song=BY_SONG, frames=FRAMES)
    assert [c[0] for c in trainer.calls] == ["ddim__one", "ddim__two", "fmt__one", "fmt__two"]
    assert trainer.calls[1][1:] == (["s1", "s3"], [0, 1, 3, 4, 5])
    rows = {(r["model"], r["train_size"]): r for r in result.rows}
    assert rows[("fmt", "two")]["in_f1_mean"] == pytest.approx(0.8)
    assert rows[("fmt", "two")]["ood_f1_mean"] == pytest.approx(0.4)
    assert rows[("ddim", "one")]["n_train_songs"] == 1 and rows[("ddim", "two")]["n_train_episodes"] == 5
    assert (
        "| fmt | tiny | two | 2 | 5 | 7 | 0.1 | 1 | 0.800 | 0.500 | 0.500 |" in result.markdown
    )  # 7 * 8 / 400
    assert rows[("zero", "none")]["n_train_songs"] == 0 and rows[("zero", "none")][
        "ood_f1_mean"
    ] == pytest.approx(0.03)
    with open(result.files["csv"]) as f:
        assert len(list(csv.DictReader(f))) == 5
    assert json.loads(result.files["json"].read_text())["columns"] == ["in", "ood"]
    assert result.files["png"].read_bytes()[:4] == b"\x89PNG"

    # rerun: every cell is done, nothing is trained or evaluated again
    n_eval = len(evaluator.calls)
    again = run_compare(cfg, trainer=trainer, evaluator=evaluator, by_song=BY_SONG, frames=FRAMES)
    assert len(trainer.calls) == 4 and len(evaluator.calls) == n_eval
    assert again.rows == result.rows

    # an interrupted cell (no cell.json) with a finished eval re-evaluates nothing but the missing split
    cell = Path(cfg.out) / "cells" / "fmt__two"
    (cell / "cell.json").unlink()
    import shutil

    shutil.rmtree(cell / "eval_ood")
    run_compare(cfg, trainer=trainer, evaluator=evaluator, by_song=BY_SONG, frames=FRAMES)
    assert len(trainer.calls) == 5 and evaluator.calls[n_eval:] == [(str(cell / "eval_ood"), "s2")]


def test_real_evaluator_in_the_cell_loop(tmp_path):
    """One cell whose 'checkpoint' is the zero baseline, evaluated for real in the MuJoCo env."""
    cfg = load_compare_recipe(_recipe(tmp_path, models={"fmt": "train_x.yaml"}, train_sizes=[{"name": "one", "first": 1}], baselines=[],
                                      eval={"splits": {"in": "robopianist/TwinkleTwinkleRousseau"},
                                            "max_steps": 8}))  # fmt: skip
    result = run_compare(
        cfg, trainer=FakeTrainer(), evaluator=pianoverse_evaluator, by_song=BY_SONG, frames=FRAMES
    )
    info = json.loads((Path(cfg.out) / "cells" / "fmt__one" / "eval_in" / "eval_info.json").read_text())
    assert info["per_task"][0]["metrics"]["n_steps"] == [8]
    assert result.rows[0]["in_f1_mean"] == pytest.approx(info["overall"]["piano"]["f1"]["mean"])
    assert result.rows[0]["in_precision"] == pytest.approx(1.0)  # zero policy: no presses


def test_budget_is_epochs_of_each_cells_own_frames(tmp_path):
    """A model recipe with the paper's ``epochs: 2000`` (counted on the whole dataset) must not set a cell's
    budget: each cell gets the recipe's budget in epochs of *its own* frames, recorded in cell.json."""
    path = _recipe(tmp_path, budget={"epochs": 2}, train_sizes=[{"name": "one", "first": 1},
                   {"name": "two", "songs": "s1,s3"}, {"name": "big", "songs": "s3", "budget": {"steps": 3}}])  # fmt: skip
    model = yaml.safe_load((tmp_path / "train_x.yaml").read_text())
    model["epochs"] = 2000
    model["train"]["batch_size"] = 10
    (tmp_path / "train_x.yaml").write_text(yaml.safe_dump(model))
    cfg = load_compare_recipe(path)
    trainer = FakeTrainer()
    run_compare(cfg, trainer=trainer, evaluator=fake_evaluator(dict.fromkeys(
        [f"{m}__{s}/eval_{c}" for m in ("ddim", "fmt") for s in ("one", "two", "big") for c in ("in", "ood")]
        + ["zero/eval_in", "zero/eval_ood"], 0.5)), by_song=BY_SONG, frames=FRAMES)  # fmt: skip
    one, two, big = (trainer.budgets[f"fmt__{s}"] for s in ("one", "two", "big"))
    assert (one["cell_frames"], one["steps"], one["epochs_of_cell_frames"]) == (
        100,
        20,
        2.0,
    )  # ceil(2*100/10)
    assert (two["cell_frames"], two["steps"], two["epochs_of_cell_frames"]) == (400, 80, 2.0)
    assert big == {"given": {"steps": 3}, "steps": 3, "batch_size": 10, "cell_frames": 300,
                   "epochs_of_cell_frames": 0.1}  # fmt: skip
    record = json.loads((Path(cfg.out) / "cells" / "fmt__two" / "cell.json").read_text())
    assert record["budget"] == two
    from pianoverse.pipelines.compare import Cell

    cell = Cell("fmt", cfg.train_sizes[1], tmp_path / "c", budget=two)
    recipe = yaml.safe_load(write_cell_recipe(cell, cfg, [0, 1, 3, 4, 5]).read_text())
    assert recipe["train"]["steps"] == 80 and "epochs" not in recipe  # no whole-dataset epochs left


def test_shipped_recipes_load():
    paper = load_compare_recipe(REPO / "recipes" / "compare.yaml")
    assert list(paper.models) == ["ddim", "fm_unet", "fmt"]
    assert [s.split for s in paper.train_sizes] == ["train-12", "train-150", "train-300", "train-500", "train-700",
                                                    "train-900"]  # fmt: skip
    assert paper.eval.splits == {"in": "train-12", "ood": "ood-100"} and paper.eval.max_steps == 550
    cpu = load_compare_recipe(REPO / "recipes" / "compare_cpu.yaml")
    assert [len(s.songs) for s in cpu.train_sizes] == [1, 2]
    assert set(cpu.train_sizes[0].songs) <= set(cpu.train_sizes[1].songs)  # nested, like the paper's sets
    assert cpu.eval.splits["ood"] not in cpu.train_sizes[1].songs
    assert cpu.torch_threads == 1 and paper.torch_threads is None
    assert paper.budget.epochs == 2000 and cpu.budget.steps == 200
    from pianoverse.eval.config import EvalConfig

    ev = EvalConfig.from_yaml(REPO / "recipes" / "eval.yaml")
    ev.check()
    assert ev.episodes == 1
    offsets = EvalConfig.from_yaml(REPO / "recipes" / "eval_offsets.yaml")
    offsets.check()
    assert offsets.episodes == 5 and offsets.env == {"randomize_hand_positions": True}


def test_a_worker_runs_a_second_cell_after_a_first_one_set_up_logging(tmp_path):
    """A worker process runs cells one after another; the first one's trainer (lerobot's ``init_logging``) leaves a
    root console handler on that cell's log, closed when the cell ends: the next cell must still start."""
    import dataclasses
    import logging

    from pianoverse.pipelines.compare import cell_task

    cfg = load_compare_recipe(_recipe(tmp_path))
    quality = {
        f"{m}__{s}/eval_{c}": 0.5 for m in ("ddim", "fmt") for s in ("one", "two") for c in ("in", "ood")
    }
    evaluator = fake_evaluator(quality)

    def trainer(cell, cfg, songs, episodes):
        root = logging.getLogger()
        root.handlers.clear()
        root.addHandler(logging.StreamHandler())  # on the cell's redirected stderr, as init_logging does
        logging.getLogger("pianoverse.test").warning("training %s", cell.key)
        return Path("zero")

    root = logging.getLogger()
    saved = list(root.handlers)
    try:
        for cell in cfg.cells[:2]:
            cell = dataclasses.replace(cell, dir=Path(cfg.out) / cell.dir)
            cell.budget = {"steps": 7}
            record = cell_task((cell, cfg, ["s1"], [0, 1], trainer, evaluator))
            assert record["model"] == cell.model
            assert f"training {cell.key}" in (cell.dir / "cell.log").read_text()
    finally:
        root.handlers[:] = saved


def test_one_seed_each_is_no_spread_to_compare_with():
    """Two single-seed rows have no spread: their difference is reported as such, never 'beyond the seed spread'."""
    from pianoverse.pipelines.compare_table import _versus

    def row(f1: float, seeds: int, sd: float | None) -> dict:
        return {"ood_f1_mean": f1, "ood_f1_sd_seeds": sd, "n_seeds": seeds}

    assert _versus(row(0.05, 1, None), row(0.09, 1, None), "ood", "a − b").endswith(
        "no seed spread to compare with"
    )
    assert _versus(row(0.30, 3, 0.01), row(0.09, 1, None), "ood", "a − b").endswith("beyond the seed spread")
    assert _versus(row(0.10, 3, 0.05), row(0.09, 1, None), "ood", "a − b").endswith("within the seed spread")
