"""Who plays the accompaniment: the robot in the MuJoCo env (any policy), or a perfect "oracle".

Both read the same :class:`LiveGoal` the schedule writes. The env player hands it to the task
(:meth:`pianoverse.env.task.PianoverseTask.use_live_goal`), so the policy sees the revealed rows in its
observation (goal look-ahead) and robopianist scores it against them; what it *played* comes from the piano's
own MIDI module (key presses at physics-step resolution). The oracle plays every goal row exactly, so its
asynchrony is the following and scheduling error alone.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from pianoverse.env.rollout import Rollout
from pianoverse.music.notes import NUM_KEYS


class GoalKey(NamedTuple):
    """What robopianist's goal code reads from a per-step note: the key (and a fingering it ignores here)."""

    key: int
    fingering: int = -1


class LiveGoal:
    """(steps, 88) goal rows the schedule fills in; ``notes`` / ``sustains`` are the views robopianist reads."""

    def __init__(self, n_steps: int) -> None:
        self.rows = np.zeros((n_steps, NUM_KEYS), dtype=bool)
        self.sustains = [0.0] * n_steps  # the accompaniment is scored on keys only; no pedal goal
        self.notes = _RowNotes(self.rows)

    def __len__(self) -> int:
        return len(self.rows)

    def write(self, k: int, rows: np.ndarray) -> None:
        """Set the rows of steps ``k ..`` (clipped at the episode's end)."""
        n = max(0, min(len(rows), len(self.rows) - k))
        self.rows[k : k + n] = rows[:n]


class _RowNotes:
    def __init__(self, rows: np.ndarray) -> None:
        self._rows = rows

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, t: int) -> list[GoalKey]:
        return [GoalKey(int(k)) for k in np.flatnonzero(self._rows[t])]


class OraclePlayer:
    """Presses exactly the goal row of every step: zero playing error."""

    name = "oracle"

    def __init__(self, dt: float) -> None:
        self.dt = dt

    def begin(self, goal: LiveGoal, seed: int) -> None:
        self.goal = goal
        self._played: list[np.ndarray] = []

    def step(self, k: int) -> np.ndarray:
        row = self.goal.rows[k].copy()
        self._played.append(row)
        return row

    def played_messages(self) -> list:
        from robopianist.music import midi_message as mm

        roll = np.array(self._played, dtype=bool).reshape(-1, NUM_KEYS)
        padded = np.vstack([np.zeros((1, NUM_KEYS), bool), roll, np.zeros((1, NUM_KEYS), bool)])
        msgs: list = []
        for t, key in zip(*np.nonzero(padded[1:] & ~padded[:-1]), strict=True):
            msgs.append(mm.NoteOn(int(key) + 21, 80, t * self.dt))
        for t, key in zip(*np.nonzero(~padded[1:] & padded[:-1]), strict=True):
            msgs.append(mm.NoteOff(int(key) + 21, t * self.dt))
        return sorted(msgs, key=lambda m: m.time)

    def close(self) -> None:
        pass


class EnvPlayer:
    """A policy (``reset(seed)`` / ``act(obs)``) playing the live goal in the piano env.

    The session's loop owns the steps (it writes the goal between them), so the episode is a
    :class:`pianoverse.env.rollout.Rollout` stepped once per :meth:`step`; after the env's episode has ended the
    robot plays nothing.
    """

    def __init__(self, env: Any, policy: Any, name: str) -> None:
        self.env = env
        self.policy = policy
        self.name = name
        self._run = Rollout(env)

    def begin(self, goal: LiveGoal, seed: int) -> None:
        self.env.unwrapped.piano_task.use_live_goal(goal.notes, goal.sustains)
        self._run.reset(seed)
        self.policy.reset(seed)

    def step(self, k: int) -> np.ndarray:
        if self._run.done:
            return np.zeros(NUM_KEYS, dtype=bool)
        info = self._run.step(self.policy.act(self._run.obs)).info
        return np.asarray(info["key_activation"], dtype=bool)

    def played_messages(self) -> list:
        from pianoverse.env.media import played_messages

        return played_messages(self.env.unwrapped)

    def close(self) -> None:
        self.env.close()
