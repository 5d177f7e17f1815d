"""The study shape of a comparison recipe: several datasets, cell groups over models x datasets x sizes x seeds,
one table row per (model, dataset, size) with the spread over seeds and the paper's figures, cells run in
parallel. Trainer and evaluator are module-level fakes (picklable, so the parallel path runs them in workers)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

from pianoverse.eval.aggregate import PIANO_METRICS, EpisodeResult, build_eval_info, write_json_atomic
from pianoverse.pipelines.compare import (
    CompareError,
    load_compare_recipe,
    run_compare,
    select_cells,
    write_cell_recipe,
)

REPO = Path(__file__).resolve().parents[2]
SONGS = [f"s{i:03d}" for i in range(300)]
BY_SONG = {s: [2 * i, 2 * i + 1] for i, s in enumerate(SONGS)}
FRAMES = dict.fromkeys(range(600), 10)
BASE = {
    "fmt": 0.40,
    "ddim": 0.20,
}  # a cell's OOD F1 = BASE[model] + songs / 1000 + (seed - 1000) / 100 - twin


def fake_trainer(cell, cfg, songs, episodes):
    write_json_atomic(
        {"seed": cell.seed, "dataset": cell.dataset, "n": len(songs)}, cell.dir / "trained.json"
    )
    return Path("zero")


def fake_evaluator(ckpt, selector, out, settings):
    trained = (
        json.loads((out.parent / "trained.json").read_text())
        if (out.parent / "trained.json").is_file()
        else {}
    )
    model = out.parent.name.split("__")[0]
    f1 = BASE.get(model, 0.0) + trained.get("n", 0) / 1000 + ((trained.get("seed") or 1000) - 1000) / 100
    f1 -= 0.05 if trained.get("dataset") == "rp1m" else 0.0
    m = dict.fromkeys(PIANO_METRICS, 0.5)
    m["f1"] = f1 if selector == "ood-100" else f1 + 0.3
    info = build_eval_info([EpisodeResult(selector, "song", 0, 0, 5, 1.0, 1.0, False, m)], 1.0)
    write_json_atomic(info, out / "eval_info.json")
    return info


def _study(tmp_path: Path, **extra) -> Path:
    (tmp_path / "preset_fmt.json").write_text(json.dumps({"type": "fmt"}))
    (tmp_path / "preset_ddim.json").write_text(json.dumps({"type": "ddim_unet"}))
    for model in ("fmt", "ddim"):
        recipe = {"preset": f"preset_{model}.json", "train": {"dataset": {"repo_id": "x/y"}, "batch_size": 10,
                  "seed": 1000, "output_dir": "ignored"}}  # fmt: skip
        (tmp_path / f"train_{model}.yaml").write_text(yaml.safe_dump(recipe))
    raw = {
        "out": str(tmp_path / "out"),
        "datasets": {
            "rp1m-plus-plus": {"repo_id": "p/pp", "root": "/data/pp"},
            "rp1m": {"repo_id": "p/rp1m", "root": "/data/rp1m", "kind": "rp1m"},
        },  # fmt: skip
        "models": {"fmt": "train_fmt.yaml", "ddim": "train_ddim.yaml"},
        "train_sizes": [
            {"name": "t12", "first": 12},
            {"name": "t100", "first": 100},
            {"name": "t300", "first": 300},
        ],
        "cells": [
            {"models": ["fmt"], "sizes": ["t12", "t300"], "seeds": [1000, 1001, 1002]},
            {"models": "fmt", "sizes": "t100", "seeds": [1000]},
            {"models": ["ddim"], "sizes": ["t300"], "seeds": [1000]},
            {"models": ["fmt"], "datasets": ["rp1m"], "sizes": ["t300"], "seeds": [1000]},
            {"models": ["fmt"], "sizes": ["t300"], "seeds": [1000]},  # named twice: runs once
        ],
        "budget": {"epochs": 2},
        "eval": {"splits": {"in": "train-12", "ood": "ood-100"}, "max_steps": 200},
    }
    raw.update(extra)
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def test_cells_of_a_study_recipe(tmp_path: Path) -> None:
    cfg = load_compare_recipe(_study(tmp_path))
    keys = [c.key for c in cfg.cells]
    assert keys[:6] == [
        f"fmt__{s}__rp1m-plus-plus__seed{n}" for s in ("t12", "t300") for n in (1000, 1001, 1002)
    ]
    assert keys[6:] == ["fmt__t100__rp1m-plus-plus__seed1000", "ddim__t300__rp1m-plus-plus__seed1000",
                        "fmt__t300__rp1m__seed1000"]  # fmt: skip
    twin = cfg.cells[-1]
    from pianoverse.pipelines.compare_recipe import Budget

    twin.dir = tmp_path / "twin"
    twin.budget = Budget(steps=5).resolve(100, 10)
    recipe = yaml.safe_load(write_cell_recipe(twin, cfg, [0, 1]).read_text())
    assert recipe["train"]["dataset"] == {"repo_id": "p/rp1m", "root": "/data/rp1m", "episodes": [0, 1]}
    assert recipe["train"]["seed"] == 1000 and recipe["train"]["steps"] == 5


@pytest.mark.parametrize(
    ("edit", "says"),
    [
        ({"cells": [{"models": ["nope"]}]}, r"cells\[0\].models: \['nope'\]: not among"),
        ({"cells": [{"seeds": [-1]}]}, r"cells\[0\].seeds must be a list of non-negative integers"),
        ({"cells": [{"sizes": ["t12"], "bogus": 1}]}, r"cells\[0\] has unknown keys \['bogus'\]"),
        ({"datasets": {"a": {"repo_id": "x/y", "kind": "rp2m"}}}, "datasets.a.kind must be one of"),
        ({"dataset": {"repo_id": "x/y"}}, "give exactly one of 'dataset'"),
        ({"train_overrides": {"seed": 3}}, "train_overrides.seed and cells"),
        ({"parallel": 0}, "parallel must be a positive integer"),
    ],
)
def test_study_recipe_errors_name_the_field(tmp_path: Path, edit: dict, says: str) -> None:
    with pytest.raises(CompareError, match=says):
        load_compare_recipe(_study(tmp_path, **edit))


@pytest.mark.parametrize("parallel", [1, 2])
def test_table_over_seeds_with_the_paper_beside_it(tmp_path: Path, parallel: int) -> None:
    cfg = load_compare_recipe(_study(tmp_path, parallel=parallel))
    result = run_compare(cfg, trainer=fake_trainer, evaluator=fake_evaluator, by_song=BY_SONG, frames=FRAMES)
    rows = {(r["model"], r["dataset"], r["train_size"]): r for r in result.rows}
    assert [(r["model"], r["dataset"], r["n_train_songs"]) for r in result.rows] == [
        ("fmt", "rp1m-plus-plus", 12), ("fmt", "rp1m-plus-plus", 100), ("fmt", "rp1m-plus-plus", 300),
        ("ddim", "rp1m-plus-plus", 300), ("fmt", "rp1m", 300)]  # one row per (model, dataset, size)  # fmt: skip
    fmt300 = rows[("fmt", "rp1m-plus-plus", "t300")]
    assert fmt300["n_seeds"] == 3 and fmt300["seeds"] == "1000 1001 1002"
    assert fmt300["ood_f1_mean"] == pytest.approx(0.71) and fmt300["ood_f1_sd_seeds"] == pytest.approx(0.01)
    assert (fmt300["ood_f1_min"], fmt300["ood_f1_max"]) == pytest.approx((0.70, 0.72))
    assert fmt300["paper_in_ood"] == "0.85 / 0.45" and rows[("ddim", "rp1m-plus-plus", "t300")][
        "paper_in_ood"] == "0.85 / 0.25"  # fmt: skip
    assert rows[("fmt", "rp1m", "t300")]["paper_in_ood"] == "4–6 pts below RP1M++"
    assert (
        fmt300["epochs_of_cell_frames"] == pytest.approx(2.0) and fmt300["train_steps"] == 1200
    )  # 2*6000/10
    md = result.files["md"].read_text()
    assert "| fmt | rp1m-plus-plus | t300 | 300 | 600 | 1200 | 2.0 | 3 | 1.010 ± 0.010 (1.000–1.020) |" in md
    assert "capped at 200 control steps (10 s at 20 Hz)" in md and "GiantMIDI-Piano" in md
    assert "fmt on rp1m-plus-plus, ood F1 by training songs: 12: " in md and "rises at every step: yes" in md
    assert (
        "fmt − ddim (rp1m-plus-plus, 300 songs): ood F1 +21.0 points (seeds 3 / 1); beyond the seed spread"
        in md
    )
    assert "RP1M++ − RP1M (fmt, 300 songs): ood F1 +6.0 points" in md
    logs = list((Path(cfg.out) / "cells").glob("*/cell.log"))
    assert len(logs) == (9 if parallel > 1 else 0)  # a worker's output goes to its cell's log


def test_card_sized_train_set(tmp_path: Path) -> None:
    """A size named by a dataset card: its build.yaml's songs, read when the study runs."""
    card = REPO / "dataset_cards" / "rp1m-plus-plus-tiny"
    path = _study(tmp_path, train_sizes=[{"name": "tiny", "card": str(card)}],
                  cells=[{"models": ["fmt"], "seeds": [1000]}])  # fmt: skip
    songs = yaml.safe_load((card / "build.yaml").read_text())["songs"]["ids"]
    by_song = {s: [i] for i, s in enumerate(songs)}
    result = run_compare(load_compare_recipe(path), trainer=fake_trainer, evaluator=fake_evaluator,
                         by_song=by_song, frames={i: 10 for i in range(len(songs))})  # fmt: skip
    assert result.rows[0]["n_train_songs"] == len(songs)
    with pytest.raises(
        CompareError, match=r"dataset rp1m-plus-plus: train size tiny: 1 of 3 songs have no episodes"
    ):
        run_compare(load_compare_recipe(path), trainer=fake_trainer, evaluator=fake_evaluator,
                    by_song=dict(list(by_song.items())[:2]), frames={0: 10, 1: 10})  # fmt: skip


def test_shipped_study_recipe() -> None:
    cfg = load_compare_recipe(REPO / "recipes" / "compare_scale_cpu.yaml")
    assert [s.split for s in cfg.train_sizes] == ["train-12", "train-100", "train-300"]
    cells = {(c.model, c.dataset, c.size.name): [] for c in cfg.cells}
    for c in cfg.cells:
        cells[c.model, c.dataset, c.size.name].append(c.seed)
    assert cells == {
        ("fmt", "rp1m-plus-plus", "train-12"): [1000, 1001, 1002],
        ("fmt", "rp1m-plus-plus", "train-300"): [1000, 1001, 1002],
        ("fmt", "rp1m-plus-plus", "train-100"): [1000],
        ("fm_unet", "rp1m-plus-plus", "train-300"): [1000],
        ("ddim", "rp1m-plus-plus", "train-300"): [1000],
        ("fmt", "rp1m", "train-300"): [1000, 1001, 1002],
    }
    assert (
        cfg.budget.epochs == 3 and cfg.budget.steps is None and cfg.parallel == 2 and cfg.torch_threads == 1
    )
    assert cfg.eval.splits == {"in": "train-12", "ood": "ood-100"} and cfg.eval.max_steps == 200
    assert cfg.datasets["rp1m"]["kind"] == "rp1m" and cfg.datasets["rp1m-plus-plus"]["root"].endswith("-300")
    assert {m: p.name for m, p in cfg.models.items()} == {
        "fmt": "train_fmt_cpu.yaml", "fm_unet": "train_fm_unet_cpu.yaml", "ddim": "train_ddim_cpu.yaml"}  # fmt: skip


def test_one_seed_pass_of_the_shipped_study() -> None:
    """The README's one-seed pass (every row once, the 12-song FMT over its 3 seeds) is the full recipe with
    --cells: the same cell folders, so the full run afterwards trains only the 300-song seeds 1001 / 1002."""
    full = load_compare_recipe(REPO / "recipes" / "compare_scale_cpu.yaml")
    part = select_cells(load_compare_recipe(REPO / "recipes" / "compare_scale_cpu.yaml"),
                        ["*__seed1000", "fmt__train-12__*"])  # fmt: skip
    assert [c.key for c in part.cells] == [
        c.key for c in full.cells if c.seed == 1000 or c.size.name == "train-12"
    ]
    assert {(c.model, c.dataset, c.size.name) for c in part.cells} == {
        (c.model, c.dataset, c.size.name) for c in full.cells}  # every row of the table once  # fmt: skip
    assert {c.seed for c in part.cells if c.size.name == "train-300"} == {1000} and len(part.cells) == 8


def test_a_part_of_the_study_then_the_rest(tmp_path: Path) -> None:
    """--cells runs and tabulates only the matching cells; the whole recipe afterwards skips them."""
    part = select_cells(load_compare_recipe(_study(tmp_path)), ["*__seed1000"])
    result = run_compare(part, trainer=fake_trainer, evaluator=fake_evaluator, by_song=BY_SONG, frames=FRAMES)
    assert [r["n_seeds"] for r in result.rows if r["model"] != "zero"] == [1] * 5
    done = sorted(p.parent.name for p in (Path(part.out) / "cells").glob("*/cell.json"))
    assert done == sorted(c.key for c in part.cells) and all(k.endswith("seed1000") for k in done)
    trained = {k: (Path(part.out) / "cells" / k / "trained.json").stat().st_mtime_ns for k in done}
    result = run_compare(load_compare_recipe(_study(tmp_path)), trainer=fake_trainer, evaluator=fake_evaluator,
                         by_song=BY_SONG, frames=FRAMES)  # fmt: skip
    assert {k: (Path(part.out) / "cells" / k / "trained.json").stat().st_mtime_ns for k in done} == trained
    assert {r["train_size"]: r["n_seeds"] for r in result.rows if r["model"] == "fmt" and r["dataset"] ==
            "rp1m-plus-plus"} == {"t12": 3, "t100": 1, "t300": 3}  # fmt: skip


def test_cells_pattern_that_matches_nothing_names_the_recipe(tmp_path: Path) -> None:
    path = _study(tmp_path)
    with pytest.raises(CompareError, match=re.escape("study.yaml: --cells ['*__seed7'] match(es) no cell")):
        select_cells(load_compare_recipe(path), ["fmt__*", "*__seed7"])


def test_cpu_recipe_names_the_tiny_cards_songs() -> None:
    """compare_cpu.yaml trains on songs of the tiny card as the dataset names them (its segment ids)."""
    card = yaml.safe_load((REPO / "dataset_cards" / "rp1m-plus-plus-tiny" / "build.yaml").read_text())
    cfg = load_compare_recipe(REPO / "recipes" / "compare_cpu.yaml")
    for size in cfg.train_sizes:
        assert set(size.songs) <= set(card["songs"]["ids"]), size.name
    assert set(cfg.eval.splits.values()) <= set(card["songs"]["ids"])
