"""The model card's eval table: read from a compare cell's eval_*/eval_info.json, rendered with the commands that
reproduce each row, and machine-readable as model-index metadata."""

from __future__ import annotations

from pathlib import Path

import pytest

from pianoverse.eval.aggregate import PIANO_METRICS, EpisodeResult, build_eval_info, write_json_atomic
from pianoverse.policies.card_evals import CardEvalError, eval_rows
from pianoverse.policies.hub import render_model_card


def _eval(out: Path, songs: str, f1s: list[float], max_steps: int | None = 200) -> None:
    res = []
    for i, f1 in enumerate(f1s):
        m = dict.fromkeys(PIANO_METRICS, 0.5)
        m["f1"] = f1
        res.append(EpisodeResult(songs, f"song{i}", 0, 0, 10, 1.0, 1.0, False, m))
    meta = {"songs": songs, "episodes": 1, "max_steps": max_steps, "seed": 0, "env_options": {}}
    write_json_atomic(build_eval_info(res, 1.0, meta), out / "eval_info.json")


def test_card_from_a_compare_cell(tmp_path: Path) -> None:
    from huggingface_hub import ModelCard

    from pianoverse.testing import untrained_fmt

    cell = tmp_path / "cell"
    _eval(cell / "eval_in", "train-12", [0.6, 0.8])
    _eval(cell / "eval_ood", "ood-100", [0.2, 0.3, 0.4], max_steps=None)
    rows = eval_rows([cell])
    assert [(r["songs"], r["n_songs"]) for r in rows] == [("train-12", 2), ("ood-100", 3)]
    assert rows[0]["f1"] == pytest.approx(0.7) and rows[1]["f1"] == pytest.approx(0.3)

    policy = untrained_fmt(tmp_path / "p", dim=32, n_layers=1, n_heads=4)
    card = ModelCard(render_model_card(policy, "org/fmt", evals=[cell]))
    got = {(r.dataset_name, r.metric_type): r.metric_value for r in card.data.eval_results}
    assert got[("train-12", "f1")] == pytest.approx(0.7) and got[("ood-100", "recall")] == pytest.approx(0.5)
    assert (
        "pianoverse eval --policy org/fmt --songs train-12 --episodes 1 --seed 0 --max-steps 200" in card.text
    )
    assert "pianoverse eval --policy org/fmt --songs ood-100 --episodes 1 --seed 0 --out eval/" in card.text
    assert "| `ood-100` | 3 | 1 | none | 0 | 0.300 ± 0.082 |" in card.text  # population SD over the songs
    bare = ModelCard(render_model_card(policy, "org/fmt"))
    assert bare.data.eval_results is None and "Not evaluated when it was pushed" in bare.text


def test_a_folder_without_evals_is_refused(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(CardEvalError, match="no eval_info.json here or in its sub-folders"):
        eval_rows([tmp_path / "empty"])
    (tmp_path / "bad.json").write_text('{"overall": {}}')
    with pytest.raises(CardEvalError, match="not an eval_info.json written by pianoverse eval"):
        eval_rows([tmp_path / "bad.json"])
