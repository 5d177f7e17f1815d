"""The specialist loop: determinism, exact resume, save/load, recipes, the CLI, the piano env and the Hub."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import typer
from fixtures.weights import same_tensors, saved_weights
from typer.testing import CliRunner

from pianoverse.cli.specialist import register
from pianoverse.rl.droq import DroQConfig
from pianoverse.rl.specialist import (
    ConfigError,
    SpecialistConfig,
    best_evaluation,
    best_score,
    config_from_dict,
    evaluate_start,
    load_recipe,
    load_specialist,
    train,
)

REPO = Path(__file__).resolve().parents[2]
EP = 50  # Pendulum-v1 episodes cut to 50 steps (gymnasium TimeLimit) to keep the tests fast


def _tiny(**kw) -> SpecialistConfig:
    """Pendulum, 16-unit networks: a full DroQ run of a few hundred steps in about a second."""
    droq = DroQConfig(
        hidden_dims=(16, 16), batch_size=8, warmup_steps=20, replay_size=1000, update_interval=1
    )
    base = dict(env_id="Pendulum-v1", env={"max_episode_steps": EP}, steps=2 * EP, eval_interval=EP,
                checkpoint_interval=EP, droq=droq, bootstrap_terminal=False)  # fmt: skip
    base.update(kw)
    return SpecialistConfig(**base)


def test_two_runs_with_one_seed_give_identical_weights(tmp_path):
    train(_tiny(), tmp_path / "a", progress=False)
    train(_tiny(), tmp_path / "b", progress=False)
    train(_tiny(seed=1, steps=EP), tmp_path / "c", progress=False)
    assert same_tensors(saved_weights(tmp_path / "a"), saved_weights(tmp_path / "b"))
    assert not same_tensors(saved_weights(tmp_path / "a"), saved_weights(tmp_path / "c"))


def test_resume_reproduces_an_uninterrupted_run_exactly(tmp_path):
    cfg = _tiny(steps=3 * EP)
    train(cfg, tmp_path / "straight", progress=False)
    killed = train(cfg, tmp_path / "resumed", progress=False, stop_after_steps=EP)
    assert killed.step == EP and not (tmp_path / "resumed" / "metrics.json").exists()
    with pytest.raises(FileExistsError, match="--resume"):
        train(cfg, tmp_path / "resumed", progress=False)
    res = train(cfg, tmp_path / "resumed", resume=True, progress=False)
    assert res.step == 3 * EP
    assert same_tensors(saved_weights(tmp_path / "straight"), saved_weights(tmp_path / "resumed"))

    def ckpt(run: Path) -> dict:
        return torch.load(run / "checkpoints" / "step_0000000150" / "state.pt", weights_only=True)

    def curve(run: Path) -> list[dict]:
        rows = json.loads((run / "curve.json").read_text())
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]

    a, b = ckpt(tmp_path / "straight"), ckpt(tmp_path / "resumed")
    assert same_tensors(a["agent"]["critic_opt"]["state"][0], b["agent"]["critic_opt"]["state"][0])
    assert torch.equal(
        a["agent"]["target_critic"]["qs.1.0.weight"], b["agent"]["target_critic"]["qs.1.0.weight"]
    )
    assert curve(tmp_path / "straight") == curve(tmp_path / "resumed")
    # Resuming a finished run is a no-op that reports it.
    assert train(cfg, tmp_path / "resumed", resume=True, progress=False).step == 3 * EP


def test_best_keeps_the_weights_of_the_best_evaluation_and_survives_a_resume(tmp_path):
    """best/ holds the weights of the run's highest-scoring evaluation: the same weights as a run stopped at that
    step; a killed and resumed run ends with the same best/; keep_best: false writes none."""
    cfg = _tiny(steps=4 * EP)
    run = tmp_path / "run"
    train(cfg, run, progress=False)
    curve = json.loads((run / "curve.json").read_text())
    top = max(curve, key=best_score)
    assert best_score(top) == top["eval_return"]  # Pendulum has no keys: the eval return decides
    best = best_evaluation(run / "best")
    assert best is not None and best["step"] == top["step"] and best["eval_return"] == top["eval_return"]
    assert best_evaluation(run) is None  # the final model carries no evaluation
    train(_tiny(steps=top["step"]), tmp_path / "short", progress=False)
    assert same_tensors(saved_weights(run / "best"), saved_weights(tmp_path / "short"))
    if top["step"] != curve[-1]["step"]:
        assert not same_tensors(saved_weights(run / "best"), saved_weights(run))
    assert load_specialist(run / "best").config == cfg  # a specialist directory of its own

    train(cfg, tmp_path / "resumed", progress=False, stop_after_steps=2 * EP)
    train(cfg, tmp_path / "resumed", resume=True, progress=False)
    assert best_evaluation(tmp_path / "resumed" / "best")["step"] == top["step"]
    assert same_tensors(saved_weights(tmp_path / "resumed" / "best"), saved_weights(run / "best"))

    train(_tiny(keep_best=False), tmp_path / "nobest", progress=False)
    assert not (tmp_path / "nobest" / "best").exists()


def test_eval_env_options_apply_to_the_evaluation_env_only(tmp_path):
    """eval_env overrides env options in the evaluation env (here its episode length); training is unchanged."""
    train(_tiny(), tmp_path / "a", progress=False)
    train(_tiny(eval_env={"max_episode_steps": 7}, eval_episodes=2), tmp_path / "b", progress=False)
    curve_a, curve_b = (json.loads((tmp_path / r / "curve.json").read_text()) for r in "ab")
    assert [r["eval_length"] for r in curve_a] == [EP, EP]
    assert [r["eval_length"] for r in curve_b] == [7, 7]
    assert [r["train_return"] for r in curve_a] == [r["train_return"] for r in curve_b]
    # evaluation does not touch the learner
    assert same_tensors(saved_weights(tmp_path / "a"), saved_weights(tmp_path / "b"))


def test_evaluate_start_is_the_runs_own_first_evaluation(tmp_path):
    """evaluate_start (what a study plots at step 0) scores the untrained learner as the run's curve does: with no
    update before the first evaluation, that evaluation is exactly evaluate_start's, for either protocol."""
    import dataclasses

    droq = dataclasses.replace(_tiny().droq, warmup_steps=EP + 1)
    for cfg in (_tiny(droq=droq), _tiny(droq=droq, eval_episodes=2, eval_env={"max_episode_steps": 7})):
        run = tmp_path / f"run{cfg.eval_episodes}"
        train(cfg, run, progress=False)
        first = json.loads((run / "curve.json").read_text())[0]
        assert first["step"] == EP
        assert evaluate_start(cfg) == {k: v for k, v in first.items() if k.startswith("eval_")}


def test_save_load_round_trip_and_outputs(tmp_path):
    cfg = _tiny()
    train(cfg, tmp_path / "run", progress=False)
    run = tmp_path / "run"
    for name in ("config.json", "model.safetensors", "curve.json", "curve.csv", "metrics.json"):
        assert (run / name).is_file(), name
    assert config_from_dict(json.loads((run / "config.json").read_text())) == cfg
    curve = json.loads((run / "curve.json").read_text())
    assert [r["step"] for r in curve] == [EP, 2 * EP]
    assert (run / "curve.csv").read_text().splitlines()[0].startswith("step,train_return,eval_return")
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["step"] == 2 * EP and metrics["eval_return"] == curve[-1]["eval_return"]
    w = saved_weights(run)
    assert any(k.startswith("actor.") for k in w) and any(k.startswith("critic.qs.1.") for k in w)

    sp = load_specialist(run)
    env = gym.make("Pendulum-v1")
    obs, _ = env.reset(seed=0)
    a = sp.act(obs)
    assert a.shape == (1,) and -2.0 <= a[0] <= 2.0  # rescaled to Pendulum's [-2, 2]
    batch = np.stack([obs, obs * 0.5])
    assert sp.act(batch).shape == (2, 1)
    assert np.array_equal(sp.act(obs), sp.act(obs))
    s1 = sp.act(obs, deterministic=False, rng=np.random.default_rng(5))
    s2 = sp.act(obs, deterministic=False, rng=np.random.default_rng(5))
    assert np.array_equal(s1, s2)
    with pytest.raises(ValueError, match="expects 3"):
        sp.act(np.zeros(5, np.float32))
    with pytest.raises(FileNotFoundError, match="missing"):
        load_specialist(tmp_path)


def test_recipes_map_onto_the_config(tmp_path):
    rp1m = load_recipe(REPO / "recipes" / "specialist_droq.yaml")
    default = SpecialistConfig()
    assert rp1m.droq == default.droq  # the dataclass defaults are RP1M's recipe
    assert (rp1m.steps, rp1m.droq.discount, rp1m.droq.update_interval) == (8_000_000, 0.88, 2)
    assert rp1m.env["stretch"] == 1.25 and rp1m.env["max_episode_steps"] == 550
    from pianoverse.env.options import EnvOptions

    EnvOptions.from_dict(rp1m.env)  # every env key is a real env option
    for name in ("specialist_droq_cpu_small.yaml", "specialist_learning_curve.yaml"):
        cfg = load_recipe(REPO / "recipes" / name, steps=123)
        assert cfg.steps == 123 and cfg.droq.discount == 0.88
        EnvOptions.from_dict(cfg.env)

    bad = tmp_path / "bad.yaml"
    bad.write_text("steps: 10\ndroq:\n  discont: 0.9\n")
    with pytest.raises(ConfigError, match=r"bad.yaml.*discont"):
        load_recipe(bad)
    bad.write_text("stepz: 10\n")
    with pytest.raises(ConfigError, match=r"bad.yaml.*stepz"):
        load_recipe(bad)
    bad.write_text("steps: [1\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_recipe(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_recipe(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="bootstrap_terminal"):
        config_from_dict({"env": {"wrong_press_termination": True}})
    # a misspelt env option fails when the config is read, naming its block (eval_env is only used at evaluations)
    with pytest.raises(
        ConfigError,
        match=r"specialist_residual_droq_cpu.yaml.*eval_env: unknown env option.*randomise_hand_positions",
    ):
        load_recipe(REPO / "recipes" / "specialist_residual_droq_cpu.yaml",
                    ["--eval_env.randomise_hand_positions=true"])  # fmt: skip
    with pytest.raises(ConfigError, match=r"the default config.*env: unknown env option"):
        load_recipe(None, ["--env.strech=1.0"])


def _cli() -> typer.Typer:
    app = typer.Typer()
    register(app)

    @app.callback()
    def _root() -> None:
        """test root"""

    return app


def test_cli_train_resume_and_eval(tmp_path):
    recipe = tmp_path / "tiny.yaml"
    cfg = _tiny().to_dict()
    import yaml

    recipe.write_text(yaml.safe_dump(cfg))
    runner = CliRunner()
    out = tmp_path / "run"
    train = ["specialist", "train", "--recipe", str(recipe), "--out", str(out)]
    r = runner.invoke(
        _cli(), [*train, "--steps", str(EP), "--droq.batch_size=4", "--env.max_episode_steps=25"]
    )
    assert r.exit_code == 0, r.output
    saved = json.loads((out / "config.json").read_text())
    assert (saved["steps"], saved["droq"]["batch_size"], saved["env"]) == (EP, 4, {"max_episode_steps": 25})
    r = runner.invoke(_cli(), [*train, "--steps", str(2 * EP), "--resume", "--droq.batch_size=8"])
    # a run resumes only with the config it started with
    assert r.exit_code == 2 and "'droq' differs" in r.output
    r = runner.invoke(_cli(), [*train, "--steps", str(2 * EP), "--resume", "--droq.batch_size=4",
                               "--env.max_episode_steps=25"])  # fmt: skip
    assert r.exit_code == 0, r.output
    for flag, msg in (("--droq.batch_sise=4", "unknown field"), ("--droq.batch_size=four", "expected an integer"),
                      ("--steps.x=1", "not a mapping"), ("droq.batch_size", "must look like --key=value")):  # fmt: skip
        r = runner.invoke(_cli(), [*train, flag])
        assert r.exit_code == 2 and msg in r.output, (flag, r.output)
        assert "Traceback" not in r.output
    assert json.loads((out / "metrics.json").read_text())["step"] == 2 * EP
    r = runner.invoke(_cli(), ["specialist", "eval", str(out), "--episodes", "2"])
    assert r.exit_code == 0, r.output
    assert "eval_return" in r.output
    r = runner.invoke(_cli(), ["specialist", "eval", str(out), "--prior"])
    assert r.exit_code == 2 and "is a plain specialist" in r.output and "Traceback" not in r.output
    r = runner.invoke(
        _cli(), ["specialist", "train", "--recipe", str(tmp_path / "nope.yaml"), "--out", str(out)]
    )
    assert r.exit_code == 2 and "recipe file not found" in r.output
    r = runner.invoke(_cli(), ["specialist", "eval", str(tmp_path)])
    assert r.exit_code == 2 and "not a specialist directory" in r.output


def test_piano_env_specialist_reports_key_f1(tmp_path):
    """A few steps on the real piano env: Dict obs flattened to 1144-d, eval F1 from pianoverse.metrics."""
    droq = DroQConfig(hidden_dims=(16, 16), batch_size=8, warmup_steps=10, replay_size=100)
    cfg = SpecialistConfig(song="robopianist/CMajorScaleTwoHands", steps=24, eval_interval=24, droq=droq,
                           env={"max_episode_steps": 12})  # fmt: skip
    res = train(cfg, tmp_path / "piano", progress=False)
    assert res.step == 24
    assert 0.0 <= res.metrics["f1"] <= 1.0 and "precision" in res.metrics and "recall" in res.metrics
    # every evaluation also sums RP1M's reward terms; weighted by Eq. 3 they add up to the evaluation's return
    from pianoverse.env.options import COLLISION_WEIGHT, ENERGY_WEIGHT

    weights = {
        "ot": 1.0,
        "press": 1.0,
        "sustain": 1.0,
        "collision": COLLISION_WEIGHT,
        "energy": ENERGY_WEIGHT,
    }
    terms = {k: v for k, v in res.metrics.items() if k.startswith("eval_r_")}
    assert sorted(terms) == sorted(f"eval_r_{k}" for k in weights)
    weighted = sum(w * res.metrics[f"eval_r_{k}"] for k, w in weights.items())
    assert weighted == pytest.approx(res.metrics["eval_return"], rel=1e-5)
    assert res.metrics["eval_r_sustain"] > 0  # not all zero: a term the env really reported
    sp = load_specialist(tmp_path / "piano")
    assert (sp.obs_dim, sp.action_dim) == (1144, 39)
    from pianoverse.env import layout

    obs = {"agent_pos": np.zeros(layout.AGENT_POS.size, np.float32),
           "environment_state": np.zeros(layout.ENVIRONMENT_STATE.size, np.float32)}  # fmt: skip
    a = sp.act(obs)
    assert a.shape == (39,) and np.all(np.abs(a) <= 1.0)


def test_train_song_task_is_the_picklable_per_song_job(tmp_path):
    import pickle

    from pianoverse.rl.specialist import train_song_task

    task = {"song": "", "out": str(tmp_path / "s"), "config": _tiny(steps=EP).to_dict()}
    task = pickle.loads(pickle.dumps(task))
    m = train_song_task(task)
    assert m["step"] == EP and (tmp_path / "s" / "metrics.json").is_file()
    before = saved_weights(tmp_path / "s")
    assert train_song_task(task)["step"] == EP  # a retry of a finished song does not retrain it
    assert same_tensors(before, saved_weights(tmp_path / "s"))


def test_cli_train_many_rejects_a_bad_backend_and_bad_field_flags(tmp_path):
    args = [
        "specialist",
        "train-many",
        "--songs",
        "robopianist/CMajorScaleTwoHands,robopianist/TwinkleTwinkleRousseau",
    ]
    r = CliRunner().invoke(_cli(), [*args, "--out", str(tmp_path), "--backend", "slurm"])
    assert r.exit_code == 2 and "unknown backend 'slurm'" in r.output
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert set(manifest["songs"]) == {"robopianist/CMajorScaleTwoHands", "robopianist/TwinkleTwinkleRousseau"}
    r = CliRunner().invoke(_cli(), [*args, "--out", str(tmp_path / "flags"), "--residual.scael=0.03"])
    assert r.exit_code == 2 and "residual: unknown field(s) ['scael']" in r.output
    assert not (tmp_path / "flags").exists()  # refused before any song starts


def test_hub_push_pull_round_trip(tmp_path):
    from fixtures.hub import local_hub, use_endpoint

    train(_tiny(steps=EP), tmp_path / "run", progress=False)
    runner = CliRunner()
    with local_hub(tmp_path / "hub") as endpoint, use_endpoint(endpoint):
        r = runner.invoke(
            _cli(), ["specialist", "push", str(tmp_path / "run"), "--repo-id", "pianoverse-test/spec"]
        )
        assert r.exit_code == 0, r.output
        r = runner.invoke(
            _cli(), ["specialist", "pull", "pianoverse-test/spec", "--out", str(tmp_path / "pulled")]
        )
        assert r.exit_code == 0, r.output
    assert not (tmp_path / "pulled" / "checkpoints").exists()  # resume state stays local by default
    assert same_tensors(saved_weights(tmp_path / "run"), saved_weights(tmp_path / "pulled"))
    assert load_specialist(tmp_path / "pulled").config == load_specialist(tmp_path / "run").config


def test_a_run_stopped_by_wall_time_is_not_finished(tmp_path):
    """``max_wall_time_s`` stops a run with metrics.json status "stopped": train-many resumes it (unless the caller
    accepts stopped runs), and only a run that did all its steps is finished."""
    import dataclasses

    from pianoverse.rl.specialist import is_finished, run_status, song_dirname, train_many

    cfg = _tiny(steps=2 * EP)
    for name in ("resume", "accept"):
        res = train(
            dataclasses.replace(cfg, max_wall_time_s=1e-6), tmp_path / name / song_dirname(""), progress=False
        )
        assert (
            res.step == EP
            and res.metrics["status"] == "stopped"
            and res.metrics["stop_reason"] == "max_wall_time_s"
        )
        assert run_status(tmp_path / name / song_dirname("")) == "stopped"
        assert not is_finished(tmp_path / name / song_dirname(""))
    manifest = train_many([""], cfg, tmp_path / "resume", progress=False)
    entry = manifest["songs"][""]
    assert entry["status"] == "done" and entry["metrics"]["status"] == "finished"
    assert entry["metrics"]["step"] == 2 * EP and is_finished(tmp_path / "resume" / song_dirname(""))
    kept = train_many([""], cfg, tmp_path / "accept", progress=False, accept_stopped=True)
    assert kept["songs"][""]["status"] == "stopped" and kept["songs"][""]["metrics"]["step"] == EP
