"""Batched (lockstep) evaluation gives the same eval_info numbers as one episode at a time.

Songs of different lengths end at different steps inside one wave; seeds are per episode; the random policy
and a small untrained FMT (stochastic sampler noise) are both checked, plus the per-env looping adaptor.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from test_eval_policies import make_fmt_checkpoint

from pianoverse.eval.evaluate import evaluate
from pianoverse.eval.policy import LoopedBatch, RandomPolicy, as_batch_policy

SHORT = "robopianist/CMajorScaleTwoHands"
LONG = "robopianist/TwinkleTwinkleRousseau"
STEPS = 12
# per-episode numbers that must not depend on how the episodes were run
SAME = (
    "sum_rewards",
    "max_rewards",
    "successes",
    "n_steps",
    "seeds",
    "f1",
    "precision",
    "recall",
    "sustain_f1",
    "onset_f1",
)


def _per_task(info: dict) -> list[tuple]:
    return [(t["task_id"], {k: t["metrics"][k] for k in SAME}) for t in info["per_task"]]


def _run(policy: str, out, batch_envs: int, workers: int = 1, max_steps=STEPS, songs=None) -> dict:
    songs = songs or [("songs", SHORT), ("songs", LONG)]
    return evaluate(
        policy, songs, out, episodes=2, seed=3, max_steps=max_steps, workers=workers, batch_envs=batch_envs,
        report=False,
    )  # fmt: skip


def test_random_policy_batched_equals_unbatched(tmp_path):
    one = _run("random", tmp_path / "one", batch_envs=1)
    # 4 episodes in waves of 3: the second wave holds one episode; every episode keeps its seed
    many = _run("random", tmp_path / "many", batch_envs=3)
    assert _per_task(many) == _per_task(one)
    assert one["per_task"][0]["metrics"]["seeds"] == [3, 4]
    assert one["per_task"][0]["metrics"]["sum_rewards"][0] != one["per_task"][0]["metrics"]["sum_rewards"][1]
    assert json.dumps(many["overall"]["piano"]) == json.dumps(one["overall"]["piano"])  # NaN-safe equality
    assert (one["pianoverse"]["mode"], many["pianoverse"]["mode"]) == ("workers", "batched")
    assert many["pianoverse"]["batch_envs"] == 3
    for t in many["per_task"]:  # traces are written for every episode, as in the unbatched mode
        for rel in t["metrics"]["rollout_paths"]:
            assert np.load(tmp_path / "many" / rel)["played_keys"].shape[1] == 88
    on_disk = json.loads((tmp_path / "many" / "eval_info.json").read_text())
    assert on_disk["pianoverse"]["mode"] == "batched"


def test_episodes_ending_at_different_steps(tmp_path):
    """Whole songs (no step cap): the short scale ends long before Twinkle; both match their unbatched runs."""
    songs = [("songs", SHORT), ("songs", LONG)]
    one = evaluate("zero", songs, tmp_path / "one", max_steps=None, report=False)
    many = evaluate("zero", songs, tmp_path / "many", max_steps=None, batch_envs=2, report=False)
    steps = [t["metrics"]["n_steps"][0] for t in many["per_task"]]
    assert steps[0] < steps[1]
    assert _per_task(many) == _per_task(one)


def test_fmt_batched_equals_unbatched(tmp_path):
    ckpt = str(make_fmt_checkpoint(tmp_path / "fmt"))
    one = _run(ckpt, tmp_path / "one", batch_envs=1)
    many = _run(ckpt, tmp_path / "many", batch_envs=4)
    a, b = _per_task(one), _per_task(many)
    assert [t for t, _ in a] == [t for t, _ in b]
    for (_, ma), (_, mb) in zip(a, b, strict=True):
        assert ma["n_steps"] == mb["n_steps"] and ma["seeds"] == mb["seeds"]
        # the sampler noise is per episode; only float rounding of batched matmuls may differ
        np.testing.assert_allclose(ma["sum_rewards"], mb["sum_rewards"], rtol=1e-5)
        assert ma["f1"] == mb["f1"]
    # and the two episodes of a song differ (their noise differs), so the check above is not vacuous
    assert a[1][1]["sum_rewards"][0] != a[1][1]["sum_rewards"][1]


def test_a_batched_episode_records_the_serial_trace(tmp_path, monkeypatch):
    """A policy that presses notes (the IK's actions of one episode, replayed): the batched traces carry the
    substep key-down times and score onsets as the serial ones do, so every metric (onset F1 too) agrees."""
    from pianoverse.control import IKController
    from pianoverse.eval import lockstep
    from pianoverse.eval import rollout as serial
    from pianoverse.eval.policy import PolicySpec

    env = serial.make_env(SHORT, {}, 60)
    ik, (obs, _), actions, done = IKController.from_env(env.unwrapped), env.reset(seed=3), [], False
    while not done:
        actions.append(ik.act(obs))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        done = terminated or truncated
    env.close()

    class Replay:
        name = "replay"

        def reset(self, seed: int) -> None:
            self.t = 0

        def act(self, obs):
            self.t += 1
            return actions[self.t - 1]

        def reset_batch(self, seeds, tasks) -> None:
            self.t = 0

        def act_batch(self, obs):
            self.t += 1
            return np.stack([actions[self.t - 1]] * len(obs["agent_pos"]))

    for module in (serial, lockstep):
        monkeypatch.setattr(module, "_policy", lambda spec: Replay())
    job = serial.SongJob("songs", SHORT, PolicySpec("zero"), str(tmp_path / "one"), episodes=2, seed=3,
                         max_steps=60)  # fmt: skip
    one = serial.evaluate_song(job)
    (many,), failed = lockstep.evaluate_songs_lockstep(
        [dataclasses.replace(job, out_dir=str(tmp_path / "many"))], 2
    )
    assert not failed and one[0].metrics["onset_f1"] > 0
    assert json.dumps([r.metrics for r in many]) == json.dumps([r.metrics for r in one])
    for r in one:
        a, b = np.load(tmp_path / "one" / r.rollout_path), np.load(tmp_path / "many" / r.rollout_path)
        assert sorted(a.files) == sorted(b.files) and "key_downs" in a.files
        assert all(np.array_equal(a[k], b[k]) for k in a.files)


def test_batched_mode_on_two_workers(tmp_path):
    one = _run("random", tmp_path / "one", batch_envs=1)
    two = _run("random", tmp_path / "two", batch_envs=2, workers=2)
    assert _per_task(two) == _per_task(one)  # songs come back in the requested order
    assert two["pianoverse"]["mode"] == "batched" and two["pianoverse"]["workers"] == 2


def test_a_bad_song_fails_alone(tmp_path):
    info = _run(
        "zero", tmp_path / "ev", batch_envs=4, songs=[("songs", SHORT), ("songs", "seg-doesnotexist")]
    )
    assert [t["task_id"] for t in info["per_task"]] == [SHORT]
    assert [f["task_id"] for f in info["pianoverse"]["failed"]] == ["seg-doesnotexist"]


def test_per_env_adaptor_is_looped_over_copies():
    """An adaptor without act_batch (like an IK controller) is batched by one deep copy per env."""

    class PerEnv:
        name = "counter"

        def __init__(self) -> None:
            self.calls, self.seed = 0, -1

        def reset(self, seed: int) -> None:
            self.calls, self.seed = 0, seed

        def act(self, obs):
            self.calls += 1
            return np.full(39, self.seed + self.calls / 100, dtype=np.float32)

    batched = as_batch_policy(PerEnv(), 3)
    assert isinstance(batched, LoopedBatch)
    batched.reset_batch([5, 6, 7], ["a", "b", "c"])
    obs = {"agent_pos": np.zeros((3, 76)), "environment_state": np.zeros((3, 1068))}
    batched.act_batch(obs)
    act = batched.act_batch(obs)
    np.testing.assert_allclose(act[:, 0], [5.02, 6.02, 7.02], rtol=1e-6)  # separate state per env
    assert as_batch_policy(RandomPolicy(), 3).__class__ is RandomPolicy  # native act_batch: used as is
    with pytest.raises(ValueError, match="4 episodes for 3 copies"):
        batched.reset_batch([1, 2, 3, 4], ["a"] * 4)
