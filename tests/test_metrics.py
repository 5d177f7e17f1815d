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


# --------------------------------------------------------------------------- onsets in continuous time


def ramp_presses(presses: list[tuple[int, float]], n_keys: int, t_end: float, dt: float, level: float = 1.0):
    """(S, K) key-joint trajectory sampled every ``dt``: each (key, t) press ramps the joint linearly from 0
    to 2 * level over [t - 5 ms, t + 5 ms], so it crosses ``level`` exactly at t, and holds it for 100 ms."""
    times = np.arange(round(t_end / dt) + 1) * dt
    q = np.zeros((len(times), n_keys))
    for key, t in presses:
        ramp = np.clip((times - (t - 0.005)) / 0.01, 0.0, 1.0) * 2 * level
        q[:, key] = np.maximum(q[:, key], np.where(times < t + 0.1, ramp, 0.0))
    return q


def test_key_down_events_interpolate_the_crossing() -> None:
    dt = 0.002  # robopianist's physics substep
    q = ramp_presses([(3, 0.1234), (7, 0.0501), (7, 0.3007)], n_keys=10, t_end=0.5, dt=dt)
    q[:, 5] = 2.0  # already down at the start of the trajectory
    ev = metrics.key_down_events(q, level=1.0, dt=dt)
    got = sorted((int(k), round(t, 6)) for t, k in ev)
    assert got == [(3, 0.1234), (5, 0.0), (7, 0.0501), (7, 0.3007)]  # sub-substep exact on linear ramps
    # A key down before the trajectory starts is no new press.
    ev = metrics.key_down_events(q, level=1.0, dt=dt, t0=1.0, start_down=q[0] >= 1.0)
    assert sorted(int(k) for _, k in ev) == [3, 7, 7] and ev[:, 0].min() > 1.0


def test_score_onsets_come_from_the_notes_not_the_goal_roll() -> None:
    """A re-struck key: robopianist's goal roll releases it for one frame, so its rising edge is 50 ms late."""
    from pianoverse.music.notes import Note, goal_roll

    dt = 0.05
    notes = [Note(61, 1.0, 1.5), Note(61, 1.5, 2.0), Note(64, 0.5, 2.0)]
    goal = goal_roll(notes)[:, :88].astype(bool)
    edges = metrics.rising_edges(goal)
    assert sorted(zip(edges[1].tolist(), (edges[0] * dt).round(3).tolist(), strict=True)) == [
        (40, 1.0), (40, 1.55), (43, 0.5)]  # fmt: skip  # the roll: second onset one step late
    score = np.array([[n.onset_s, n.pitch - 21] for n in notes])
    downs = score.copy()  # a player pressing every key exactly on its note
    act = goal.copy()
    m = metrics.onset_metrics(goal, act, dt, score_onsets=score, key_downs=downs)
    assert m["n_score_notes"] == 3 and m["onset_recall"] == 1.0 and m["onset_median_abs_error_ms"] == 0.0
    # Notes after the last recorded step are not in this episode's score.
    short = metrics.onset_metrics(goal[:25], act[:25], dt, score_onsets=score, key_downs=downs[:1])
    assert short["n_score_notes"] == 2  # onsets 0.5 and 1.0 s fall in steps 0..24; 1.5 s does not


def test_onset_error_is_not_quantised_to_the_control_grid() -> None:
    """Presses jittered by up to ±30 ms: the measured median |error| is the true one, not a multiple of 25 ms."""
    rng = np.random.default_rng(0)
    dt, sub = 0.05, 0.002
    onsets = np.sort(rng.uniform(0.5, 9.5, 60))
    keys = rng.integers(0, 88, 60)
    jitter = rng.uniform(-0.03, 0.03, 60)
    score = np.stack([onsets, keys], 1)
    q = ramp_presses(list(zip(keys.tolist(), (onsets + jitter).tolist(), strict=True)), 88, 10.0, sub)
    downs = metrics.key_down_events(q, level=1.0, dt=sub)
    steps = round(10.0 / dt)
    act = q[:: round(dt / sub)][1 : steps + 1] >= 1.0  # the state at the end of each control step
    goal = np.zeros_like(act)
    m = metrics.onset_metrics(goal, act, dt, score_onsets=score, key_downs=downs)
    true_median = np.median(np.abs(jitter)) * 1000
    assert m["onset_recall"] == 1.0
    assert m["onset_median_abs_error_ms"] == pytest.approx(true_median, abs=0.5)
    assert true_median % 25 > 1  # the case really sits off the 25 ms grid the step rolls are limited to


def test_env_key_downs_match_the_step_activation() -> None:
    """The env's substep key-down events: inside their control step, and one for every new key activation."""
    from pianoverse.env.gym_env import PianoEnv

    env = PianoEnv(task="robopianist/CMajorChordProgressionTwoHands", render_mode=None)
    try:
        env.reset(seed=0)
        rng = np.random.default_rng(2)
        dt, prev, n_edges = env.options.control_timestep, np.zeros(88, bool), 0
        for t in range(40):
            _, _, term, trunc, info = env.step(rng.uniform(-1, 1, 39).astype(np.float32))
            downs, act = info["key_downs"], info["key_activation"]
            assert np.all((downs[:, 0] > t * dt - 1e-9) & (downs[:, 0] <= (t + 1) * dt + 1e-9))
            new = np.flatnonzero(act & ~prev)
            assert set(new.tolist()) <= set(downs[:, 1].astype(int).tolist()), t
            n_edges, prev = n_edges + len(new), act
            if term or trunc:
                break
        assert n_edges > 0  # random actions do press keys
        onsets = env.piano_task.score_onsets()
        assert len(onsets) == 16 and onsets[0, 0] == 0.0  # the piece's 16 notes, trimmed to start at 0
    finally:
        env.close()
