"""benchmarks/specialist_curves.py --at: the issue's side-by-side table is read off the runs' curves."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import pianoverse

REPO = Path(pianoverse.__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location(
        "specialist_curves_under_test", REPO / "benchmarks" / "specialist_curves.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(song: str, method: str, points: dict[int, tuple[float, float]]) -> dict:
    curve = [
        {"step": s, "f1": f1, "onset_f1": on, "wall_s": s / 25.0} for s, (f1, on) in sorted(points.items())
    ]
    return {"cfg": SimpleNamespace(song=song), "method": method, "curve": curve}


def test_table_reads_each_step_keeps_the_furthest_run_and_medians_the_songs_that_reached_it() -> None:
    table_at = _script().table_at
    runs = [
        _run("a", "plain", {0: (0.0, 0.0), 50_000: (0.2, 0.1)}),
        _run("a", "residual", {0: (0.5, 0.1), 50_000: (0.7, 0.3)}),
        _run("a", "residual", {0: (0.5, 0.1)}),  # a shorter duplicate: the longer run is kept
        _run("b", "residual", {0: (0.6, 0.2), 50_000: (0.9, 0.4), 200_000: (0.95, 0.5)}),
        _run("c", "plain", {0: (0.0, 0.0)}),  # started, not yet evaluated: no wall time
    ]
    header, rows = table_at(runs, [0, 50_000, 200_000])
    assert header[:3] == ["song", "plain @ 0k F1", "plain @ 0k onset"]
    assert "residual @ 200k F1" in header and header[-1] == "residual wall min"
    by_song = {r[0]: dict(zip(header, r, strict=True)) for r in rows}
    assert by_song["a"]["residual @ 50k F1"] == "0.700"
    assert by_song["a"]["residual @ 200k F1"] == "-"
    assert by_song["b"]["plain @ 50k F1"] == "-"  # song b has no plain run
    assert by_song["b"]["plain wall min"] == "-"
    assert (
        by_song["b"]["residual wall min"] == f"{200_000 / 25 / 60:.1f}"
    )  # wall time to the last step asked for
    median = by_song["median"]
    assert median["residual @ 50k F1"] == "0.800 (n=2)"
    assert median["residual @ 200k F1"] == "0.950 (n=1)"
    assert median["plain @ 50k onset"] == "0.100 (n=1)"
    assert by_song["c"]["plain wall min"] == "-" and median["plain @ 0k F1"] == "0.000 (n=2)"
    assert median["residual wall min"] == ""


def test_best_column_is_the_best_evaluation_up_to_the_step_for_runs_that_reached_it() -> None:
    table_at = _script().table_at
    runs = [
        _run(
            "a",
            "residual",
            {0: (0.9, 0.1), 2_500: (0.4, 0.1), 40_000: (0.8, 0.3), 50_000: (0.7, 0.3), 60_000: (0.95, 0.4)},
        ),  # fmt: skip
        _run("b", "residual", {0: (0.5, 0.1), 2_500: (0.6, 0.2)}),  # not at 50k yet: no best column value
    ]
    header, rows = table_at(runs, [0, 50_000], best_to=50_000)
    assert header == ["song", "residual @ 0k F1", "residual @ 0k onset", "residual @ 50k F1", "residual @ 50k onset",
                      "residual best ≤ 50k", "residual wall min"]  # fmt: skip
    by_song = {r[0]: dict(zip(header, r, strict=True)) for r in rows}
    # step 0 (the untrained start) and evaluations after 50k do not count
    assert by_song["a"]["residual best ≤ 50k"] == "0.800 @ 40k"
    assert by_song["b"]["residual best ≤ 50k"] == "-"
    assert by_song["median"]["residual best ≤ 50k"] == "0.800 (n=1)"
    assert by_song["median"]["residual wall min"] == ""


def test_window_column_is_the_median_of_the_evaluations_in_the_range() -> None:
    table_at = _script().table_at
    points = {0: (0.9, 0.1), 20_000: (0.1, 0.0), 25_000: (0.4, 0.1), 40_000: (0.8, 0.3), 50_000: (0.6, 0.3)}
    runs = [
        _run("a", "residual", points),
        _run("b", "residual", {0: (0.5, 0.1), 30_000: (0.6, 0.2)}),  # not at 50k yet
    ]
    header, rows = table_at(runs, [50_000], best_to=50_000, window=(25_000, 50_000))
    assert header[-3:] == ["residual best ≤ 50k", "residual median 25k–50k", "residual wall min"]
    by_song = {r[0]: dict(zip(header, r, strict=True)) for r in rows}
    assert by_song["a"]["residual median 25k–50k"] == "0.600"  # of 0.4, 0.8, 0.6: not step 0, not 20k
    assert by_song["b"]["residual median 25k–50k"] == "-"
    assert by_song["median"]["residual median 25k–50k"] == "0.600 (n=1)"
    assert by_song["median"]["residual wall min"] == ""


def test_a_residual_on_a_differently_set_prior_gets_its_own_column():
    from dataclasses import replace

    from pianoverse.rl.residual import pin_prior
    from pianoverse.rl.specialist import load_recipe

    recipe = REPO / "recipes" / "specialist_residual_droq_cpu.yaml"
    method_of = _script().method_of
    lifted = load_recipe(recipe, ["--residual.prior_options.lift_wrong=true", "--residual.scale=0.03"])
    assert method_of(load_recipe(recipe, ["--residual=null"])) == "plain DroQ"
    assert method_of(load_recipe(recipe)) == "residual DroQ (ik, 0.1)"
    assert method_of(lifted) == "residual DroQ (ik lift_wrong=True, 0.03)"
    assert (
        method_of(load_recipe(recipe, ["--residual.warmup=prior"])) == "residual DroQ (ik, 0.1, warmup=prior)"
    )
    assert (
        method_of(load_recipe(recipe, ["--residual.penalty=0.5"])) == "residual DroQ (ik, 0.1, penalty=0.5)"
    )
    offsets = ["--eval_episodes=5", "--eval_env.randomize_hand_positions=true"]
    assert (
        method_of(load_recipe(recipe, offsets))
        == "residual DroQ (ik, 0.1; eval 5 ep randomize_hand_positions=True)"
    )
    assert method_of(load_recipe(recipe, ["--residual=null", *offsets])) == (
        "plain DroQ (eval 5 ep randomize_hand_positions=True)"
    )
    # a run's config.json pins every IK option: only the one set apart from the defaults names the column
    pinned = replace(lifted, residual=pin_prior(lifted.residual))
    assert len(pinned.residual.prior_options) > 1
    assert method_of(pinned) == method_of(lifted)
    # a run dir of the curves script is labelled with its method; any other dir by its config
    label = _script().method_label
    song = replace(lifted, song="robopianist/CMajorScaleTwoHands")
    assert label(Path("runs/curves/residual003__robopianist_CMajorScaleTwoHands"), song) == "residual003"
    assert label(Path("runs/cmajor_residual"), song) == method_of(lifted)
    assert label(Path("runs/x__seg-other"), song) == method_of(lifted)


def test_step0_is_the_residual_runs_prior_evaluation() -> None:
    """The table's 0k point of a residual run evaluates the zero-started learner, i.e. its prior exactly (with the
    averaged policy on too): the same figures as evaluating a zero residual."""
    import dataclasses

    import numpy as np

    from pianoverse.rl.droq import DroQConfig
    from pianoverse.rl.residual import ResidualConfig
    from pianoverse.rl.specialist import EVAL_SEED_OFFSET, SpecialistConfig, evaluate, make_env

    droq = DroQConfig(hidden_dims=(16, 16), batch_size=8, warmup_steps=20, replay_size=100)
    cfg = SpecialistConfig(
        env_id="MountainCarContinuous-v0",
        env={"max_episode_steps": 30},
        steps=60,
        eval_episodes=2,
        droq=droq,
        residual=ResidualConfig(prior="zero", scale=0.5),
    )
    env = make_env(cfg, evaluation=True)
    expected = evaluate(lambda obs: np.zeros(1, np.float32), env, 2, EVAL_SEED_OFFSET + cfg.seed)
    env.close()
    step0 = _script().step0
    assert step0(cfg) == expected
    averaged = dataclasses.replace(cfg, droq=dataclasses.replace(droq, policy_average_rate=0.1))
    assert step0(averaged) == expected


def test_grid_column_reads_the_saved_grid_result_and_medians_the_differences(tmp_path) -> None:
    """--grid N: each run's result as benchmarks/residual_offsets.py saved it beside the model, with that model's
    step; a run with none shows "-", and the median row is the median residual-minus-prior difference."""
    from pianoverse.rl.offset_eval import grid_file, load_grid, save_grid

    script = _script()
    result = {"step": "200000", "prior_mean": 0.6, "specialist_mean": 0.75, "diff_mean": 0.15, "diff_se": 0.02,
              "above_prior": 10.0, "offsets": 11.0}  # fmt: skip
    save_grid(tmp_path / "a", 11, {**result, "rows": []})
    assert grid_file(tmp_path / "a", 11).is_file() and load_grid(tmp_path / "a", 5) is None
    runs = [
        {**_run("a", "residual", {50_000: (0.7, 0.3)}), "grid": load_grid(tmp_path / "a", 11)},
        {
            **_run("b", "residual", {50_000: (0.5, 0.2)}),
            "grid": {**result, "diff_mean": -0.05, "step": "54471"},
        },
        {**_run("c", "residual", {50_000: (0.6, 0.2)}), "grid": None},
    ]
    header, rows = script.table_at(runs, [50_000], grid=11)
    column = "residual grid 11: prior → residual, diff (SE), above"
    assert header[-2:] == [column, "residual wall min"]
    by_song = {r[0]: dict(zip(header, r, strict=True)) for r in rows}
    assert by_song["a"][column] == "0.600 → 0.750, +0.150 (0.020), 10 of 11 @ 200k"
    assert by_song["b"][column].endswith("-0.050 (0.020), 10 of 11 @ 54.471k")
    assert by_song["c"][column] == "-"
    assert by_song["median"][column] == "+0.050 (n=2)"
    assert by_song["median"]["residual @ 50k F1"] == "0.600 (n=3)"


def test_a_broken_grid_file_names_the_file(tmp_path) -> None:
    import pytest

    from pianoverse.rl.offset_eval import grid_file, load_grid

    grid_file(tmp_path, 11).write_text("{not json")
    with pytest.raises(ValueError, match="offsets_11.json: not valid JSON"):
        load_grid(tmp_path, 11)
