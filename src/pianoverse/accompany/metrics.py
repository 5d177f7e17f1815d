"""How well the robot played its part: its onsets against where the accompaniment belongs, and its key presses.

*Where a note belongs* (:class:`Targets`) is its score onset and offset in performance time: through the true tempo
map of a synthetic performance (pass by pass when the player jumps), or parangonar's offline matching of a real
one. The robot's actual onsets (the piano's MIDI note-ons) are matched one-to-one per key within
:data:`MATCH_TOLERANCE_S`. A note that no onset matches was never played: the shares ``within_50ms_pct`` and
``within_100ms_pct`` are over *every* note of the part, so an unplayed note counts as a miss; the asynchrony
spread (median, mean, p90) and the ``matched_within_*`` shares describe the matched notes only. The key-press F1
is robopianist's per-step F1 of the robot's keys against the part placed where it belongs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pianoverse.follow.evaluate import error_stats
from pianoverse.follow.score import Score
from pianoverse.metrics import match_onsets, per_step_prf
from pianoverse.music.notes import MIN_PITCH, Note, goal_roll

MATCH_TOLERANCE_S = 0.25  # a robot onset further than this from a note's place is not that note


@dataclass(frozen=True)
class Targets:
    """Where the notes of the part belong: performance onsets and offsets (s) and keys (0..87), in onset order."""

    onset_s: np.ndarray
    offset_s: np.ndarray
    keys: np.ndarray

    @classmethod
    def mapped(cls, part: Score, perf_time: Callable[[np.ndarray], np.ndarray]) -> Targets:
        """The part's notes through one score -> performance map."""
        on = np.asarray(perf_time(np.array([n.onset_s for n in part.notes])), dtype=np.float64)
        off = np.asarray(perf_time(np.array([n.offset_s for n in part.notes])), dtype=np.float64)
        return cls.of(on, off, np.array([n.pitch for n in part.notes], dtype=int))

    @classmethod
    def of(cls, onset_s: Any, offset_s: Any, pitches: Any) -> Targets:
        on, off = np.asarray(onset_s, np.float64), np.asarray(offset_s, np.float64)
        return cls(on, np.maximum(off, on + 1e-3), np.asarray(pitches, dtype=int) - MIN_PITCH)

    def __len__(self) -> int:
        return len(self.onset_s)

    def roll(self, n_steps: int, dt: float) -> np.ndarray:
        """(n_steps, 88) the part as a goal roll at these times (robopianist's rule for a re-struck key)."""
        notes = [
            Note(int(k) + MIN_PITCH, float(max(a, 0.0)), float(max(b, a + 1e-3)))
            for a, b, k in zip(self.onset_s, self.offset_s, self.keys, strict=True)
        ]
        truth = goal_roll(notes, fps=1.0 / dt)[:, :-1] > 0.5
        pad = np.zeros((max(0, n_steps - len(truth)), truth.shape[1]), bool)
        return np.vstack([truth, pad])[:n_steps]


def onsets_of(messages: list) -> tuple[np.ndarray, np.ndarray]:
    """(times s, keys 0..87) of the note-ons among robopianist MIDI messages (what the piano played)."""
    from robopianist.music import midi_message as mm

    ons = [(m.time, m.note - MIN_PITCH) for m in messages if isinstance(m, mm.NoteOn)]
    arr = np.array(ons, dtype=np.float64).reshape(-1, 2)
    return arr[:, 0], arr[:, 1].astype(int)


def asynchrony(targets: Targets, robot_onsets: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Robot onset minus where it belongs (s), for every target note matched to a robot onset."""
    pairs = match_onsets((targets.onset_s, targets.keys), robot_onsets, MATCH_TOLERANCE_S)
    return pairs[:, 1] - pairs[:, 0] if len(pairs) else np.zeros(0)


def part_shares(asyn: np.ndarray, n_notes: int) -> dict[str, float]:
    """The share of all ``n_notes`` (unplayed ones missing) whose onset sounded within 50 / 100 ms."""
    a = np.abs(asyn)
    return {
        f"within_{ms}ms_pct": float(100.0 * np.sum(a <= ms / 1000 + 1e-9) / n_notes)
        if n_notes
        else float("nan")
        for ms in (50, 100)
    }


def accompaniment_metrics(
    targets: Targets, activation: np.ndarray, robot_onsets: tuple[np.ndarray, np.ndarray], dt: float
) -> dict:
    """The figures of the module doc for the robot's keys ``activation`` (T, 88) and its onsets."""
    asyn = asynchrony(targets, robot_onsets)
    st = error_stats(asyn)
    out = {
        "asynchrony_median_ms": st["median_ms"],
        "asynchrony_mean_ms": st["mean_ms"],
        "asynchrony_p90_ms": st["p90_ms"],
        **part_shares(asyn, len(targets)),
        "matched_within_50ms_pct": st["within_50ms_pct"],
        "matched_within_100ms_pct": st["within_100ms_pct"],
        "asynchrony_signed_mean_ms": float(np.mean(asyn) * 1000) if len(asyn) else float("nan"),
        "n_accompaniment_notes": len(targets),
        "n_matched": len(asyn),
        "n_unplayed": len(targets) - len(asyn),
        "n_robot_onsets": len(robot_onsets[0]),
    }
    T = len(activation)
    p, r, f1 = per_step_prf(targets.roll(T, dt), activation)
    out["key_press_precision"] = float(p.mean()) if T else float("nan")
    out["key_press_recall"] = float(r.mean()) if T else float("nan")
    out["key_press_f1"] = float(f1.mean()) if T else float("nan")
    hit = len(match_onsets((targets.onset_s, targets.keys), robot_onsets, 0.1))
    n_all = len(targets) + len(robot_onsets[0])
    out["onset_f1_100ms"] = 2 * hit / n_all if n_all else 1.0
    return out


def matched_onsets(targets: Targets, robot_onsets: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Per target note, the robot onset matched to it (s), NaN where none is (the same one-to-one per-key
    matching as :func:`pianoverse.metrics.match_onsets`)."""
    times, keys = (np.asarray(a) for a in robot_onsets)
    out = np.full(len(targets), np.nan)
    for key in np.intersect1d(targets.keys, keys):
        ti = np.flatnonzero(targets.keys == key)
        ti = ti[np.argsort(targets.onset_s[ti], kind="stable")]
        p = np.sort(times[keys == key])
        i = j = 0
        while i < len(ti) and j < len(p):
            s = targets.onset_s[ti[i]]
            if abs(s - p[j]) <= MATCH_TOLERANCE_S + 1e-9:
                out[ti[i]] = p[j]
                i, j = i + 1, j + 1
            elif p[j] < s:
                j += 1
            else:
                i += 1
    return out
