"""Every catalogue segment is played whole by the env: the episode covers the segment after the env's
1.25 tempo stretch and the 550-step cap, and the rollout scores every one of the segment's notes.

Before catalogue version 3 windows were cut in unstretched time (27.5 s), so a full-length segment ran
687 steps after the stretch, the env capped it at 550 and its last ~20% of notes were never played."""

from __future__ import annotations

import os

import mido
import numpy as np
import pytest

from pianoverse.env.gym_env import PianoEnv
from pianoverse.env.options import EnvOptions
from pianoverse.music.catalog import UserCatalogue, load_source


def write_long_midi(path, seconds: float = 60.0, step: float = 0.3) -> None:
    """Two hands in contrary motion, a note every ``step`` s (long enough for two full-length windows)."""
    rh, lh = [72, 74, 76, 77, 79, 77, 76, 74], [48, 47, 45, 43, 41, 43, 45, 47]
    mid = mido.MidiFile(ticks_per_beat=480)  # 120 bpm: 960 ticks per second
    track = mido.MidiTrack()
    mid.tracks.append(track)
    events = []
    for i in range(int(seconds / step)):
        on, off = round(i * step * 960), round((i + 1) * step * 960) - 10
        for p in (rh[i % 8], lh[i % 8]):
            events += [(on, 1, mido.Message("note_on", note=p, velocity=80)),
                       (off, 0, mido.Message("note_off", note=p, velocity=0))]  # fmt: skip
    now = 0
    for t, _, msg in sorted(events, key=lambda e: (e[0], e[1])):
        track.append(msg.copy(time=t - now))
        now = t
    mid.save(path)


@pytest.fixture(scope="module")
def segments(tmp_path_factory):
    """robopianist's pieces and an imported 60 s user song, all as catalogue segments (ids resolve)."""
    home = tmp_path_factory.mktemp("pvhome")
    old = os.environ.get("PIANOVERSE_HOME")
    os.environ["PIANOVERSE_HOME"] = str(home)
    try:
        robo, _ = load_source("robopianist")
        write_long_midi(home / "long.mid")
        assert UserCatalogue().import_paths([home / "long.mid"])[0].ok
        yield list(robo) + UserCatalogue().segments()
    finally:
        if old is None:
            os.environ.pop("PIANOVERSE_HOME")
        else:
            os.environ["PIANOVERSE_HOME"] = old


def test_every_segment_fits_the_episode(segments) -> None:
    cap = EnvOptions().max_episode_steps
    full = [s for s in segments if s.n_steps >= cap - 1]
    assert len(full) >= 3  # NocturneRousseau's first window and the user song's two full windows
    for seg in segments:
        assert seg.stretch == EnvOptions().stretch and seg.n_steps <= cap, seg
    # The env, for the full-length ones and a piece whose last note in order is not the one that ends last.
    twinkle = next(s for s in segments if s.path == "TwinkleTwinkleRousseau")
    for seg in full[:2] + [twinkle]:
        env = PianoEnv(task=seg.id, render_mode=None)
        try:
            assert env.max_episode_steps == env.piano_task.n_song_steps == seg.n_steps, seg
            onsets = env.piano_task.score_onsets()
            assert len(onsets) == seg.n_notes, seg
            assert np.floor(onsets[:, 0] / env.options.control_timestep).max() < env.max_episode_steps, seg
        finally:
            env.close()


def test_rollout_scores_every_note_of_a_full_length_segment(segments) -> None:
    """A real 550-step rollout of a full-length segment: ``n_score_notes`` equals the catalogue's ``n_notes``."""
    for seg in [next(s for s in segments if s.path == "NocturneRousseau")]:
        assert seg.n_steps >= 549
        env = PianoEnv(task=seg.id, render_mode=None)
        try:
            env.reset(seed=0)
            steps, done, info = 0, False, {}
            while not done:
                _, _, term, trunc, info = env.step(np.zeros(39, np.float32))
                steps, done = steps + 1, term or trunc
            assert term and steps == seg.n_steps  # the song ended the episode, not the 550-step cap
            assert info["episode_metrics"]["n_score_notes"] == seg.n_notes, seg
        finally:
            env.close()
