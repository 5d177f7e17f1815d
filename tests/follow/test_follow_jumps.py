"""A player who restarts a phrase or skips ahead: the synthetic passes, the follower finding the player again,
and the tempo model not measuring a slope across the jump."""

from __future__ import annotations

import numpy as np
import pytest

from pianoverse.follow import make_follower
from pianoverse.follow.evaluate import recovery_s
from pianoverse.follow.score import Score
from pianoverse.follow.synthetic import SyntheticConfig, piecewise, synthesize
from pianoverse.follow.tempo import TempoModel
from pianoverse.music.notes import RIGHT, Note


@pytest.fixture(scope="module")
def melody() -> Score:
    """Twenty seconds of a seeded random tune in quarters and eighths (no passage repeats another)."""
    rng = np.random.default_rng(7)
    notes, t = [], 0.0
    while t < 20.0:
        d = float(rng.choice([0.25, 0.5, 0.5]))
        notes.append(Note(int(rng.integers(60, 84)), t, t + d * 0.9))
        t += d
    return Score("tune", notes, [RIGHT] * len(notes))


def _recovery(perf, est) -> float:
    err = perf.errors(np.array([e.score_s for e in est]))
    notes = np.array(perf.kinds) == "note"
    return recovery_s(err[notes], np.array([e.perf_s for e in perf.events])[notes], perf.restart_s)


@pytest.mark.parametrize("jump", ["restart", "skip"])
def test_the_synthetic_player_breaks_off_and_goes_on_elsewhere(melody, jump):
    cfg = SyntheticConfig(jump=jump, p_missed=0.0, p_extra=0.0, p_wrong=0.0)
    perf = synthesize(melody, 0, cfg)
    first, second = perf.passes
    assert (second.score_from < first.score_to) == (jump == "restart")
    assert 2.0 - 0.5 <= abs(second.score_from - first.score_to) <= 5.0 + 0.5  # snapped to an onset
    t = np.array([e.perf_s for e in perf.events])
    gap = t[perf.pass_of == 1].min() - t[perf.pass_of == 0].max()
    assert gap >= cfg.pause_s - 0.1  # a pause before going on
    assert np.allclose(perf.errors(perf.truth_score_s), 0.0)  # the truth has no error, in either pass
    on, off, pitch = perf.targets(melody)  # every note of the restarted stretch belongs twice (once a pass)
    assert len(on) > len(melody.notes) if jump == "restart" else len(on) < len(melody.notes)


def test_without_a_jump_the_performance_is_unchanged(melody):
    a, b = synthesize(melody, 4), synthesize(melody, 4, SyntheticConfig(jump="none"))
    assert [e.perf_s for e in a.events] == [e.perf_s for e in b.events] and len(a.passes) == 1
    assert a.restart_s is None


@pytest.mark.parametrize("jump", ["restart", "skip"])
def test_the_follower_finds_the_player_again_within_two_seconds(melody, jump):
    rec_on, rec_off = [], []
    for seed in range(4):
        perf = synthesize(melody, seed, SyntheticConfig(jump=jump))
        rec_on.append(_recovery(perf, make_follower("hmm", melody).follow(perf.events)))
        rec_off.append(_recovery(perf, make_follower("hmm", melody, recover=False).follow(perf.events)))
    assert np.median(rec_on) <= 2.0 and np.median(rec_on) < np.median(rec_off)


def test_recover_changes_nothing_on_an_exact_performance(melody):
    perf = synthesize(melody, 2, SyntheticConfig(max_tempo_dev=0.1, p_missed=0, p_extra=0, p_wrong=0))
    on = make_follower("hmm", melody).follow(perf.events)
    off = make_follower("hmm", melody, recover=False).follow(perf.events)
    assert np.abs(perf.errors(np.array([e.score_s for e in on]))).max() <= 0.05
    assert [e.score_s for e in on] == [e.score_s for e in off]


def test_a_sudden_tempo_change_is_not_a_jump(melody):
    perf = piecewise(melody, [(0.0, 1.0), (8.0, 0.7)])
    follower = make_follower("hmm", melody)
    est = follower.follow(perf.events)
    assert follower.tempo.epoch == 0 and follower.tempo.tempo == pytest.approx(0.7, abs=0.05)
    assert np.abs(perf.errors(np.array([e.score_s for e in est]))).max() <= 0.05


def test_tempo_model_sees_a_jump_and_rebases_without_a_slope():
    tm = TempoModel("moving-average")
    for k in range(5):
        tm.add(1.0 + 0.5 * k, 0.5 * k)  # as written
    assert tm.continues(3.5, 2.5) and not tm.continues(4.5, 0.5) and not tm.continues(3.4, 6.0)
    tm.rebase(4.5, 0.5)
    assert tm.epoch == 1 and tm.last_anchor == (4.5, 0.5) and tm.slope == pytest.approx(1.0)
    assert tm.predict(1.5) == pytest.approx(5.5)


def test_recovery_counts_five_notes_in_a_row():
    t = np.arange(13, dtype=float)
    err = np.array([0, 0, 0.5, 0.5, 0, 0, 0, 0.3, 0, 0, 0, 0, 0], dtype=float)
    assert recovery_s(err, t, 2.0) == 8.0 - 2.0  # notes 4-6 are only three in a row
    assert recovery_s(np.ones(13), t, 0.0) == float("inf")
