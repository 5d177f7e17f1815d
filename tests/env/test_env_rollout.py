"""pianoverse.env.rollout: the one episode loop calls its recorders in order and plays what a plain loop plays."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from pianoverse.env.rollout import EpisodeStats, Recorder, Rollout, Transition, rollout


class Counter(gym.Env):
    """A 4-step env whose state is the step count; reward = action, ``r_a`` / ``r_b`` terms in the info."""

    observation_space = gym.spaces.Box(0, 10, (1,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0], np.float32), {"seed": seed}

    def step(self, action):
        self.t += 1
        a = float(np.asarray(action).reshape(-1)[0])
        info = {"r_a": a, "r_b": 2 * a, "t": self.t}
        return np.array([self.t], np.float32), a, self.t == 4, False, info


class Log(Recorder):
    """Every hook call, with the env's state at the time (on_act must see the state before the step)."""

    def __init__(self, env: Counter) -> None:
        self.env, self.calls = env, []

    def on_reset(self, obs, info):
        self.calls.append(("reset", float(obs[0]), info["seed"]))

    def on_act(self, obs, action):
        self.calls.append(("act", float(obs[0]), self.env.t))

    def on_step(self, step: Transition):
        self.calls.append(("step", float(step.obs[0]), float(step.next_obs[0]), step.done))

    def on_end(self, run):
        self.calls.append(("end", run.steps))


def test_hooks_run_in_order_around_each_step():
    env = Counter()
    log = Log(env)
    run = rollout(env, lambda obs: np.array([0.5]), seed=7, recorders=[log])
    assert run.steps == 4 and run.terminated and not run.truncated and run.info["t"] == 4
    assert log.calls[0] == ("reset", 0.0, 7)
    assert log.calls[1:4] == [("act", 0.0, 0), ("step", 0.0, 1.0, False), ("act", 1.0, 1)]
    assert log.calls[-2:] == [("step", 3.0, 4.0, True), ("end", 4)]
    with pytest.raises(RuntimeError, match="reset"):
        run.step(np.array([0.0]))


def test_episode_stats_sum_the_return_and_the_reward_terms():
    env = Counter()
    actions = iter([0.1, 0.2, 0.3, 0.4])
    stats = EpisodeStats()
    rollout(env, lambda obs: np.array([next(actions)]), seed=0, recorders=[stats])
    assert stats.steps == 4
    assert stats.total_reward == 0.1 + 0.2 + 0.3 + 0.4
    assert stats.reward_terms == {"r_a": 0.1 + 0.2 + 0.3 + 0.4, "r_b": 0.2 + 0.4 + 0.6 + 0.8}
    assert stats.metrics == {}  # no piano episode metrics in this env's info
    rollout(env, lambda obs: np.array([1.0]), seed=0, recorders=[stats])  # a reset starts the sums afresh
    assert stats.total_reward == 4.0


def test_a_seeded_rollout_plays_what_a_hand_written_loop_plays():
    """Pendulum with a TimeLimit (truncation ends it), a policy reading the observation."""
    policy = lambda obs: np.clip(-obs[:1], -2.0, 2.0).astype(np.float32)  # noqa: E731
    env = gym.make("Pendulum-v1", max_episode_steps=20)
    obs, _ = env.reset(seed=3)
    rewards, done = [], False
    while not done:
        obs, r, term, trunc, _ = env.step(policy(obs))
        rewards.append(float(r))
        done = term or trunc
    stats = EpisodeStats()
    run = rollout(env, policy, 3, [stats])
    assert run.truncated and not run.terminated and run.steps == 20
    assert stats.total_reward == sum(rewards) and np.array_equal(run.obs, obs)


def test_a_stepped_rollout_is_the_loop_one_step_at_a_time():
    env = Counter()
    run = Rollout(env, [stats := EpisodeStats()])
    assert run.reset(1)[0] == 0.0 and not run.done
    while not run.done:
        step = run.step(np.array([1.0]))
    assert step.done and run.steps == stats.steps == 4 and stats.total_reward == 4.0
