"""Residual DroQ: zero start = the prior, exploration bounded by the scale, resume, train-many, load and eval."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from fixtures.weights import same_tensors, saved_weights

from pianoverse.rl import residual
from pianoverse.rl.droq import DroQ, DroQConfig
from pianoverse.rl.residual import PRIOR_KEY, ResidualConfig, ResidualEnv, ResidualSpecialist, compose
from pianoverse.rl.specialist import (
    ConfigError,
    SpecialistConfig,
    config_from_dict,
    flatten_obs,
    load_recipe,
    load_specialist,
    train,
    train_many,
)

REPO = Path(__file__).resolve().parents[2]
EP = 40  # MountainCarContinuous-v0 (actions in [-1, 1], like the piano's) cut to 40-step episodes
SONGS = ["robopianist/CMajorScaleTwoHands", "robopianist/TwinkleTwinkleRousseau"]


class WavePrior:
    """A stateful, deterministic test prior: a sine of the steps since reset, near the action bounds."""

    def __init__(self, action_dim: int) -> None:
        self.action_dim, self.t = action_dim, 0

    def reset(self, seed: int) -> None:
        self.t = 0

    def act(self, obs) -> np.ndarray:
        self.t += 1
        return np.full(self.action_dim, 0.97 * np.sin(0.3 * self.t), np.float32)


@pytest.fixture
def wave_prior(monkeypatch):
    monkeypatch.setitem(residual.PRIORS, "wave", lambda action_dim, env, env_options: WavePrior(action_dim))
    return "wave"


def _tiny(prior: str = "zero", scale: float = 0.1, **kw) -> SpecialistConfig:
    droq = DroQConfig(
        hidden_dims=(16, 16), batch_size=8, warmup_steps=20, replay_size=1000, update_interval=1
    )
    base = dict(env_id="MountainCarContinuous-v0", env={"max_episode_steps": EP}, steps=2 * EP,
                eval_interval=EP, checkpoint_interval=EP, droq=droq, bootstrap_terminal=False,
                residual=ResidualConfig(prior=prior, scale=scale))  # fmt: skip
    base.update(kw)
    return SpecialistConfig(**base)


def test_experimental_options_are_fields_and_off_by_default():
    from dataclasses import fields

    from pianoverse.rl import droq

    for cls, listed in ((ResidualConfig, residual.EXPERIMENTAL), (DroQConfig, droq.EXPERIMENTAL)):
        names = {f.name for f in fields(cls)}
        assert listed and set(listed) <= names
    assert (ResidualConfig().warmup, ResidualConfig().penalty, DroQConfig().policy_average_rate) == (
        "uniform",
        0,
        0,
    )


def test_the_route_is_built_once_from_the_config():
    """Plain and residual DroQ differ only in their route: the env it wraps, the agent's start, the warm-up."""
    from pianoverse.rl.specialist import PlainRoute, ResidualRoute, init_agent, route_for

    plain, res = route_for(_tiny(residual=None)), route_for(_tiny(scale=0.2))
    assert type(plain) is PlainRoute and isinstance(res, ResidualRoute) and res.residual.scale == 0.2
    env = gym.make("MountainCarContinuous-v0")
    assert plain.wrap_env(env, {}) is env and isinstance(res.wrap_env(env, {}), ResidualEnv)
    rng_a, rng_b = np.random.default_rng(0), np.random.default_rng(0)
    assert np.array_equal(plain.warmup_action(3, rng_a), res.warmup_action(3, rng_b))  # uniform residuals
    anchored = route_for(_tiny(residual=ResidualConfig(warmup="prior")))
    assert not anchored.warmup_action(3, rng_a).any()
    x = torch.randn(8, 3)
    assert init_agent(_tiny(residual=None), 3, 1).act(x, deterministic=True).abs().sum() > 0
    assert not init_agent(_tiny(), 3, 1).act(x, deterministic=True).any()  # zero residual


def test_compose_clips_and_stays_within_scale():
    prior = np.array([0.0, 0.95, -0.95, 1.0], np.float32)
    for residual_action in (np.ones(4), -np.ones(4), np.full(4, 7.0), np.zeros(4)):
        out = compose(prior, residual_action, 0.1)
        assert np.all(np.abs(out) <= 1.0) and np.all(np.abs(out - prior) <= 0.1 + 1e-7)
    assert np.array_equal(compose(prior, np.zeros(4), 0.1), prior)
    np.testing.assert_allclose(compose(prior, np.ones(4), 0.1), [0.1, 1.0, -0.85, 1.0], atol=1e-7)


def test_wrapper_observes_the_prior_and_rejects_other_action_spaces(wave_prior):
    env = ResidualEnv(gym.make("MountainCarContinuous-v0"), WavePrior(1), 0.2)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", PRIOR_KEY} and env.observation_space.contains(obs)
    assert flatten_obs(obs).shape == (3,) and flatten_obs(obs)[-1] == obs[PRIOR_KEY][0]
    nxt, _, _, _, info = env.step(np.ones(1, np.float32))
    assert np.array_equal(info[PRIOR_KEY], obs[PRIOR_KEY])  # the step used the prior's action the obs showed
    assert np.isclose(info["executed_action"][0], min(obs[PRIOR_KEY][0] + 0.2, 1.0))
    with pytest.raises(ValueError, match=r"Box\(-1, 1\)"):
        ResidualEnv(gym.make("Pendulum-v1"), WavePrior(1), 0.1)


def test_the_penalty_takes_the_residual_mean_square_from_the_reward(wave_prior):
    """Same env, seed and actions: the penalised reward is the plain one minus penalty x mean(residual^2);
    the residual is counted within its bound, and a residual of zero costs nothing."""
    plain = ResidualEnv(gym.make("MountainCarContinuous-v0"), WavePrior(1), 0.2)
    taxed = ResidualEnv(gym.make("MountainCarContinuous-v0"), WavePrior(1), 0.2, penalty=0.5)
    plain.reset(seed=3)
    taxed.reset(seed=3)
    for action, cost in ((np.full(1, 0.4, np.float32), 0.5 * 0.16), (np.full(1, -3.0, np.float32), 0.5),
                         (np.zeros(1, np.float32), 0.0)):  # fmt: skip
        _, r_plain, *_ = plain.step(action)
        _, r_taxed, *_ = taxed.step(action)
        assert r_taxed == pytest.approx(r_plain - cost)
    with pytest.raises(ValueError, match="residual.penalty"):
        ResidualConfig(penalty=-1.0)


def _record_deviations(monkeypatch) -> list[float]:
    """Each ResidualEnv step appends max |executed - prior| to the returned list."""
    deviations: list[float] = []
    step = ResidualEnv.step

    def recording_step(self, action):
        out = step(self, action)
        deviations.append(float(np.abs(out[4]["executed_action"] - out[4][PRIOR_KEY]).max()))
        return out

    monkeypatch.setattr(ResidualEnv, "step", recording_step)
    return deviations


def test_training_explores_within_scale_of_the_prior(wave_prior, monkeypatch, tmp_path):
    """Warm-up draws uniform residuals and SAC samples are tanh-squashed: every executed action is prior ± scale."""
    deviations = _record_deviations(monkeypatch)
    train(_tiny(wave_prior, scale=0.05, steps=3 * EP), tmp_path / "run", progress=False)
    warmup = 20
    assert len(deviations) > 3 * EP  # training steps and evaluation steps
    assert max(deviations) <= 0.05 + 1e-6
    assert max(deviations[:warmup]) > 0.025 and max(deviations[warmup : 3 * EP]) > 0.0  # it does explore


def test_an_anchored_warmup_plays_the_prior_then_explores(wave_prior, monkeypatch, tmp_path):
    """warmup "prior" (DAWN's data-anchored warm-up): every warm-up step executes the prior's action (residual 0),
    and the steps after it explore."""
    deviations = _record_deviations(monkeypatch)
    res = ResidualConfig(prior=wave_prior, scale=0.05, warmup="prior")
    train(_tiny(wave_prior, steps=3 * EP, residual=res), tmp_path / "run", progress=False)
    warmup = 20
    assert max(deviations[:warmup]) == 0.0 and max(deviations[warmup : 3 * EP]) > 0.0
    with pytest.raises(ValueError, match="residual.warmup must be one of"):
        ResidualConfig(warmup="noise")


@pytest.mark.parametrize(
    "average", [0.0, 0.1]
)  # droq.policy_average_rate: the averaged actor starts at zero too
def test_zero_start_is_the_prior_exactly(wave_prior, tmp_path, average):
    droq = dataclasses.replace(_tiny().droq, warmup_steps=EP + 1, policy_average_rate=average)
    cfg = _tiny(wave_prior, steps=EP, droq=droq)
    train(
        cfg, tmp_path / "run", progress=False
    )  # no update before the warm-up ends: the saved actor = step 0
    sp = load_specialist(tmp_path / "run")
    assert isinstance(sp, ResidualSpecialist) and sp.config == cfg
    env, prior = gym.make("MountainCarContinuous-v0"), WavePrior(1)
    obs, _ = env.reset(seed=3)
    sp.reset(3)
    for _ in range(10):
        a = sp.act(obs)
        assert np.array_equal(a, prior.act(obs)) and np.array_equal(
            sp.act(obs), a
        )  # same obs: prior not re-stepped
        obs = env.step(a)[0]
    with pytest.raises(ValueError, match="one observation at a time"):
        sp.act(np.stack([obs, obs]))
    # And the learner itself: a fresh residual actor's mean action is 0 for any observation.
    agent = DroQ(3, 1, cfg.droq)
    residual.zero_residual_start(agent)
    assert torch.equal(agent.act(torch.randn(64, 3), deterministic=True), torch.zeros(64, 1))


@pytest.mark.parametrize("average", [0.0, 0.1])  # with droq.policy_average_rate the average resumes too
def test_resume_reproduces_an_uninterrupted_residual_run_exactly(wave_prior, tmp_path, average):
    cfg = _tiny(wave_prior, steps=3 * EP, droq=dataclasses.replace(_tiny().droq, policy_average_rate=average))
    train(cfg, tmp_path / "straight", progress=False)
    killed = train(cfg, tmp_path / "resumed", progress=False, stop_after_steps=EP)
    assert killed.step == EP
    train(cfg, tmp_path / "resumed", resume=True, progress=False)
    assert same_tensors(saved_weights(tmp_path / "straight"), saved_weights(tmp_path / "resumed"))

    def rows(run: str) -> list[dict]:
        return [
            {k: v for k, v in r.items() if k != "wall_s"}
            for r in json.loads((tmp_path / run / "curve.json").read_text())
        ]

    assert rows("straight") == rows("resumed")
    other = dataclasses.replace(cfg, residual=ResidualConfig(prior=wave_prior, scale=0.3), steps=4 * EP)
    with pytest.raises(ConfigError, match="'residual' differs"):
        train(other, tmp_path / "resumed", resume=True, progress=False)
    anchored = dataclasses.replace(
        cfg, residual=ResidualConfig(prior=wave_prior, warmup="prior"), steps=4 * EP
    )
    with pytest.raises(ConfigError, match="'residual' differs"):
        train(anchored, tmp_path / "resumed", resume=True, progress=False)


def test_a_field_the_checkpoints_config_lacks_reads_as_its_default(wave_prior, tmp_path):
    """A config field added after a checkpoint was written, at the default, does not block its resume."""
    cfg = _tiny(wave_prior, steps=3 * EP)
    train(cfg, tmp_path / "run", progress=False, stop_after_steps=EP)
    (ckpt,) = (tmp_path / "run" / "checkpoints").glob("step_*")
    state = torch.load(ckpt / "state.pt", weights_only=True)
    del state["config"]["residual"]["warmup"]
    torch.save(state, ckpt / "state.pt")
    assert train(cfg, tmp_path / "run", resume=True, progress=False).step == 3 * EP


def test_configs_and_recipes(tmp_path):
    plain = load_recipe(REPO / "recipes" / "specialist_droq.yaml")
    assert plain.residual is None and plain.to_dict()["residual"] is None
    assert config_from_dict(plain.to_dict()) == plain
    recipe = REPO / "recipes" / "specialist_residual_droq_cpu.yaml"
    res = load_recipe(recipe)
    assert res.residual == ResidualConfig(prior="ik", scale=0.1, prior_options={})
    assert config_from_dict(res.to_dict()) == res
    # the other columns of the learning curves (experiments/specialist_curves/run.sh): the same recipe, one field
    # flag apart, so they cannot drift from it
    plain = load_recipe(recipe, ["--residual=null", "--droq.replay_size=50000"])
    assert plain.residual is None
    assert dataclasses.replace(res, residual=None, droq=plain.droq) == plain
    assert dataclasses.replace(res.droq, replay_size=50_000) == plain.droq
    small = load_recipe(recipe, ["--residual.scale=0.03"])  # PianoMime's scale
    assert small.residual == ResidualConfig(prior="ik", scale=0.03, prior_options={})
    assert dataclasses.replace(small, residual=res.residual) == res
    options = load_recipe(recipe, ["--residual.prior_options.press_lead=2"]).residual.prior_options
    assert options == {"press_lead": 2}
    with pytest.raises(ConfigError, match=r"with --residual.scale=0: .*scale must be"):
        load_recipe(recipe, ["--residual.scale=0"])
    bad = tmp_path / "bad.yaml"
    for text, msg in (("residual: {scale: 0}\n", "scale"), ("residual: {prior: nope}\n", "prior"),
                      ("residual: {scael: 0.1}\n", "unknown field")):  # fmt: skip
        bad.write_text(text)
        with pytest.raises(ConfigError, match=rf"bad.yaml.*{msg}"):
            load_recipe(bad)


def _piano_cfg(**kw) -> SpecialistConfig:
    droq = DroQConfig(hidden_dims=(16, 16), batch_size=8, warmup_steps=100, replay_size=200)
    base = dict(song=SONGS[0], steps=24, eval_interval=24, checkpoint_interval=24, droq=droq,
                env={"max_episode_steps": 24}, residual=ResidualConfig(prior="ik", scale=0.1))  # fmt: skip
    base.update(kw)
    return SpecialistConfig(**base)


def test_ik_residual_on_the_piano_starts_as_the_ik_controller(tmp_path):
    """Step 0 of residual DroQ plays exactly the IK's actions, through every loading path."""
    from pianoverse.control.ik import IKController
    from pianoverse.eval.policy import PolicySpec, load_policy
    from pianoverse.rl.specialist import EVAL_SEED_OFFSET, key_metrics, make_env

    cfg = _piano_cfg()
    res = train(cfg, tmp_path / "piano", progress=False)  # 24 steps < warm-up: the saved residual is step 0's
    sp = load_specialist(tmp_path / "piano")
    assert isinstance(sp, ResidualSpecialist) and (sp.obs_dim, sp.action_dim) == (1144, 39)
    adapter = load_policy(PolicySpec(str(tmp_path / "piano")))  # what `pianoverse eval --policy DIR` runs
    plain = make_env(dataclasses.replace(cfg, residual=None))
    ik = IKController.from_env(plain)
    obs, _ = plain.reset(seed=7)
    ik.reset(7)
    adapter.reset(7)
    for _ in range(12):
        a = ik.act(obs)
        assert np.array_equal(adapter.act(obs), a)
        obs = plain.step(a)[0]
    # The in-training evaluation (residual env, residual actor) scored what the IK alone scores.
    obs, _ = plain.reset(seed=EVAL_SEED_OFFSET)  # the IK alone on the evaluation episode
    ik.reset(EVAL_SEED_OFFSET)
    infos, done = [], False
    while not done:
        obs, _, term, trunc, info = plain.step(ik.act(obs))
        infos.append(info)
        done = term or trunc
    plain.close()
    alone = key_metrics(infos)
    assert res.metrics["f1"] == alone["f1"] and res.metrics["onset_f1"] == alone["onset_f1"]
    # config.json names the prior as the recipe did; loading rebuilds it from there
    saved = json.loads((tmp_path / "piano" / "config.json").read_text())["residual"]
    assert saved == {"prior": "ik", "scale": 0.1, "prior_options": {}, "warmup": "uniform", "penalty": 0.0}


def test_train_many_fans_out_residual_specialists(tmp_path):
    cfg = _piano_cfg(steps=12, eval_interval=12, env={"max_episode_steps": 12})
    manifest = train_many(SONGS, cfg, tmp_path / "many", workers=2, progress=False)
    for song in SONGS:
        entry = manifest["songs"][song]
        assert entry["status"] == "done", entry.get("error")
        d = tmp_path / "many" / entry["dir"]
        assert json.loads((d / "config.json").read_text())["residual"]["prior"] == "ik"
        sp = load_specialist(d)
        assert isinstance(sp, ResidualSpecialist) and sp.config.song == song
    again = train_many(SONGS, cfg, tmp_path / "many", workers=2, progress=False)  # finished songs are skipped
    assert all(e["status"] == "done" for e in again["songs"].values())


def test_cli_eval_and_hub_round_trip_of_a_residual_specialist(tmp_path):
    import typer
    from fixtures.hub import local_hub, use_endpoint
    from typer.testing import CliRunner

    from pianoverse.cli.specialist import register

    app = typer.Typer()
    register(app)
    app.callback()(lambda: None)
    train(_tiny("zero", steps=EP), tmp_path / "run", progress=False)
    runner = CliRunner()
    r = runner.invoke(app, ["specialist", "eval", str(tmp_path / "run"), "--episodes", "2"])
    assert r.exit_code == 0, r.output
    assert "eval_return" in r.output
    # --prior: a row for the prior alone. Its prior is the zero action, and MountainCar pays -0.1 a^2 a step (the
    # goal is out of a 40-step episode's reach), so the prior's return is exactly 0.
    r = runner.invoke(app, ["specialist", "eval", str(tmp_path / "run"), "--prior"])
    assert r.exit_code == 0, r.output
    rows = {
        line.split("│")[1].strip(): line.split("│")[2].strip()
        for line in r.output.splitlines()
        if "│" in line
    }
    assert set(rows) >= {"specialist", "prior (zero residual)"}, r.output
    assert rows["prior (zero residual)"] == "0.0000", r.output
    with local_hub(tmp_path / "hub") as endpoint, use_endpoint(endpoint):
        r = runner.invoke(
            app, ["specialist", "push", str(tmp_path / "run"), "--repo-id", "pianoverse-test/res"]
        )
        assert r.exit_code == 0, r.output
        r = runner.invoke(
            app, ["specialist", "pull", "pianoverse-test/res", "--out", str(tmp_path / "pulled")]
        )
        assert r.exit_code == 0, r.output
    pulled = load_specialist(tmp_path / "pulled")
    assert (
        isinstance(pulled, ResidualSpecialist) and pulled.config == load_specialist(tmp_path / "run").config
    )
    assert same_tensors(saved_weights(tmp_path / "run"), saved_weights(tmp_path / "pulled"))
