"""The accompanist under a tempo change and a jump, its figures over every note of the part, and the score-timed
yardstick."""

from __future__ import annotations

import numpy as np
import pytest

from pianoverse.accompany.baseline import score_timed
from pianoverse.accompany.metrics import Targets, accompaniment_metrics
from pianoverse.accompany.run import run_accompany
from pianoverse.accompany.session import DT, EventSource
from pianoverse.follow.score import Score
from pianoverse.follow.synthetic import SyntheticConfig, piecewise, synthesize
from pianoverse.music.notes import LEFT, RIGHT, Note


def duo(bars: int = 8) -> Score:
    """A quarter-note melody over half-note fifths, 120 quarters a minute."""
    rh = [Note(72 + (0, 2, 4, 5, 7, 5, 4, 2)[i % 8], 0.5 * i, 0.5 * i + 0.45) for i in range(4 * bars)]
    lh = [
        Note(p, 1.0 * i, 1.0 * i + 0.9) for i in range(2 * bars) for p in (48 + 5 * (i % 2), 55 + 5 * (i % 2))
    ]
    return Score("duo", rh + lh, [RIGHT] * len(rh) + [LEFT] * len(lh))


def test_figures_count_unplayed_notes_as_misses():
    part = duo().part("lh")
    targets = Targets.mapped(part, lambda s: np.asarray(s) + 0.5)
    n = int((part.end_s + 1.5) / DT)
    silent = accompaniment_metrics(targets, np.zeros((n, 88), bool), (np.zeros(0), np.zeros(0, int)), DT)
    assert silent["within_100ms_pct"] == 0.0 and silent["n_unplayed"] == len(part.notes)
    half = np.arange(0, len(part.notes), 2)
    ons = (targets.onset_s[half] + 0.02, targets.keys[half])
    m = accompaniment_metrics(targets, targets.roll(n, DT), ons, DT)
    assert m["within_100ms_pct"] == pytest.approx(50.0) and m["matched_within_100ms_pct"] == 100.0


def test_accompanist_follows_a_tempo_change(tmp_path):
    score = duo()
    solo = score.part("rh")
    perf = piecewise(solo, [(0.0, 1.0), (6.0, 0.7)], lead_in_s=0.5)  # 30% slower from bar 4 on
    run = run_accompany(
        score, "rh", EventSource(perf.events), tmp_path, policy="oracle", perf_time=perf.perf_time
    )
    m = run.metrics
    assert m["within_100ms_pct"] >= 90.0 and m["key_press_f1"] > 0.85
    after = Targets.mapped(score.part("lh"), perf.perf_time).onset_s >= float(perf.perf_time(7.0))
    assert after.sum() >= 8  # the notes after the change sound where the slower player puts them
    ik = run_accompany(score, "rh", EventSource(perf.events), tmp_path, policy="ik", perf_time=perf.perf_time)
    # The IK's own playing varies from one start to the next by more than the schedule's error (see
    # experiments/follow/cases.py): here it only has to play the part.
    assert ik.metrics["key_press_f1"] > 0.4 and ik.metrics["n_matched"] >= len(score.part("lh").notes) // 3


def test_the_score_timed_yardstick_plays_the_part_at_its_own_timing():
    part = duo(4).part("lh")
    base = score_timed(part, "oracle", offsets=(0, 1))
    assert base["runs"] == 2 and base["key_press_f1"] > 0.95 and base["within_100ms_pct"] == 100.0


def test_accompanist_plays_a_restarted_phrase_again(tmp_path):
    score = duo(10)
    solo = score.part("rh")
    perf = synthesize(
        solo, 1, SyntheticConfig(jump="restart", max_tempo_dev=0.1, p_missed=0, p_extra=0, p_wrong=0)
    )
    targets = Targets.of(*perf.targets(score.part("lh")))
    kw = {"policy": "oracle", "targets": targets}
    found = run_accompany(score, "rh", EventSource(perf.events), tmp_path, **kw)
    lost = run_accompany(score, "rh", EventSource(perf.events), tmp_path, recover=False, **kw)
    assert found.metrics["within_100ms_pct"] >= 80.0
    assert found.metrics["within_100ms_pct"] > lost.metrics["within_100ms_pct"] + 10.0
