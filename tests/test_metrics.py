"""Metrics: numpy per-step P/R/F1 equals sklearn and robopianist's evaluation wrapper; onset metrics by hand."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import precision_recall_fscore_support

from pianoverse import metrics


def test_per_step_prf_equals_sklearn() -> None:
    rng = np.random.default_rng(0)
    y_true = rng.random((300, 88)) < 0.03
    y_pred = rng.random((300, 88)) < 0.03
    y_true[:40] = False  # silent steps, with and without presses
    y_pred[:20] = False
    y_pred[100:110] = y_true[100:110]  # some perfect steps
    p, r, f = metrics.per_step_prf(y_true, y_pred)
    for t in range(len(y_true)):
        sp, sr, sf, _ = precision_recall_fscore_support(
            y_true[t].astype(float), y_pred[t].astype(float), average="binary", zero_division=1
        )
        assert (p[t], r[t], f[t]) == pytest.approx((sp, sr, sf), abs=1e-12), t
    assert f[:20].tolist() == [1.0] * 20  # silent and nothing pressed scores 1 (zero_division=1)


def test_matches_robopianist_evaluation_wrapper() -> None:
    """Same rollout, scored by robopianist's MidiEvaluationWrapper and by our recorder fed from env info."""
    from robopianist.wrappers.evaluation import MidiEvaluationWrapper

    from pianoverse.env.gym_env import PianoEnv

    env = PianoEnv(task="robopianist/CMajorChordProgressionTwoHands", render_mode=None)
    env._dm_env = MidiEvaluationWrapper(env._dm_env)  # steps now go through robopianist's evaluator
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    recorder = metrics.RolloutRecorder(dt=env.options.control_timestep)
    presses = 0
    while True:
        action = rng.uniform(-1, 1, size=39).astype(np.float32)
        action[-1] = rng.choice([-1.0, 1.0])  # sustain on and off
        _, _, term, trunc, info = env.step(action)
        recorder.add_info(info)
        presses += int(info["key_activation"].sum())
        if term or trunc:
            break
    assert term and presses > 0  # the song ended (the wrapper only scores full episodes) and keys went down
    theirs = env._dm_env.get_musical_metrics()
    ours = recorder.compute()
    for key in ("precision", "recall", "f1", "sustain_precision", "sustain_recall", "sustain_f1"):
        assert ours[key] == pytest.approx(theirs[key], abs=1e-12), key
        assert info["episode_metrics"][key] == pytest.approx(theirs[key], abs=1e-12), key
    assert 0.0 < ours["precision"] < 1.0  # a real mix of right and wrong presses, not a trivial score


def test_onset_metrics_constructed() -> None:
    dt = 0.05
    goal = np.zeros((12, 88), dtype=bool)
    act = np.zeros((12, 88), dtype=bool)
    goal[2:5, 40] = True  # note A: key 40 at step 2
    goal[6:8, 40] = True  # note B: key 40 again at step 6
    goal[3:9, 50] = True  # note C: key 50 at step 3
    act[3:5, 40] = True  # A played 1 step (50 ms) late: hit (window is inclusive)
    act[9:11, 40] = True  # B played 3 steps late: miss, and a wrong press
    act[3:6, 50] = True  # C on time: hit, 0 ms
    act[1, 60] = True  # a key that is not in the score
    m = metrics.onset_metrics(goal, act, dt)
    assert m["n_score_notes"] == 3 and m["n_played_notes"] == 4
    assert m["onset_precision"] == pytest.approx(2 / 4)
    assert m["onset_recall"] == pytest.approx(2 / 3)
    assert m["onset_f1"] == pytest.approx(2 * 2 / (3 + 4))
    assert m["onset_median_abs_error_ms"] == pytest.approx(25.0)


def test_onset_matching_is_one_to_one() -> None:
    pairs = metrics.match_onsets(
        (np.array([1.0]), np.array([5])), (np.array([0.97, 1.02]), np.array([5, 5])), tolerance=0.05
    )
    assert pairs.shape == (1, 2)  # two presses near one note: one hit, one extra press
    none = metrics.match_onsets((np.array([1.0]), np.array([5])), (np.array([1.0]), np.array([6])), 0.05)
    assert none.shape == (0, 2)  # right time, wrong key


def test_recorder_equals_episode_metrics_and_silence() -> None:
    rng = np.random.default_rng(3)
    goal = rng.random((50, 88)) < 0.05
    act = rng.random((50, 88)) < 0.05
    gs, as_ = rng.random(50) < 0.5, rng.random(50) < 0.5
    rec = metrics.RolloutRecorder(dt=0.05)
    for t in range(50):
        rec.add(goal[t], act[t], gs[t], as_[t])
    assert rec.compute() == pytest.approx(metrics.episode_metrics(goal, act, gs, as_, 0.05), nan_ok=True)
    silent = metrics.episode_metrics(np.zeros((5, 88)), np.zeros((5, 88)), np.zeros(5), np.zeros(5), 0.05)
    assert silent["f1"] == 1.0 and silent["onset_f1"] == 1.0
