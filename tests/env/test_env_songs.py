"""Song resolution: pianoverse segment ids (pianoverse.music.load_segment) and named suites."""

from __future__ import annotations

import numpy as np
import pytest

import pianoverse.music as pv_music
from pianoverse.env import songs
from pianoverse.env.gym_env import PianoEnv
from pianoverse.music.catalog import load_source


def test_segment_id_task_matches_the_segment_goal_roll() -> None:
    """The env built from a segment id asks, step by step, for exactly the segment's own goal roll."""
    segments = load_source("robopianist")[0]  # robopianist's pieces: no music21 build needed
    seg = min(segments, key=lambda s: s.n_steps)
    assert pv_music.load_segment(seg.id).id == seg.id
    env = PianoEnv(task=seg.id, render_mode=None, stretch=1.0, trim_silence=False)
    assert env.task == seg.id and seg.title in env.task_description
    roll = seg.goal_roll(fps=20)  # (T, 89): 88 keys + sustain, in the score's own (unstretched) time
    # seg.n_steps counts the steps at the segment's stretch (1.25); this env plays it unstretched
    assert env.max_episode_steps == int(seg.duration_s * 20 + 1) == len(roll)
    assert seg.n_steps == int(seg.duration_s * seg.stretch * 20 + 1) and seg.stretch == 1.25
    env.reset(seed=0)
    for t in range(len(roll)):
        _, _, term, trunc, info = env.step(np.zeros(39, dtype=np.float32))
        np.testing.assert_array_equal(info["goal_keys"], roll[t, :88].astype(bool), err_msg=f"step {t}")
        assert info["goal_sustain"] == bool(roll[t, 88])
    assert term and not trunc
    env.close()


def test_unknown_segment_is_a_clear_error(monkeypatch) -> None:
    # A real miss would build the music21 catalogue first (minutes), so the lookup is stubbed to miss.
    def missing(segment_id: str):
        raise pv_music.UnknownSegmentError(f"unknown segment id {segment_id!r}")

    monkeypatch.setattr(pv_music, "load_segment", missing)
    with pytest.raises(ValueError, match="unknown segment id 'seg-000000000000'"):
        songs.resolve("seg-000000000000")
