"""Fixed hand offsets (EnvOptions.hand_offset) and the offset-grid evaluation of residual specialists."""

from __future__ import annotations

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from pianoverse.env import layout
from pianoverse.env.gym_env import PianoEnv
from pianoverse.env.options import EnvOptions, offset_grid
from pianoverse.rl.droq import DroQConfig
from pianoverse.rl.residual import ResidualConfig
from pianoverse.rl.specialist import (
    ConfigError,
    SpecialistConfig,
    config_from_dict,
    evaluate,
    evaluate_offsets,
    evaluate_start,
    load_specialist,
    make_env,
    summarise,
    train,
)

TASK = "robopianist/CMajorChordProgressionTwoHands"
TIPS = layout.AGENT_POS["fingertip_positions"].slice


def _tips(offset: float, resets: int = 1) -> np.ndarray:
    env = PianoEnv(task=TASK, render_mode=None, hand_offset=offset)
    try:
        for seed in range(resets):
            obs, _ = env.reset(seed=seed)
        return obs["agent_pos"][TIPS].reshape(layout.N_FINGERTIPS, 3)
    finally:
        env.close()


def test_hand_offset_moves_both_hands_along_the_keyboard_once_per_episode() -> None:
    rest, shifted = _tips(0.0), _tips(0.02, resets=3)  # three resets: the offset must not add up
    np.testing.assert_allclose(shifted[:, 1] - rest[:, 1], 0.02, atol=1e-6)  # float32 observations
    np.testing.assert_allclose(shifted[:, [0, 2]], rest[:, [0, 2]], atol=1e-6)  # float32 observations


@pytest.mark.parametrize("bad", [float("nan"), "1cm", True])
def test_hand_offset_must_be_a_finite_number(bad) -> None:
    with pytest.raises(ValueError, match="hand_offset must be"):
        EnvOptions(hand_offset=bad)


def test_offset_grid() -> None:
    assert offset_grid(1) == [0.0]
    grid = offset_grid(11)
    assert grid[0] == -0.05 and grid[-1] == 0.05 and grid[5] == 0.0
    np.testing.assert_allclose(np.diff(grid), 0.01)
    with pytest.raises(ValueError, match="at least 1"):
        offset_grid(0)


def test_summarise_pairs_each_offset_with_its_prior() -> None:
    rows = [
        {"offset": -0.01, "policy": "specialist", "f1": 0.7},
        {"offset": -0.01, "policy": "prior", "f1": 0.5},
        {"offset": 0.01, "policy": "specialist", "f1": 0.4},
        {"offset": 0.01, "policy": "prior", "f1": 0.6},
    ]
    s = summarise(rows)
    assert s["specialist_mean"] == pytest.approx(0.55) and s["prior_mean"] == pytest.approx(0.55)
    assert s["diff_mean"] == pytest.approx(0.0) and s["above_prior"] == 1.0
    assert s["diff_se"] == pytest.approx(np.std([0.2, -0.2], ddof=1) / np.sqrt(2))


def _piano_run(tmp_path, **kw):
    droq = DroQConfig(hidden_dims=(16, 16), batch_size=8, warmup_steps=100, replay_size=200)
    cfg = SpecialistConfig(
        song="robopianist/CMajorScaleTwoHands", steps=24, eval_interval=24, checkpoint_interval=24, droq=droq,
        env={"max_episode_steps": 24}, residual=ResidualConfig(prior="ik", scale=0.1), **kw,
    )  # fmt: skip
    res = train(cfg, tmp_path / "run", progress=False)  # 24 steps < warm-up: the residual is still zero
    return cfg, load_specialist(tmp_path / "run"), res


def test_offset_grid_evaluation_and_cli(tmp_path) -> None:
    cfg, sp, _ = _piano_run(tmp_path)
    rows = evaluate_offsets(sp, [-0.05, 0.0, 0.05])
    by = {(r["offset"], r["policy"]): r for r in rows}
    assert len(rows) == 6
    for off in (-0.05, 0.0, 0.05):  # a zero residual plays its prior exactly, from every start
        assert by[off, "specialist"]["eval_return"] == by[off, "prior"]["eval_return"]
    # offset 0 is the training env's own episode, and the other offsets start elsewhere
    env = make_env(cfg)
    zero = np.zeros(env.action_space.shape, np.float32)
    assert by[0.0, "prior"]["eval_return"] == evaluate(lambda o: zero, env, 1, 0)["eval_return"]
    env.close()
    assert by[-0.05, "prior"]["eval_r_ot"] != by[0.05, "prior"]["eval_r_ot"] != by[0.0, "prior"]["eval_r_ot"]

    from pianoverse.cli.specialist import register

    app = typer.Typer()
    register(app)
    app.callback()(lambda: None)
    r = CliRunner().invoke(app, ["specialist", "eval", str(tmp_path / "run"), "--prior", "--offsets", "3"])
    assert r.exit_code == 0, r.output
    assert "+0.0500" in r.output and "difference +0.000" in r.output and "on 0 of 3" in r.output, r.output
    r = CliRunner().invoke(
        app, ["specialist", "eval", str(tmp_path / "run"), "--offsets", "3", "--stochastic"]
    )
    assert r.exit_code == 2 and "drop --stochastic" in r.output, r.output


def test_training_can_evaluate_on_the_offset_grid(tmp_path) -> None:
    """eval_offsets=N: each curve point is the mean over the grid's N starts, as evaluate_offsets scores them."""
    cfg, sp, res = _piano_run(tmp_path, eval_offsets=3)
    rows = evaluate_offsets(sp, offset_grid(3), prior=False)
    assert len({r["eval_r_ot"] for r in rows}) == 3  # three different starts
    for key in ("eval_return", "f1", "eval_r_ot"):
        assert res.metrics[key] == pytest.approx(np.mean([r[key] for r in rows]), rel=1e-12)
    # the untrained start (a study's step 0) is scored on the same grid: here the run's one evaluation exactly
    first = json.loads((tmp_path / "run" / "curve.json").read_text())[0]
    assert evaluate_start(cfg) == {
        k: v for k, v in first.items() if k not in ("step", "train_return", "temperature", "wall_s")
    }
    with pytest.raises(ConfigError, match="drop randomize_hand_positions"):
        config_from_dict({**cfg.to_dict(), "eval_env": {"randomize_hand_positions": True}})
    with pytest.raises(ConfigError, match="eval_offsets must be >= 0"):
        config_from_dict({**cfg.to_dict(), "eval_offsets": -1})
