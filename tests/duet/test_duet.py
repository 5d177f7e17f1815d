"""The duet: causal bar-by-bar harmony, a duet on a constructed performance, the CLI and the live path."""

from __future__ import annotations

import json
from pathlib import Path

import mido
import numpy as np
import pytest
from typer.testing import CliRunner

from pianoverse.accompany.duet import HarmonyPlanner, melody_score, run_duet
from pianoverse.accompany.session import DT, EventSource, PortSource
from pianoverse.cli import app
from pianoverse.follow.io import write_performance
from pianoverse.follow.synthetic import piecewise, synthesize, uniform
from pianoverse.harmony.baselines import TriadRule
from pianoverse.harmony.features import GIVEN_MELODY
from pianoverse.harmony.melody import Melody
from pianoverse.music.notes import Note, to_mido
from pianoverse.testing.live import ClockedPort, FakeClock

BARS, BEATS = 8, 4


def constructed_melody(seed: int = 0) -> Melody:
    """Eight bars of 4/4 in C major at 120 quarters a minute: quarters and halves between E4 and C6."""
    rng = np.random.default_rng(seed)
    notes, t = [], 0.0
    while t < BARS * BEATS - 1e-9:
        d = float(rng.choice([1.0, 1.0, 2.0])) if t % 2 == 0 else 1.0
        notes.append((int(rng.choice([64, 65, 67, 69, 71, 72, 74, 76, 77, 79, 84])), t, t + d))
        t += d
    n = BARS * BEATS
    return Melody(np.asarray(notes, float), np.arange(n, dtype=float), np.ones(n), np.arange(n) // BEATS,
                  np.arange(n) % BEATS, BEATS, 0, "major", title="constructed")  # fmt: skip


@pytest.fixture(scope="module")
def mel() -> Melody:
    return constructed_melody()


def _system():
    from pianoverse.harmony.systems import load_system

    return load_system(None)[0]  # the shipped model (or the rule where this install has none)


def _chords(run, up_to_bar: int) -> list[tuple]:
    return [(c.bar, c.beat, c.full, tuple(n.pitch for n in c.notes), round(c.start_s, 6)) for c in run.chords
            if c.bar <= up_to_bar]  # fmt: skip


@pytest.mark.parametrize("system", [_system(), TriadRule(GIVEN_MELODY)], ids=["model", "rule"])
def test_chords_of_bar_k_do_not_change_when_the_performance_stops_after_it(tmp_path, mel, system):
    perf = synthesize(melody_score(mel), 3)
    whole = run_duet(mel, EventSource(perf.events), tmp_path / "a", system=system, policy="oracle",
                     perf_time=perf.perf_time)  # fmt: skip
    assert len({c.full for c in whole.chords}) > 1
    for k in (1, 4):
        end = float(perf.perf_time(mel.seconds(mel.bar_span_q(k)[1])))
        cut = [e for e in perf.events if e.perf_s < end]
        part = run_duet(mel, EventSource(cut), tmp_path / f"k{k}", system=system, policy="oracle",
                        perf_time=perf.perf_time)  # fmt: skip
        assert _chords(part, k) == _chords(whole, k) and _chords(part, k)


def test_a_bar_is_planned_only_once_the_player_reaches_the_bar_before(mel):
    planner = HarmonyPlanner(mel, TriadRule(GIVEN_MELODY))
    assert planner.bars_due(None) == 2  # before the first note: bars 0 and 1
    assert planner.bars_due(float(planner.bar_start_s[3]) + 0.01) == 5
    assert planner.bars_due(1e9) == mel.n_bars


def test_duet_on_a_constructed_performance_with_a_tempo_change(tmp_path, mel):
    perf = piecewise(melody_score(mel), [(0.0, 1.0), (8.0, 0.75)], lead_in_s=0.5)  # slower from bar 5 on
    run = run_duet(mel, EventSource(perf.events), tmp_path, system=_system(), policy="oracle",
                   perf_time=perf.perf_time)  # fmt: skip
    m = run.metrics
    assert m["bars"] == BARS and m["n_chords"] >= BARS
    assert m["tg_median_ms"] <= 60.0 and m["late_pct"] <= 15.0
    assert m["key_press_f1"] > 0.75
    late = [
        c for c in run.chords if c.start_s >= 9.0
    ]  # after the change: the chords follow the slower player
    assert late and np.nanmedian([abs(c.gap_s) for c in late]) <= 0.06
    for c in run.chords:  # voiced for one hand under the melody, from C3 up
        assert (
            min(n.pitch for n in c.notes) >= 48
            and max(n.pitch for n in c.notes) - min(n.pitch for n in c.notes) <= 12
        )


def test_the_ik_plays_its_own_chords(tmp_path, mel):
    perf = uniform(melody_score(mel), 0.9, lead_in_s=0.5)
    m = run_duet(mel, EventSource(perf.events), tmp_path, system=_system(), policy="ik",
                 perf_time=perf.perf_time).metrics  # fmt: skip
    assert m["policy"] == "ik" and m["n_robot_onsets"] > 0
    assert m["n_chords_sounded"] >= m["n_chords"] // 3 and m["key_press_f1"] > 0.3


def _write_melody(mel: Melody, path: Path) -> Path:
    notes = [Note(int(p), float(a) * 0.5, float(b) * 0.5) for p, a, b in mel.notes]
    to_mido(notes, title="constructed").save(path)
    return path


def test_duet_cli_on_a_midi_melody_writes_its_files(tmp_path, mel):
    melody = _write_melody(mel, tmp_path / "melody.mid")
    write_performance(synthesize(melody_score(mel), 1).events, tmp_path / "perf.mid")
    out = tmp_path / "out"
    args = ["duet", "--melody", str(melody), "--performance", str(tmp_path / "perf.mid"), "--out", str(out)]
    res = CliRunner().invoke(app, args + ["--policy", "oracle", "--model", "rule", "--audio"])
    assert res.exit_code == 0, res.output
    m = json.loads((out / "metrics.json").read_text())
    for k in (
        "tg_median_ms",
        "tg_p90_ms",
        "late_pct",
        "key_press_f1",
        "within_100ms_pct",
        "plan_ms_per_bar_median",
    ):
        assert k in m
    chords = json.loads((out / "chords.json").read_text())["chords"]
    assert len(chords) == m["n_chords"] and all(c["pitches"] for c in chords)
    tracks = mido.MidiFile(out / "duet.mid").tracks
    assert (
        sum(msg.type == "note_on" for t in tracks for msg in t)
        == len(synthesize(melody_score(mel), 1).events) + m["n_robot_onsets"]
    )
    assert (out / "duet.wav").stat().st_size > 1000


def test_duet_cli_on_a_held_out_chorale(tmp_path):
    import music21

    from pianoverse.harmony.corpus import split_of, tune_of
    from pianoverse.harmony.melody import load_melody

    path = Path(music21.__file__).parent / "corpus" / "bach" / "bwv113.8.mxl"
    mel = load_melody(path)
    assert split_of(tune_of(mel)) == "test"  # held out from the chord models' training
    write_performance(synthesize(melody_score(mel), 0).events, tmp_path / "perf.mid")
    res = CliRunner().invoke(app, ["duet", "--melody", str(path), "--performance", str(tmp_path / "perf.mid"),
                                   "--out", str(tmp_path / "out"), "--policy", "oracle"])  # fmt: skip
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["bars"] == mel.n_bars and m["n_chords_sounded"] > 0.8 * m["n_chords"]


def test_duet_cli_bad_input(tmp_path):
    bad = tmp_path / "melody.mid"
    bad.write_bytes(b"not midi")
    res = CliRunner().invoke(
        app, ["duet", "--melody", str(bad), "--performance", str(bad), "--out", str(tmp_path)]
    )
    assert res.exit_code == 2 and str(bad) in res.output
    res = CliRunner().invoke(app, ["duet", "--melody", str(bad), "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--performance" in res.output


def test_live_duet_is_the_file_path_in_real_time(tmp_path, mel):
    perf = uniform(melody_score(mel), 1.0, lead_in_s=0.3)
    n = int(perf.events[-1].perf_s / DT) + 40
    kw = {"system": TriadRule(GIVEN_MELODY), "policy": "oracle", "perf_time": perf.perf_time, "n_steps": n}
    file_run = run_duet(mel, EventSource(perf.events), tmp_path / "file", **kw)
    clock = FakeClock()
    source = PortSource(ClockedPort(perf.events, clock), clock=clock, threaded=False)
    source.start()
    live_run = run_duet(mel, source, tmp_path / "live", realtime=True, clock=clock, sleep=clock.sleep, **kw)
    assert [e.pitch for e in live_run.result.solo_events] == [e.pitch for e in perf.events]
    assert _chords(live_run, BARS) == _chords(file_run, BARS)
    # a live note is timed when the loop polls it: at most one control step later than the file says
    assert abs(live_run.metrics["tg_median_ms"] - file_run.metrics["tg_median_ms"]) <= DT * 1000 + 1
