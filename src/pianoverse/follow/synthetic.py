"""Synthetic performances of a score with known ground truth (the follower benchmark and tests).

A performance is the score played along a smooth random tempo curve (speed ``1 + A f(s)``, ``f`` a sum of three
slow sinusoids scaled to ``max |f| = 1``, ``A`` up to :attr:`SyntheticConfig.max_tempo_dev`), with Gaussian onset
jitter, the notes of each chord spread over a few tens of milliseconds, and missed, extra and wrong-pitch notes.
Every performed note carries its true score position: its onset's score time (a wrong note keeps its note's);
an extra note gets the score time the tempo map puts at its performance time.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from pianoverse.follow.io import NoteEvent
from pianoverse.follow.score import Score

GRID_S = 0.005  # resolution of the tempo map


@dataclass(frozen=True)
class SyntheticConfig:
    """The follow benchmark's perturbations (``experiments/follow/follow.py``)."""

    max_tempo_dev: float = 0.30
    jitter_s: float = 0.020
    chord_spread_s: float = 0.030
    p_missed: float = 0.05
    p_extra: float = 0.05
    p_wrong: float = 0.02
    lead_in_s: float = 0.5


@dataclass
class SyntheticPerformance:
    """Events in time order, each with its true score time and what it is (note / wrong / extra)."""

    events: list[NoteEvent]
    truth_score_s: np.ndarray
    kinds: list[str]
    map_score_s: np.ndarray = field(repr=False)  # the tempo map: score time -> performance time
    map_perf_s: np.ndarray = field(repr=False)

    def perf_time(self, score_s: float | np.ndarray) -> np.ndarray:
        """Where the performance truly is at ``score_s`` (extrapolated linearly past the ends)."""
        s = np.asarray(score_s, dtype=np.float64)
        out = np.interp(s, self.map_score_s, self.map_perf_s)
        slope_end = (self.map_perf_s[-1] - self.map_perf_s[-2]) / (
            self.map_score_s[-1] - self.map_score_s[-2]
        )
        out = np.where(
            s > self.map_score_s[-1], self.map_perf_s[-1] + (s - self.map_score_s[-1]) * slope_end, out
        )
        return np.where(s < self.map_score_s[0], self.map_perf_s[0] + (s - self.map_score_s[0]), out)

    def score_time(self, perf_s: float | np.ndarray) -> np.ndarray:
        return np.interp(perf_s, self.map_perf_s, self.map_score_s)


def tempo_map(
    score_end_s: float, speed: np.ndarray | float, lead_in_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """(score grid, performance times) of playing at ``speed`` (relative, per grid point) after ``lead_in_s``."""
    grid = np.arange(0.0, score_end_s + 2.0, GRID_S)
    speed = np.broadcast_to(np.asarray(speed, dtype=np.float64), grid.shape)
    perf = lead_in_s + np.concatenate([[0.0], np.cumsum(GRID_S / speed[:-1])])
    return grid, perf


def random_speed(grid: np.ndarray, rng: np.random.Generator, max_dev: float) -> np.ndarray:
    """A smooth speed curve within ``1 ± max_dev``: three sinusoids with periods of 8-30 s (phrase-length rubato)."""
    if max_dev <= 0:
        return np.ones_like(grid)
    f = np.zeros_like(grid)
    for _ in range(3):
        period = rng.uniform(8.0, 30.0)
        f += rng.uniform(0.5, 1.0) * np.sin(2 * np.pi * grid / period + rng.uniform(0, 2 * np.pi))
    f /= max(np.abs(f).max(), 1e-9)
    return 1.0 + rng.uniform(0.5, 1.0) * max_dev * f


def _onset_time_of(score: Score) -> dict[int, float]:
    """Note index -> the score time of its onset group (what a follower reports for it)."""
    times = score.onset_times
    idx = np.searchsorted(times, [n.onset_s + 1e-9 for n in score.notes], side="right") - 1
    return {k: float(times[i]) for k, i in enumerate(idx)}


def synthesize(score: Score, seed: int, config: SyntheticConfig = SyntheticConfig()) -> SyntheticPerformance:
    """A seeded synthetic performance of ``score`` (see module doc)."""
    rng = np.random.default_rng(seed)
    c = config
    grid, _ = tempo_map(score.end_s, 1.0, c.lead_in_s)
    map_s, map_p = tempo_map(score.end_s, random_speed(grid, rng, c.max_tempo_dev), c.lead_in_s)
    group_time = _onset_time_of(score)
    spread = {t: rng.uniform(0.0, c.chord_spread_s) for t in set(group_time.values())}
    chord_size = Counter(group_time.values())
    events: list[tuple[NoteEvent, float, str]] = []
    for k, n in enumerate(score.notes):
        if rng.random() < c.p_missed:
            continue
        truth = group_time[k]
        offset_in_chord = rng.uniform(0.0, spread[truth]) if chord_size[truth] > 1 else 0.0
        on = float(np.interp(n.onset_s, map_s, map_p)) + offset_in_chord + rng.normal(0.0, c.jitter_s)
        off = max(on + 0.03, float(np.interp(n.offset_s, map_s, map_p)) + rng.normal(0.0, c.jitter_s))
        pitch, kind = n.pitch, "note"
        if rng.random() < c.p_wrong:
            pitch, kind = int(np.clip(n.pitch + rng.choice([-2, -1, 1, 2]), 21, 108)), "wrong"
        events.append((NoteEvent(max(on, 0.0), pitch, n.velocity, off), truth, kind))
    n_extra = int(round(c.p_extra * len(score.notes)))
    pitches = np.array([n.pitch for n in score.notes])
    for _ in range(n_extra):
        on = float(rng.uniform(map_p[0], np.interp(score.end_s, map_s, map_p)))
        pitch = int(np.clip(rng.choice(pitches) + rng.integers(-7, 8), 21, 108))
        truth = float(np.interp(on, map_p, map_s))
        events.append((NoteEvent(on, pitch, 60, on + 0.1), truth, "extra"))
    events.sort(key=lambda e: (e[0].perf_s, e[0].pitch))
    return SyntheticPerformance(
        events=[e for e, _, _ in events],
        truth_score_s=np.array([t for _, t, _ in events]),
        kinds=[k for _, _, k in events],
        map_score_s=map_s,
        map_perf_s=map_p,
    )


def uniform(score: Score, tempo: float, lead_in_s: float = 0.0) -> SyntheticPerformance:
    """The score played exactly, at ``tempo`` times the written speed (0.8 = 20% slower)."""
    map_s, map_p = tempo_map(score.end_s, tempo, lead_in_s)
    truth = _onset_time_of(score)
    events = [
        NoteEvent(lead_in_s + n.onset_s / tempo, n.pitch, n.velocity, lead_in_s + n.offset_s / tempo)
        for n in score.notes
    ]
    return SyntheticPerformance(
        events, np.array([truth[k] for k in range(len(events))]), ["note"] * len(events), map_s, map_p
    )
