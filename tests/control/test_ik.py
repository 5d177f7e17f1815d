"""The IK specialist: constructed states are played (a fingertip reaches and presses the commanded key),
determinism, the policy names ``ik`` in ``eval`` / ``env rollout``, and the ``specialists: {ik: ...}`` card."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import pianoverse.env  # noqa: F401  (registers pianoverse/Piano-v0)
from pianoverse.control import IKConfig, IKController, ik
from pianoverse.env import layout

SONG = "robopianist/CMajorScaleTwoHands"
GOAL = layout.ENVIRONMENT_STATE["goal"].slice
PIANO = layout.ENVIRONMENT_STATE["piano_state"].slice
TIPS = layout.AGENT_POS["fingertip_positions"].slice


@pytest.fixture(scope="module")
def env():
    e = gym.make("pianoverse/Piano-v0", task=SONG).unwrapped
    yield e
    e.close()


@pytest.fixture(scope="module")
def ctrl(env) -> IKController:
    return IKController.from_env(env)


def _hold(obs: dict[str, np.ndarray], key: int) -> dict[str, np.ndarray]:
    """The observation with a goal that holds ``key`` down for the whole look-ahead (a constructed state)."""
    out = {k: np.array(v, copy=True) for k, v in obs.items()}
    goal = np.zeros((layout.GOAL_ROWS, layout.GOAL_ROW_SIZE), dtype=np.float32)
    goal[:, key] = 1.0
    out["environment_state"][GOAL] = goal.reshape(-1)
    return out


@pytest.mark.parametrize("key", [44, 45, 32, 30])  # white and black keys, right and left hand
def test_a_held_key_is_reached_and_pressed_in_a_short_settle(env, ctrl: IKController, key: int) -> None:
    obs, _ = env.reset(seed=0)
    ctrl.reset(0)
    pressed = []
    for _ in range(20):  # 1 s of simulated time
        obs, *_ = env.step(ctrl.act(_hold(obs, key)))
        pressed.append(float(obs["environment_state"][PIANO][key]))
    plan = ctrl.finger_plan()  # one finger plays the key and is sent down on it; the others have no note
    (finger,) = [f for f, (k, _) in enumerate(plan) if k is not None]
    assert plan[finger] == (key, True)
    tip = obs["agent_pos"][TIPS].reshape(-1, 3)[finger]
    key_y = ctrl.keys.centre[key, 1]
    half_width = ctrl.keys.half_size[key, 1]
    assert abs(tip[1] - key_y) < half_width, (
        f"finger {finger} is {1e3 * (tip[1] - key_y):.1f} mm off key {key}"
    )
    solved = ctrl.solved_fingertips()  # the IK's own pose is over the key too, where the measured tip is
    assert solved.shape == (layout.N_FINGERTIPS, 3) and abs(solved[finger, 1] - key_y) < half_width
    assert np.linalg.norm(solved[finger] - tip) < 0.02
    assert max(pressed[-5:]) > 0.9, f"key {key} not pressed to full travel: {np.round(pressed, 2)}"
    others = np.delete(obs["environment_state"][PIANO], key)
    assert others.max() < 0.5, f"other keys down: {np.flatnonzero(others > 0.5)}"


def test_fingertip_model_matches_the_env(env, ctrl: IKController) -> None:
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, *_ = env.step(rng.uniform(-1, 1, 39).astype(np.float32))
    tips = obs["agent_pos"][TIPS].reshape(2, 5, 3)
    for h, block in enumerate(("rh_joints", "lh_joints")):
        hand = ctrl.hands[h]
        q = hand.hand.joints_from_obs(obs["agent_pos"][layout.AGENT_POS[block].slice])
        np.testing.assert_allclose(hand.fingertips(q), tips[h], atol=1e-4)


def test_actuator_ranges_match_the_env_action_spec(env, ctrl: IKController) -> None:
    spec = env.dm_env.action_spec()
    low = np.concatenate([h.hand.ctrl_low for h in ctrl.hands])
    high = np.concatenate([h.hand.ctrl_high for h in ctrl.hands])
    np.testing.assert_allclose(low, spec.minimum[:-1])
    np.testing.assert_allclose(high, spec.maximum[:-1])


def _actions(env, ctrl: IKController, steps: int) -> np.ndarray:
    obs, _ = env.reset(seed=0)
    ctrl.reset(0)
    out = []
    for _ in range(steps):
        a = ctrl.act(obs)
        assert a.shape == (layout.ACTION_DIM,) and a.dtype == np.float32
        assert np.all(np.abs(a) <= 1.0)
        out.append(a)
        obs, *_ = env.step(a)
    return np.array(out)


def test_deterministic_across_instances_and_resets(env, ctrl: IKController) -> None:
    first = _actions(env, ctrl, 25)
    again = _actions(env, ctrl, 25)
    other = _actions(env, IKController(None), 25)  # built from the options alone, no env
    np.testing.assert_array_equal(first, again)
    np.testing.assert_allclose(first, other, atol=1e-5)


def test_an_unrelated_observation_starts_a_new_plan(env, ctrl: IKController) -> None:
    obs, _ = env.reset(seed=0)
    ctrl.reset(0)
    for _ in range(5):
        obs, *_ = env.step(ctrl.act(obs))
    assert ctrl._t == 4
    ctrl.act(_hold(obs, 60))  # not the next step of this episode: the labeller's case
    assert ctrl._t == 0


def test_a_free_finger_on_a_key_the_goal_holds_up_is_lifted(ctrl: IKController) -> None:
    """``lift_wrong``: a fingertip resting on a key that should be up anchors its hand; the controller lifts that finger
    (idle height, full z weight), and only a free finger within ``lift_radius`` across of the key."""
    key = 44
    tips = np.tile(ctrl.press_points[key], (layout.N_FINGERTIPS, 1))
    tips[:, 1] += np.linspace(0.05, 0.5, layout.N_FINGERTIPS)  # every fingertip far across from the key ...
    tips[2, 1] = ctrl.press_points[key, 1] + 0.6 * ik.LIFT_RADIUS  # ... but finger 2, over it
    tips[3, 1] = ctrl.press_points[key, 1] - 1.5 * ik.LIFT_RADIUS  # finger 3 beside it, outside the radius
    targets = np.zeros((layout.N_FINGERTIPS, 3))
    costs = np.full((layout.N_FINGERTIPS, 3), 0.1)
    ctrl.reset(0)
    ctrl._lift_wrong(np.array([key]), tips, targets, costs)
    idle_z = float(np.max(ctrl.keys.top)) + ik.IDLE_HEIGHT
    assert targets[2, 2] == pytest.approx(idle_z) and costs[2, 2] == ik.TIP_COST
    untouched = [f for f in range(layout.N_FINGERTIPS) if f != 2]
    assert np.all(targets[untouched] == 0.0) and np.all(costs[untouched] == 0.1)
    ctrl._pressing[2] = (key, 0)  # a finger sent down on its own note is never lifted
    targets[:], costs[:] = 0.0, 0.1
    ctrl._lift_wrong(np.array([key]), tips, targets, costs)
    assert np.all(targets == 0.0)
    ctrl.reset(0)


def test_config_rejects_unknown_options() -> None:
    with pytest.raises(ValueError, match="unknown IK option"):
        IKConfig.from_dict({"press_leed": 2})


def test_options_from_json_names_what_is_wrong() -> None:
    from pianoverse.control.ik import options_from_json

    assert IKConfig.from_dict(options_from_json('{"lift_wrong": true}')).lift_wrong
    for text, match in (("[1]", "JSON object"), ("{lift_wrong: 1}", "are not JSON"),
                        ('{"press_leed": 2}', "unknown IK option")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            options_from_json(text)


def test_eval_policy_ik_on_a_short_song(tmp_path: Path) -> None:
    from pianoverse.cli import app

    out = tmp_path / "eval"
    args = ["eval", "--policy", "ik", "--songs", "robopianist/CMajorScaleOneHand", "--out", str(out)]
    res = CliRunner().invoke(app, args + ["--max-steps", "30", "--no-report"])
    assert res.exit_code == 0, res.output
    info = json.loads((out / "eval_info.json").read_text())
    (task,) = info["per_task"]
    assert task["metrics"]["n_steps"] == [30]
    assert 0.0 <= task["metrics"]["f1_mean"] <= 1.0
    assert "ik_options" not in info["pianoverse"]


def test_eval_ik_options(tmp_path: Path) -> None:
    """``--ik-options`` runs the IK with those fields (recorded in eval_info); on another policy, or not a JSON
    object of IKConfig fields, it is a clear error."""
    from pianoverse.cli import app

    out = tmp_path / "eval"
    args = [
        "eval",
        "--songs",
        "robopianist/CMajorScaleOneHand",
        "--out",
        str(out),
        "--max-steps",
        "5",
        "--no-report",
    ]
    res = CliRunner().invoke(app, [*args, "--policy", "ik", "--ik-options", '{"press_lead": 2}'])
    assert res.exit_code == 0, res.output
    assert json.loads((out / "eval_info.json").read_text())["pianoverse"]["ik_options"] == {"press_lead": 2}
    for policy, options, message in (
        ("zero", '{"press_lead": 2}', "apply to policy ik only"),
        ("ik", '{"press_leed": 2}', "unknown IK option"),
        ("ik", "[2]", "JSON object"),
    ):
        res = CliRunner().invoke(app, [*args, "--policy", policy, "--ik-options", options])
        assert res.exit_code != 0 and message in res.output, res.output


def test_keys_go_down_near_the_score_onsets() -> None:
    """The press lead puts key-downs within onset tolerance (±50 ms) of most score notes: with the old lead of 2
    steps this song's onset F1 was 0.11 (keys went down 50-100 ms early), with 1 it is 0.48."""
    from pianoverse.control.policy import IKPolicy
    from pianoverse.eval.rollout import episode_metrics, make_env, run_episode

    env = make_env("robopianist/CMajorScaleOneHand", {}, None)
    policy = IKPolicy()
    policy.bind_env(env.unwrapped)
    metrics = episode_metrics(run_episode(env, policy, seed=0))
    env.close()
    assert metrics["onset_f1"] >= 0.3, metrics
    assert metrics["f1"] >= 0.45, metrics


def test_env_rollout_policy_ik(tmp_path: Path) -> None:
    from pianoverse.cli import app

    out = tmp_path / "run"
    args = ["env", "rollout", "--song", SONG, "--policy", "ik", "--out", str(out), "--steps", "5"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert json.loads((out / "metrics.json").read_text())["policy"] == "ik"


def test_card_ik_expert(tmp_path: Path) -> None:
    from pianoverse.data.experts import ik_expert
    from pianoverse.data.spec import SpecError, load_spec

    base = {
        "name": "t",
        "version": "1.0.0",
        "repo_id": "org/t",
        "songs": {"ids": [SONG]},
        "rollouts": {"per_song": 1},
    }
    path = tmp_path / "build.yaml"
    path.write_text(yaml.safe_dump({**base, "specialists": {"ik": {"press_lead": 2}}}))
    spec = load_spec(path)
    expert = ik_expert(spec)
    assert expert.specialist_id.startswith("ik:")
    env = gym.make("pianoverse/Piano-v0", task=SONG)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(expert.act(obs, np.random.default_rng(0)), expert.label(obs))
    env.close()
    path.write_text(yaml.safe_dump({**base, "specialists": {"ik": {"nope": 1}}}))
    with pytest.raises(SpecError, match="specialists.ik"):
        load_spec(path)
    path.write_text(yaml.safe_dump({**base, "specialists": {"ik": {}, "dir": "x"}}))
    with pytest.raises(SpecError, match="exactly one"):
        load_spec(path)


def test_ik_options_are_few_and_experiments_are_listed() -> None:
    """IKConfig holds what a user or recipe sets; every experimental option is one of its fields, off by default."""
    from dataclasses import fields

    names = {f.name for f in fields(IKConfig)}
    assert names == {"press_lead", "lift_wrong"}
    assert set(ik.EXPERIMENTAL) <= names and not any(getattr(IKConfig(), k) for k in ik.EXPERIMENTAL)
