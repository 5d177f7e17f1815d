"""The plan expert plays a constructed passage that the reactive IK skips for reach.

The passage: a note in the middle of the keyboard (nearest the right thumb at the start), then, while it is
held, a note 8 white keys (0.188 m) above it: beyond a hand's reach of the first. The IK's look-ahead assigns the
first note to the right hand, and when the second appears the right hand cannot reach it and the left would cross
over: it skips it. The whole-song fingering gives the first note to the left hand.
"""

from __future__ import annotations

from pathlib import Path

import mido
import numpy as np
import pytest

from pianoverse.control import IKController
from pianoverse.control.plan.outcome import rollout
from pianoverse.control.plan.planner import plan_song
from pianoverse.control.plan.tracker import PlanController
from pianoverse.env import make

LOW, HIGH = 44 + 21, 58 + 21  # MIDI pitches of keys 44 (y = 0.012) and 58 (y = 0.200)


def _write_passage(path: Path) -> None:
    """LOW from 0 to 2 s, HIGH from 0.5 to 2 s (120 bpm, 480 ticks per beat: 960 ticks per second)."""
    mid = mido.MidiFile(ticks_per_beat=480)
    track = mido.MidiTrack()
    mid.tracks.append(track)
    track.append(mido.MetaMessage("set_tempo", tempo=500000, time=0))
    track.append(mido.Message("note_on", note=LOW, velocity=80, time=0))
    track.append(mido.Message("note_on", note=HIGH, velocity=80, time=480))
    track.append(mido.Message("note_off", note=LOW, velocity=0, time=1440))
    track.append(mido.Message("note_off", note=HIGH, velocity=0, time=0))
    mid.save(path)


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    path = tmp_path_factory.mktemp("passage") / "reach.mid"
    _write_passage(path)
    e = make(str(path), options={"stretch": 1.0})
    yield e
    e.close()


def _high_rows(env) -> np.ndarray:
    roll = np.zeros((env.unwrapped.piano_task.n_song_steps, 88), dtype=bool)
    for t, notes in enumerate(env.unwrapped.piano_task.notes):
        roll[t, [int(n.key) for n in notes]] = True
    return np.flatnonzero(roll[:, HIGH - 21])


def test_the_ik_skips_the_far_note_and_the_plan_plays_it(env) -> None:
    rows = _high_rows(env)
    assert rows.size > 10
    ik = IKController.from_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    ik.reset(0)
    ik_down, done = [], False
    while not done:
        obs, _, term, trunc, info = env.step(ik.act(obs))
        ik_down.append(bool(info["key_activation"][HIGH - 21]))
        done = term or trunc
    assert not any(ik_down), "the IK was expected to skip the far note"

    plan = plan_song(env, "reach", ik)
    high = [i for i, n in enumerate(plan.fingering.notes) if n.key == HIGH - 21]
    low = [i for i, n in enumerate(plan.fingering.notes) if n.key == LOW - 21]
    assert plan.fingering.fingers[low[0]] >= 5 and 0 <= plan.fingering.fingers[high[0]] < 5
    out = rollout(env, PlanController(plan, ik))
    played = out.down[rows, HIGH - 21]
    assert played.mean() > 0.5, f"the plan pressed the far note at {played.mean():.0%} of its steps"
    assert out.down[np.flatnonzero(out.goal[:, LOW - 21]), LOW - 21].mean() > 0.5
