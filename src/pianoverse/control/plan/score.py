"""The whole song as the plan expert sees it: the goal roll of every step, its notes, and step lookup.

A specialist is made for one song, so unlike the reactive IK (which sees the 10-step look-ahead) the plan reads
the song's complete note trajectory from the env's task (robopianist's ``NoteTrajectory``: one list of notes per
control step, after stretch, trim and the initial buffer). A *note* is a run of consecutive steps with its key on,
exactly as :func:`pianoverse.control.schedule.notes_in_lookahead` cuts the look-ahead (robopianist leaves a
one-step gap before a re-struck key, so two runs of one key are two notes).

:class:`StepFinder` answers "which step of the song is this observation at?" from the goal look-ahead in the
observation alone, so the expert can label any state of its song (a student's, in DAgger) without being told the
step; a look-ahead that recurs in the song is resolved towards the step the caller expects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pianoverse.control.schedule import Note, notes_in_lookahead
from pianoverse.env import layout


@dataclass(frozen=True)
class SongScore:
    """The song's (T, 88) key roll and (T,) sustain roll, and its notes in time order (``end`` <= T)."""

    roll: np.ndarray
    sustain: np.ndarray
    notes: tuple[Note, ...]

    @property
    def n_steps(self) -> int:
        return int(self.roll.shape[0])

    @classmethod
    def from_rolls(cls, roll: np.ndarray, sustain: np.ndarray | None = None) -> SongScore:
        roll = np.asarray(roll, dtype=bool)
        sustain = np.zeros(len(roll), bool) if sustain is None else np.asarray(sustain, dtype=bool)
        n = len(roll)
        notes = tuple(
            Note(x.key, x.start, n if x.end is None else x.end) for x in notes_in_lookahead(roll, 0, {})
        )
        return cls(roll=roll, sustain=sustain, notes=notes)

    @classmethod
    def from_task(cls, task) -> SongScore:
        """From a :class:`pianoverse.env.task.PianoverseTask` (its ``notes`` and ``sustains`` per step)."""
        n = len(task.notes)
        roll = np.zeros((n, layout.N_KEYS), dtype=bool)
        for t, step in enumerate(task.notes):
            for note in step:
                roll[t, int(note.key)] = True
        sustain = np.asarray(task.sustains, dtype=np.float64).reshape(-1)[:n] > 0.5
        return cls.from_rolls(roll, sustain)

    def goal(self, t: int, rows: int) -> np.ndarray:
        """The (rows, 89) goal look-ahead the env shows at step ``t`` (zeros past the song's end)."""
        g = np.zeros((rows, layout.GOAL_ROW_SIZE))
        stop = min(t + rows, self.n_steps)
        if stop > t:
            g[: stop - t, : layout.N_KEYS] = self.roll[t:stop]
            g[: stop - t, -1] = self.sustain[t:stop]
        return g

    def onsets(self) -> list[int]:
        """The distinct note start steps, in order."""
        return sorted({n.start for n in self.notes})


class StepFinder:
    """Step of the song from an observation's goal look-ahead (rows x 89, binarised at 0.5)."""

    def __init__(self, score: SongScore, rows: int) -> None:
        self.rows = rows
        self._index: dict[bytes, list[int]] = {}
        for t in range(score.n_steps):
            self._index.setdefault(self._key(score.goal(t, rows)), []).append(t)

    @staticmethod
    def _key(goal: np.ndarray) -> bytes:
        return np.packbits(np.asarray(goal) > 0.5).tobytes()

    def find(self, goal: np.ndarray, expected: int | None = None) -> int | None:
        """The song step whose look-ahead is ``goal``: the one nearest ``expected`` (else the first), or None."""
        steps = self._index.get(self._key(goal))
        if not steps:
            return None
        if expected is None:
            return steps[0]
        return min(steps, key=lambda t: (abs(t - expected), t))
