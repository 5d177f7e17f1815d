"""The duet: a person plays a melody, the robot invents its harmony bar by bar and plays it in time.

The accompanist's loop (:func:`pianoverse.accompany.session.accompany`) with a part that does not exist yet:

* the follower tracks the person through the melody's score (``pianoverse.follow``);
* :class:`HarmonyPlanner` decides bar k's chords once the player has reached bar k - :data:`AHEAD_BARS` (before
  the performance starts, the first bars), from the melody's score up to bar k only (the chord system's own
  protocol reads less: ``next-bar`` stops at bar k-1), voices them for one hand below the melody
  (:class:`pianoverse.harmony.harmonize.BarVoicer`) and adds their notes to the schedule;
* the schedule places the notes with the follower's tempo and the robot plays them in the env as the live goal.

So what the robot plays up to bar k never depends on the performance after the player reached bar k - 1.

Scored (:func:`chord_metrics`) against where each chord belongs: the melody beat it starts on, in performance
time (the true tempo map of a synthetic performance, else parangonar's offline matching of the heard melody). A
chord *sounds* once at least half of its notes do (each matched one-to-one to a robot onset of its key within
``metrics.MATCH_TOLERANCE_S``), at the median of their onsets; its temporal gap is that minus the beat's time.
A chord that never sounds counts as late.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.accompany.metrics import Targets, accompaniment_metrics, matched_onsets
from pianoverse.accompany.schedule import AccompanimentSchedule
from pianoverse.accompany.session import EventSource, SessionResult, accompany, n_steps_for
from pianoverse.follow.followers import Follower, make_follower
from pianoverse.follow.score import Score
from pianoverse.music.notes import RIGHT, Note

AHEAD_BARS = 1  # bar k is planned once the player is in bar k - AHEAD_BARS
LATE_S = 0.1  # a chord sounding later than this after its beat is late
# The voicing for the robot's hand (pianoverse.harmony.voicing): the IK's hands play low chords badly and hold a
# key struck again one step later instead of re-striking it (docs/results/duet.md), so the voicings prefer C3
# and up, and a block chord lifts three control steps before the next beat.
ROBOT_FLOOR = 48
ROBOT_RELEASE_S = 0.15


@dataclass
class PlannedChord:
    """A voiced chord the robot will play: its bar and beat, score times, chord, notes, and when it was decided."""

    bar: int
    beat: int
    start_s: float
    end_s: float
    full: int
    notes: list[Note]
    planned_at_s: float  # performance time of the decision
    onset_s: float = float("nan")  # when it sounded (filled by chord_metrics)
    gap_s: float = float("nan")


class _PrefixStream:
    """Bar-by-bar chords for a system with only ``predict(melody)`` (a baseline): the whole prediction of the
    melody up to the bar, of which the bar's chords are kept (causal, as the system is)."""

    def __init__(self, system: Any, melody: Any) -> None:
        self.system, self.melody = system, melody

    def predict_bar(self, bar: int, melody: Any = None) -> list:
        from pianoverse.harmony.predictor import beat_chords

        known = melody if melody is not None else self.melody.truncated(bar + 1)
        return [c for c in beat_chords(self.system.predict(known), known) if c.bar == bar]


class HarmonyPlanner:
    """The ``extend`` hook of the session: plans, voices and schedules the bars as the player reaches them."""

    def __init__(self, melody: Any, system: Any, style: str = "block", ahead_bars: int = AHEAD_BARS,
                 floor: int = ROBOT_FLOOR, release_s: float = ROBOT_RELEASE_S) -> None:  # fmt: skip
        from pianoverse.harmony.harmonize import BarVoicer

        self.melody, self.ahead = melody, int(ahead_bars)
        self.stream = system.stream(melody) if hasattr(system, "stream") else _PrefixStream(system, melody)
        self.voicer = BarVoicer(style, floor=floor, release_s=release_s)
        starts_q = [melody.bar_span_q(b)[0] for b in range(melody.n_bars)]
        self.bar_start_s = np.asarray(melody.seconds(np.asarray(starts_q, dtype=float)), dtype=float)
        self.chords: list[PlannedChord] = []
        self.next_bar = 0
        self.ms_per_bar: list[float] = []

    def bars_due(self, score_s: float | None) -> int:
        """How many bars must be planned with the player at ``score_s`` (None: not started)."""
        current = (
            0 if score_s is None else max(int(np.searchsorted(self.bar_start_s, score_s, "right")) - 1, 0)
        )
        return min(current + self.ahead + 1, self.melody.n_bars)

    def plan_until(self, n_bars: int, perf_s: float) -> list[Note]:
        """Plan bars up to ``n_bars`` (exclusive) not planned yet; returns their notes."""
        new: list[Note] = []
        while self.next_bar < n_bars:
            bar = self.next_bar
            t0 = time.perf_counter()
            chords = self.stream.predict_bar(bar, melody=self.melody.truncated(bar + 1))
            events = self.voicer.voice(self.melody, chords)
            self.ms_per_bar.append((time.perf_counter() - t0) * 1000)
            for e in events:
                if e.notes:
                    self.chords.append(
                        PlannedChord(e.bar, e.beat, e.start_s, e.end_s, e.full, list(e.notes), perf_s)
                    )
                    new += e.notes
            self.next_bar += 1
        return new

    def __call__(self, schedule: AccompanimentSchedule, follower: Follower, perf_s: float) -> None:
        where = follower.tempo.score_at(perf_s) if follower.tempo.n_anchors else None
        notes = self.plan_until(self.bars_due(where), perf_s)
        if notes:
            schedule.add(notes)

    @property
    def notes(self) -> list[Note]:
        return [n for c in self.chords for n in c.notes]


def melody_score(melody: Any) -> Score:
    """The melody as the follower sees it: its notes in score seconds, one hand."""
    from pianoverse.harmony.harmonize import melody_notes

    notes = melody_notes(melody)
    return Score(melody.title or "melody", notes, [RIGHT] * len(notes))


def harmony_targets(chords: list[PlannedChord], perf_time: Callable) -> Targets:
    """Where the planned chords' notes belong in the performance, chord by chord, in their notes' order."""
    notes = [n for c in chords for n in c.notes]
    on = np.asarray(perf_time(np.array([n.onset_s for n in notes], dtype=float)), dtype=float)
    off = np.asarray(perf_time(np.array([n.offset_s for n in notes], dtype=float)), dtype=float)
    return Targets.of(on, off, [n.pitch for n in notes])


def chord_metrics(
    chords: list[PlannedChord], robot_onsets: tuple[np.ndarray, np.ndarray], perf_time: Callable
) -> dict[str, float]:
    """Temporal gaps and late chords (see the module doc); fills each chord's ``onset_s`` and ``gap_s``."""
    played = matched_onsets(harmony_targets(chords, perf_time), robot_onsets)
    gaps, late, i = [], 0, 0
    for c in chords:
        when = played[i : i + len(c.notes)]
        i += len(c.notes)
        when = when[np.isfinite(when)]
        if len(when) and len(when) >= (len(c.notes) + 1) // 2:
            c.onset_s = float(np.median(when))
            c.gap_s = c.onset_s - float(perf_time(np.asarray(c.start_s)))
            gaps.append(c.gap_s)
            late += c.gap_s > LATE_S
        else:
            late += 1
    g = np.abs(np.asarray(gaps)) * 1000
    return {
        "n_chords": len(chords),
        "n_chords_sounded": len(gaps),
        "tg_median_ms": float(np.median(g)) if len(g) else float("nan"),
        "tg_p90_ms": float(np.percentile(g, 90)) if len(g) else float("nan"),
        "tg_signed_median_ms": float(np.median(gaps) * 1000) if gaps else float("nan"),
        "late_pct": float(100.0 * late / len(chords)) if chords else float("nan"),
    }


@dataclass
class DuetRun:
    metrics: dict
    result: SessionResult
    chords: list[PlannedChord]


def run_duet(
    melody: Any,
    source: EventSource,
    out: Path,
    *,
    system: Any,
    system_name: str = "",
    style: str = "block",
    policy: str = "ik",
    method: str = "hmm",
    tempo_model: str = "moving-average",
    seed: int = 0,
    audio: bool = False,
    perf_time: Callable | None = None,
    realtime: bool = False,
    n_steps: int | None = None,
    device: str = "cpu",
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    voicing: dict | None = None,
) -> DuetRun:
    """Play a duet with the melody ``source`` (see the module doc); writes :func:`write_duet` 's files.

    ``perf_time`` is the true score -> performance map of a synthetic performance; without it, where the chords
    belong comes from parangonar's offline matching of the heard melody (needs a finished source). ``clock`` and
    ``sleep`` pace a ``realtime`` (live) run; ``voicing`` overrides :class:`HarmonyPlanner`'s ``floor`` /
    ``release_s`` (the robot's defaults).
    """
    from pianoverse.accompany.run import make_player

    solo = melody_score(melody)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if n_steps is None:
        n_steps = n_steps_for(solo, solo, source.last_s)
    follower = make_follower(method, solo, tempo_model)
    planner = HarmonyPlanner(melody, system, style, **(voicing or {}))
    with tempfile.TemporaryDirectory() as tmp:
        player = make_player(policy, solo, n_steps, Path(tmp), device)
        result = accompany(
            follower, Score("harmony", [], []), source, player, n_steps, seed=seed, realtime=realtime,
            clock=clock, sleep=sleep, extend=planner,
        )  # fmt: skip
    if not result.solo_events:
        raise ValueError("no melody note was heard: nothing to accompany")
    if perf_time is None:
        from pianoverse.accompany.run import linear_map
        from pianoverse.follow.evaluate import reference_map

        perf_time = linear_map(*reference_map(solo, result.solo_events))
    targets = harmony_targets(planner.chords, perf_time)
    metrics = accompaniment_metrics(targets, result.activation, result.robot_onsets, result.dt)
    metrics |= chord_metrics(planner.chords, result.robot_onsets, perf_time)
    ms = planner.ms_per_bar
    metrics |= {
        "bars": planner.next_bar,
        "plan_ms_per_bar_median": float(np.median(ms)) if ms else float("nan"),
        "plan_ms_per_bar_max": float(np.max(ms)) if ms else float("nan"),
        "policy": player.name,
        "system": system_name or getattr(system, "name", ""),
        "style": style,
        "method": method,
        "tempo_model": tempo_model,
        "melody": melody.title,
    }
    run = DuetRun(metrics, result, planner.chords)
    write_duet(run, out, audio)
    return run


def robot_notes(messages: list) -> list[Note]:
    """The robot's key presses (robopianist NoteOn / NoteOff messages) as notes."""
    from robopianist.music import midi_message as mm

    down: dict[int, tuple[float, int]] = {}
    notes = []
    for m in sorted(messages, key=lambda m: (m.time, isinstance(m, mm.NoteOn))):
        if isinstance(m, mm.NoteOn):
            down[m.note] = (m.time, m.velocity)
        elif isinstance(m, mm.NoteOff) and m.note in down:
            t, v = down.pop(m.note)
            notes.append(Note(m.note, t, max(m.time, t + 1e-3), v))
    return notes + [Note(p, t, t + 0.1, v) for p, (t, v) in down.items()]


def write_duet(run: DuetRun, out: Path, audio: bool = False) -> None:
    """``metrics.json``; ``duet.mid`` (the melody as heard on the right-hand track, the robot's presses on the
    left); ``chords.json`` (each planned chord: bar, beat, chord, notes, when it was decided, when it sounded);
    ``alignment.json`` (the follower); with ``audio`` ``duet.wav`` (person + robot)."""
    import io

    from pianoverse.accompany.run import write_alignment, write_duet_wav
    from pianoverse.atomic import atomic_write_bytes
    from pianoverse.env.media import write_json
    from pianoverse.harmony.labels import chord_name
    from pianoverse.music.notes import LEFT, resolve_notes, to_mido

    res = run.result
    person = [Note(e.pitch, e.perf_s, e.offset_s or e.perf_s + 0.3, e.velocity) for e in res.solo_events]
    person, robot = resolve_notes(person), resolve_notes(robot_notes(res.messages))
    buf = io.BytesIO()
    to_mido(person + robot, title="duet", hands=[RIGHT] * len(person) + [LEFT] * len(robot)).save(file=buf)
    atomic_write_bytes(out / "duet.mid", buf.getvalue())
    write_json(run.metrics, out / "metrics.json")
    chords = [
        {"bar": c.bar, "beat": c.beat, "chord": chord_name(c.full), "start_s": round(c.start_s, 4),
         "end_s": round(c.end_s, 4), "pitches": [n.pitch for n in c.notes], "planned_at_s": round(c.planned_at_s, 4),
         "sounded_at_s": round(c.onset_s, 4), "gap_ms": round(c.gap_s * 1000, 1)}
        for c in run.chords
    ]  # fmt: skip
    write_json({"chords": chords}, out / "chords.json")
    write_alignment(res.estimates, out / "alignment.json")
    if audio:
        write_duet_wav(res, out / "duet.wav")
