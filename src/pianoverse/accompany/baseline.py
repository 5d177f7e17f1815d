"""The yardstick of an accompanist: the same player on the same part with the score's own timing.

The part's goal roll is written into the live goal whole before the episode starts, so the policy sees a
look-ahead that shifts by one step per step, as in ``pianoverse eval``, and is scored by the same
:func:`pianoverse.accompany.metrics.accompaniment_metrics` as a session. The IK's playing changes from one start
time to the next (where its hands are when the first notes come), so :func:`score_timed` averages over a few
start offsets one control step apart.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from pianoverse.accompany.metrics import Targets, accompaniment_metrics, onsets_of
from pianoverse.accompany.players import LiveGoal
from pianoverse.accompany.session import DT, TAIL_S
from pianoverse.follow.score import Score

LEAD_IN_S = 0.5  # silence before the part's first note
OFFSET_STEPS = (0, 1, 2, 3, 4)  # start offsets (control steps) averaged over


def play_score_timed(
    part: Score, policy: str, lead_in_s: float, seed: int = 0, device: str = "cpu"
) -> tuple[Targets, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """One episode of ``policy`` playing ``part`` at its own timing after ``lead_in_s`` of silence: where the notes
    belong, the robot's keys (T, 88) and its onsets."""
    from pianoverse.accompany.run import make_player

    targets = Targets.mapped(part, lambda s: np.asarray(s) + lead_in_s)
    n = int(np.ceil((part.end_s + lead_in_s + TAIL_S) / DT))
    with tempfile.TemporaryDirectory() as tmp:
        player = make_player(policy, part, n, Path(tmp), device)
        goal = LiveGoal(n)
        goal.write(0, targets.roll(n, DT))
        player.begin(goal, seed)
        try:
            activation = np.array([player.step(k) for k in range(n)], dtype=bool)
            messages = player.played_messages()
        finally:
            player.close()
    return targets, activation, onsets_of(messages)


def score_timed_once(part: Score, policy: str, lead_in_s: float, seed: int = 0, device: str = "cpu") -> dict:
    """The figures of :func:`play_score_timed`'s episode."""
    targets, activation, onsets = play_score_timed(part, policy, lead_in_s, seed, device)
    return accompaniment_metrics(targets, activation, onsets, DT)


def score_timed(
    part: Score,
    policy: str = "ik",
    offsets: tuple[int, ...] = OFFSET_STEPS,
    seed: int = 0,
    device: str = "cpu",
) -> dict:
    """:func:`score_timed_once` at each start offset; the mean of every figure, and its spread for key F1."""
    runs = [score_timed_once(part, policy, LEAD_IN_S + k * DT, seed, device) for k in offsets]
    out = {key: float(np.nanmean([r[key] for r in runs])) for key in runs[0]}
    f1 = [r["key_press_f1"] for r in runs]
    out.update({"key_press_f1_min": float(min(f1)), "key_press_f1_max": float(max(f1)), "runs": len(runs)})
    return out
