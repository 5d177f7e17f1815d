"""Synthetic performances of a score with known ground truth (the follower benchmark and tests).

A performance is the score played along a smooth random tempo curve (speed ``1 + A f(s)``, ``f`` a sum of three
slow sinusoids scaled to ``max |f| = 1``, ``A`` up to :attr:`SyntheticConfig.max_tempo_dev`), with Gaussian onset
jitter, the notes of each chord spread over a few tens of milliseconds, and missed, extra and wrong-pitch notes.
Every performed note carries its true score position: its onset's score time (a wrong note keeps its note's);
an extra note gets the score time the tempo map puts at its performance time.

With :attr:`SyntheticConfig.jump` the player also breaks off once, as people do: ``restart`` stops at an onset in
the middle of the piece, pauses, and plays again from an onset :attr:`~SyntheticConfig.jump_s` of score earlier (a
phrase restarted after a slip); ``skip`` goes on from an onset that far later. The performance is then two
*passes*, each with its own score -> performance map (the same rubato, shifted in time), and an error or a place
where the accompaniment belongs is measured in the pass the note is played in.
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
    """The perturbations a synthetic performance applies to its score (tempo drift, timing jitter, chord
    spread, missed, extra and wrong notes)."""

    max_tempo_dev: float = 0.30
    jitter_s: float = 0.020
    chord_spread_s: float = 0.030
    p_missed: float = 0.05
    p_extra: float = 0.05
    p_wrong: float = 0.02
    lead_in_s: float = 0.5
    jump: str = "none"  # none | restart | skip (see the module doc)
    jump_s: tuple[float, float] = (2.0, 5.0)  # how far back / ahead in score seconds (one to four bars)
    pause_s: float = 0.4  # the silence before the restart, past where the next onset was due
    stop_at: tuple[float, float] = (0.35, 0.65)  # where the player breaks off, as a share of the score


JUMPS = ("none", "restart", "skip")
MIN_NOTES_AFTER_JUMP = 8


@dataclass
class Pass:
    """One stretch of uninterrupted playing: score ``[score_from, score_to)`` along its tempo map."""

    score_from: float
    score_to: float
    map_score_s: np.ndarray = field(repr=False)
    map_perf_s: np.ndarray = field(repr=False)

    @property
    def perf_from(self) -> float:
        return float(self.perf_time(self.score_from))

    def perf_time(self, score_s: float | np.ndarray) -> np.ndarray:
        """Where this pass plays ``score_s`` (extrapolated linearly past the map's ends)."""
        ms, mp = self.map_score_s, self.map_perf_s
        s = np.asarray(score_s, dtype=np.float64)
        out = np.interp(s, ms, mp)
        slope_end = (mp[-1] - mp[-2]) / (ms[-1] - ms[-2])
        out = np.where(s > ms[-1], mp[-1] + (s - ms[-1]) * slope_end, out)
        return np.where(s < ms[0], mp[0] + (s - ms[0]), out)


@dataclass
class SyntheticPerformance:
    """Events in time order, each with its true score time, what it is (note / wrong / extra) and its pass."""

    events: list[NoteEvent]
    truth_score_s: np.ndarray
    kinds: list[str]
    map_score_s: np.ndarray = field(repr=False)  # the first pass's tempo map: score time -> performance time
    map_perf_s: np.ndarray = field(repr=False)
    passes: list[Pass] = field(default_factory=list, repr=False)
    pass_of: np.ndarray | None = field(default=None, repr=False)  # per event, the pass it is played in

    def __post_init__(self) -> None:
        if not self.passes:
            end = float(self.map_score_s[-1])
            self.passes = [Pass(float(self.map_score_s[0]), end, self.map_score_s, self.map_perf_s)]
        if self.pass_of is None:
            self.pass_of = np.zeros(len(self.events), dtype=int)

    @property
    def restart_s(self) -> float | None:
        """When the player starts again after breaking off (None: played through)."""
        return self.passes[1].perf_from if len(self.passes) > 1 else None

    def perf_time(self, score_s: float | np.ndarray) -> np.ndarray:
        """Where the first pass plays ``score_s`` (the whole performance when it has no jump)."""
        return self.passes[0].perf_time(score_s)

    def score_time(self, perf_s: float | np.ndarray) -> np.ndarray:
        return np.interp(perf_s, self.map_perf_s, self.map_score_s)

    def errors(self, estimates_score_s: np.ndarray) -> np.ndarray:
        """Per event: the estimated minus the true score position, in performance seconds of its own pass."""
        est = np.asarray(estimates_score_s, dtype=np.float64)
        out = np.zeros(len(est))
        for q, p in enumerate(self.passes):
            i = self.pass_of == q
            out[i] = p.perf_time(est[i]) - p.perf_time(self.truth_score_s[i])
        return out

    def targets(self, part: Score) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the notes of ``part`` (another part of the score) belong in this performance: (onsets, offsets,
        pitches) in performance seconds, pass by pass; a note the player breaks off in is cut at the pause."""
        on, off, pitch = [], [], []
        for q, p in enumerate(self.passes):
            end = self.passes[q + 1].perf_from if q + 1 < len(self.passes) else np.inf
            for n in part.notes:
                if p.score_from - 1e-9 <= n.onset_s < p.score_to - 1e-9:
                    a = float(p.perf_time(n.onset_s))
                    on.append(a)
                    off.append(max(min(float(p.perf_time(n.offset_s)), end), a + 1e-3))
                    pitch.append(n.pitch)
        order = np.argsort(on, kind="stable")
        return np.asarray(on)[order], np.asarray(off)[order], np.asarray(pitch, dtype=int)[order]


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


def jump_passes(
    score: Score, map_s: np.ndarray, map_p: np.ndarray, seed: int, c: SyntheticConfig
) -> list[Pass]:
    """The passes of a performance (one without a jump; see the module doc): where the player breaks off and
    where it goes on, both onsets of the score, drawn from their own stream of ``seed``."""
    full = Pass(0.0, score.end_s + 1.0, map_s, map_p)
    if c.jump == "none":
        return [full]
    if c.jump not in JUMPS:
        raise ValueError(f"jump {c.jump!r}: choose one of {', '.join(JUMPS)}")
    rng = np.random.default_rng((seed, 0x4A))
    times = score.onset_times
    lo, hi = np.quantile(times, c.stop_at)
    stops = times[(times >= lo) & (times <= hi)]
    if len(times) < 2 * MIN_NOTES_AFTER_JUMP or not len(stops):
        raise ValueError(f"{score.name}: too few onsets ({len(times)}) for a {c.jump}")
    stop = float(rng.choice(stops))
    by = rng.uniform(*c.jump_s)
    if c.jump == "restart":
        go_on = float(times[np.argmin(np.abs(times - max(stop - by, times[0])))])
        go_on = min(go_on, float(times[times < stop][-1]))
    else:
        latest = float(times[-MIN_NOTES_AFTER_JUMP])
        go_on = float(times[np.argmin(np.abs(times - min(stop + by, latest)))])
        go_on = max(go_on, float(times[times > stop][0]))
    restart = float(np.interp(stop, map_s, map_p)) + c.pause_s
    second = map_p - float(np.interp(go_on, map_s, map_p)) + restart
    return [Pass(0.0, stop, map_s, map_p), Pass(go_on, score.end_s + 1.0, map_s, second)]


def synthesize(score: Score, seed: int, config: SyntheticConfig = SyntheticConfig()) -> SyntheticPerformance:
    """A seeded synthetic performance of ``score`` (see module doc)."""
    rng = np.random.default_rng(seed)
    c = config
    grid, _ = tempo_map(score.end_s, 1.0, c.lead_in_s)
    map_s, map_p = tempo_map(score.end_s, random_speed(grid, rng, c.max_tempo_dev), c.lead_in_s)
    passes = jump_passes(score, map_s, map_p, seed, c)
    group_time = _onset_time_of(score)
    spread = {t: rng.uniform(0.0, c.chord_spread_s) for t in set(group_time.values())}
    chord_size = Counter(group_time.values())
    events: list[tuple[NoteEvent, float, str, int]] = []
    for q, p in enumerate(passes):
        cut = passes[q + 1].perf_from - c.pause_s if q + 1 < len(passes) else np.inf
        for k, n in enumerate(score.notes):
            if not p.score_from - 1e-9 <= group_time[k] < p.score_to - 1e-9 or rng.random() < c.p_missed:
                continue
            truth = group_time[k]
            offset_in_chord = rng.uniform(0.0, spread[truth]) if chord_size[truth] > 1 else 0.0
            on = float(np.interp(n.onset_s, p.map_score_s, p.map_perf_s)) + offset_in_chord
            on += rng.normal(0.0, c.jitter_s)
            off = float(np.interp(n.offset_s, p.map_score_s, p.map_perf_s)) + rng.normal(0.0, c.jitter_s)
            off = max(on + 0.03, min(off, cut))
            pitch, kind = n.pitch, "note"
            if rng.random() < c.p_wrong:
                pitch, kind = int(np.clip(n.pitch + rng.choice([-2, -1, 1, 2]), 21, 108)), "wrong"
            events.append((NoteEvent(max(on, 0.0), pitch, n.velocity, off), truth, kind, q))
    events += _extra_notes(score, passes, rng, c)
    events.sort(key=lambda e: (e[0].perf_s, e[0].pitch))
    return SyntheticPerformance(
        events=[e[0] for e in events],
        truth_score_s=np.array([e[1] for e in events]),
        kinds=[e[2] for e in events],
        map_score_s=map_s,
        map_perf_s=map_p,
        passes=passes,
        pass_of=np.array([e[3] for e in events], dtype=int),
    )


def _extra_notes(
    score: Score, passes: list[Pass], rng: np.random.Generator, c: SyntheticConfig
) -> list[tuple[NoteEvent, float, str, int]]:
    """Extra notes at random times over the whole performance; the truth is the pass playing at that time."""
    last = passes[-1]
    end = float(np.interp(score.end_s, last.map_score_s, last.map_perf_s))
    pitches = np.array([n.pitch for n in score.notes])
    out = []
    for _ in range(int(round(c.p_extra * len(score.notes)))):
        on = float(rng.uniform(passes[0].map_perf_s[0], end))
        pitch = int(np.clip(rng.choice(pitches) + rng.integers(-7, 8), 21, 108))
        q = max(i for i, p in enumerate(passes) if i == 0 or p.perf_from <= on)
        truth = float(np.interp(on, passes[q].map_perf_s, passes[q].map_score_s))
        out.append((NoteEvent(on, pitch, 60, on + 0.1), truth, "extra", q))
    return out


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


def piecewise(
    score: Score, changes: list[tuple[float, float]], lead_in_s: float = 0.5
) -> SyntheticPerformance:
    """The score played exactly, at ``speed`` from each ``(score_s, speed)`` of ``changes`` on (a constructed
    tempo change: ``[(0, 1.0), (8, 0.75)]`` slows to three quarters of the written speed at score 8 s)."""
    grid, _ = tempo_map(score.end_s, 1.0, lead_in_s)
    speed = np.ones_like(grid)
    for at, v in sorted(changes):
        speed[grid >= at] = v
    map_s, map_p = tempo_map(score.end_s, speed, lead_in_s)
    truth = _onset_time_of(score)
    events = [
        NoteEvent(
            float(np.interp(n.onset_s, map_s, map_p)),
            n.pitch,
            n.velocity,
            float(np.interp(n.offset_s, map_s, map_p)),
        )
        for n in score.notes
    ]
    return SyntheticPerformance(
        events, np.array([truth[k] for k in range(len(events))]), ["note"] * len(events), map_s, map_p
    )
