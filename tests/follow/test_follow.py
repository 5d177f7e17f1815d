"""Score following (issue 15): exact alignment, tempo, robustness, I/O errors, the live port path, the CLI."""

from __future__ import annotations

import json

import mido
import numpy as np
import pytest
from typer.testing import CliRunner

from pianoverse.cli import app
from pianoverse.follow import (
    FollowInputError,
    NoteEvent,
    TempoModel,
    load_performance,
    load_score,
    make_follower,
)
from pianoverse.follow.evaluate import alignment_errors
from pianoverse.follow.io import port_events, write_performance
from pianoverse.follow.score import Score
from pianoverse.follow.synthetic import SyntheticConfig, synthesize, uniform
from pianoverse.music import DEMO_SEGMENTS
from pianoverse.music.notes import LEFT, RIGHT, Note

METHODS = ["oltw", "toltw", "hmm"]
TWINKLE = DEMO_SEGMENTS[1]  # two hands, repeated notes and an ornament


@pytest.fixture(scope="module")
def twinkle() -> Score:
    return load_score(TWINKLE)


@pytest.fixture(scope="module")
def melody() -> Score:
    """A 64-note two-octave melody with repeats and leaps (more material than the demo pieces)."""
    rng = np.random.default_rng(3)
    pitches = 60 + np.cumsum(rng.choice([-4, -2, -1, 0, 1, 2, 3, 5], size=64)) % 24
    t = np.cumsum(rng.choice([0.25, 0.5, 0.75], size=64)) - 0.25
    notes = [Note(int(p), float(a), float(a) + 0.2) for p, a in zip(pitches, t, strict=True)]
    return Score("melody", notes, [RIGHT] * len(notes))


@pytest.mark.parametrize("method", METHODS)
def test_identical_performance_aligns_exactly(twinkle, method):
    solo = twinkle.part("rh")
    perf = uniform(solo, 1.0)
    est = make_follower(method, solo).follow(perf.events)
    assert [e.score_s for e in est] == pytest.approx(list(perf.truth_score_s), abs=1e-6)
    if method != "oltw":  # pitch-only OLTW stays on the first of two equal notes; the tempo places the second
        assert all(e.matched for e in est)
    assert est[-1].tempo == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("model", ["reactive", "moving-average", "linear"])
def test_uniformly_slower_performance_gives_the_tempo(melody, method, model):
    perf = uniform(melody, 0.8, lead_in_s=1.0)  # 20% slower, after a second of silence
    est = make_follower(method, melody, model).follow(perf.events)
    assert np.abs(alignment_errors(est, perf.truth_score_s, perf.perf_time)).max() < 1e-3
    assert est[-1].tempo == pytest.approx(0.8, abs=1e-3)
    assert all(e.tempo == pytest.approx(0.8, abs=1e-3) for e in est[8:])


# The plain pitch-only OLTW is the baseline (it loses repeated notes after a missed one);
# experiments/follow/follow.py measures it. The tempo-aware OLTW and the HMM are the methods that must stay on track.
@pytest.mark.parametrize(("method", "rate"), [("toltw", 0.05), ("hmm", 0.05), ("hmm", 0.1)])
def test_missed_and_extra_notes_keep_the_follower_on_track(melody, method, rate):
    cfg = SyntheticConfig(max_tempo_dev=0.2, jitter_s=0.01, p_missed=rate, p_extra=rate, p_wrong=0.0)
    for seed in range(3):
        perf = synthesize(melody, seed, cfg)
        assert "extra" in perf.kinds and perf.kinds.count("note") < len(melody.notes)  # some missed too
        est = make_follower(method, melody).follow(perf.events)
        err = np.abs(alignment_errors(est, perf.truth_score_s, perf.perf_time))
        real = np.array([k == "note" for k in perf.kinds])
        assert np.mean(err[real] < 0.05) >= 0.95, (seed, np.sort(err)[-5:])
        assert err[-5:].max() < 0.1  # on track at the end


def test_chords_played_slightly_apart(twinkle):
    cfg = SyntheticConfig(
        max_tempo_dev=0.0, jitter_s=0.0, chord_spread_s=0.06, p_missed=0, p_extra=0, p_wrong=0
    )
    perf = synthesize(twinkle, 0, cfg)
    est = make_follower("hmm", twinkle).follow(perf.events)
    err = np.abs(alignment_errors(est, perf.truth_score_s, perf.perf_time))
    assert np.mean(err < 0.05) == 1.0


def test_the_estimate_is_causal(melody):
    perf = synthesize(melody, 5)
    full = make_follower("hmm", melody).follow(perf.events)
    half = make_follower("hmm", melody).follow(perf.events[: len(perf.events) // 2])
    assert [e.score_s for e in half] == [e.score_s for e in full[: len(half)]]


def test_tempo_model_rate_limit_and_errors():
    tm = TempoModel("reactive")
    with pytest.raises(RuntimeError):
        tm.predict(1.0)
    tm.add(0.0, 0.0)
    tm.add(10.0, 1.0)  # absurd 10x slower: clamped
    assert tm.slope == 2.0
    tm.add(10.0, 1.005)  # a chord note: no slope from it
    assert tm.slope == 2.0
    with pytest.raises(ValueError, match="unknown tempo model"):
        TempoModel("kalman")
    with pytest.raises(ValueError, match="unknown follower method"):
        make_follower("dtw", Score("x", [Note(60, 0, 1)], [RIGHT]))


# ----------------------------------------------------------------------------- I/O


def test_score_from_midi_and_musicxml(tmp_path, twinkle):
    path = tmp_path / "twinkle.mid"
    twinkle_seg = __import__("pianoverse.music", fromlist=["load_segment"]).load_segment(TWINKLE)
    twinkle_seg.write_midi(str(path))
    sc = load_score(path)
    assert [(n.pitch, round(n.onset_s, 3)) for n in sc.notes] == [
        (n.pitch, round(n.onset_s, 3)) for n in twinkle.notes
    ]
    assert sc.hands == twinkle.hands  # two tracks: the lower one is the left hand
    pt = __import__("pianoverse.follow._partitura", fromlist=["partitura"]).partitura()
    xml = load_score(pt.EXAMPLE_MUSICXML)
    assert len(xml.notes) == 3 and set(xml.hands) == {LEFT, RIGHT}


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"hello world", "not a MIDI file"),
        (b"MThd\x00\x00\x00\x06\x00", "could not read"),
    ],
)
def test_bad_performance_files_name_the_file(tmp_path, content, message):
    path = tmp_path / "perf.mid"
    path.write_bytes(content)
    with pytest.raises(FollowInputError, match=message) as err:
        load_performance(path)
    assert str(path) in str(err.value)


def test_performance_without_notes(tmp_path):
    path = tmp_path / "silent.mid"
    mf = mido.MidiFile()
    mf.tracks.append(mido.MidiTrack([mido.MetaMessage("set_tempo", tempo=500000, time=0)]))
    mf.save(path)
    with pytest.raises(FollowInputError, match="no notes"):
        load_performance(path)
    with pytest.raises(FollowInputError, match="no such file"):
        load_performance(tmp_path / "missing.mid")
    with pytest.raises(FollowInputError, match="not a catalogue segment"):
        load_score("seg-000000000000")


def test_performance_file_round_trip(tmp_path, melody):
    perf = synthesize(melody, 1)
    write_performance(perf.events, tmp_path / "p.mid")
    back = load_performance(tmp_path / "p.mid")
    assert [e.pitch for e in back] == [
        e.pitch for e in sorted(perf.events, key=lambda e: (e.perf_s, e.pitch))
    ]
    assert np.allclose([e.perf_s for e in back], sorted(e.perf_s for e in perf.events), atol=2e-3)


class FakePort:
    """A mido-like input port that releases a file's messages as a fake clock passes their times."""

    def __init__(self, events: list[NoteEvent]) -> None:
        self.now = 0.0
        self.closed = False
        self._msgs = [(e.perf_s, mido.Message("note_on", note=e.pitch, velocity=e.velocity)) for e in events]

    def clock(self) -> float:
        return self.now

    def iter_pending(self):
        self.now += 0.001  # each poll is a millisecond
        while self._msgs and self._msgs[0][0] <= self.now:
            yield self._msgs.pop(0)[1]
        if not self._msgs:
            self.closed = True


def test_live_port_goes_through_the_same_follower(melody):
    perf = synthesize(melody, 2)
    port = FakePort(perf.events)
    live = list(port_events(port, clock=port.clock, poll_s=0.0))
    assert [e.pitch for e in live] == [e.pitch for e in perf.events]
    assert np.allclose([e.perf_s for e in live], [e.perf_s for e in perf.events], atol=2e-3)
    a = make_follower("hmm", melody).follow(live)
    b = make_follower("hmm", melody).follow(perf.events)
    assert [x.onset_index for x in a] == [x.onset_index for x in b]


# ----------------------------------------------------------------------------- CLI


def test_follow_cli_writes_alignment(tmp_path, twinkle):
    perf = synthesize(twinkle, 0)
    write_performance(perf.events, tmp_path / "perf.mid")
    out = tmp_path / "out"
    res = CliRunner().invoke(
        app, ["follow", "--score", TWINKLE, "--performance", str(tmp_path / "perf.mid"), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    rows = json.loads((out / "alignment.json").read_text())
    assert len(rows) == len(perf.events)
    assert set(rows[0]) >= {"perf_s", "pitch", "score_s", "tempo"}
    assert "notes" in res.output


def test_follow_cli_bad_input_exits_2(tmp_path):
    bad = tmp_path / "bad.mid"
    bad.write_bytes(b"")
    res = CliRunner().invoke(
        app, ["follow", "--score", TWINKLE, "--performance", str(bad), "--out", str(tmp_path)]
    )
    assert res.exit_code == 2
    assert str(bad) in res.output and "empty" in res.output
    res = CliRunner().invoke(
        app,
        ["follow", "--score", TWINKLE, "--performance", str(bad), "--out", str(tmp_path), "--method", "x"],
    )
    assert res.exit_code == 2 and "--method" in res.output
