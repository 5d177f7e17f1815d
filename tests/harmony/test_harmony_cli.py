"""``pianoverse harmonize`` on small MIDI and MusicXML melodies: both files written, the MIDI one the env and the
MIDI loader read back; bad input gets one ``error:`` line naming the file."""

from __future__ import annotations

import json
from pathlib import Path

import mido
import pytest
from fixtures.cli import group_app
from typer.testing import CliRunner

# A tune in G major, one quarter a note; the lower notes under beats 1 and 5 make a chord: the top line is kept.
TUNE = [67, 71, 74, 71, 72, 76, 74, 72, 71, 69, 67, 66, 67, 74, 71, 67]


def write_melody(path: Path, pitches=TUNE, bpm: float = 100.0, under: bool = True) -> Path:
    mf = mido.MidiFile(type=1, ticks_per_beat=480)
    tr = mido.MidiTrack()
    mf.tracks.append(tr)
    tr.append(mido.MetaMessage("set_tempo", tempo=mido.bpm2tempo(bpm)))
    tr.append(mido.MetaMessage("time_signature", numerator=4, denominator=4))
    tr.append(mido.MetaMessage("key_signature", key="G"))
    for i, p in enumerate(pitches):
        low = under and i % 4 == 0
        tr.append(mido.Message("note_on", note=p, velocity=80, time=0))
        if low:
            tr.append(mido.Message("note_on", note=p - 7, velocity=60, time=0))
        tr.append(mido.Message("note_off", note=p, velocity=0, time=480))
        if low:
            tr.append(mido.Message("note_off", note=p - 7, velocity=0, time=0))
    mf.save(str(path))
    return path


def harmonize(args: list[str]):
    return CliRunner().invoke(group_app("harmony"), ["harmonize", *args])


@pytest.mark.parametrize("style", ["block", "broken"])
def test_harmonize_a_midi_melody_writes_chords_and_a_playable_midi(tmp_path, style):
    from pianoverse.env.songs import resolve
    from pianoverse.music.midi import load_midi

    mel = write_melody(tmp_path / "tune.mid")
    res = harmonize(
        ["--melody", str(mel), "--out", str(tmp_path / "out"), "--model", "rule", "--style", style]
    )
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "out" / "chords.json").read_text())
    assert doc["key"] == "G major" and doc["bars"] == 4 and doc["style"] == style
    assert doc["tracks"] == {"right": "melody", "left": "harmony"}
    chords = doc["chords"]
    assert chords[0]["chord"] == "Gmaj" and chords[0]["roman"].startswith("I") and chords[0]["degree"] == "I"
    assert all(c["notes"] for c in chords) and chords[0]["start_s"] == 0.0
    assert chords[-1]["end_s"] == pytest.approx(16 * 0.6)  # 16 beats at 100 bpm
    midi = mido.MidiFile(str(tmp_path / "out" / "harmony.mid"))
    names = [m.name for t in midi.tracks for m in t if m.type == "track_name"]
    assert "right" in names and "left" in names
    song = load_midi(tmp_path / "out" / "harmony.mid")
    melody_notes = sorted(n.pitch for n in song.notes if n.pitch >= 66)
    assert melody_notes == sorted(TUNE)  # the top line, not the notes under it
    n_harmony = sum(len(c["notes"]) for c in chords)
    assert len(song.notes) == len(TUNE) + n_harmony
    for c in chords:  # every voiced note lies below the melody note it sounds with
        top = max(n["pitch"] for n in c["notes"])
        assert all(top < p for p in TUNE[int(c["start_q"]) : int(c["end_q"])])
    assert resolve(str(tmp_path / "out" / "harmony.mid")).midi.n_notes == len(song.notes)  # the env's loader


def test_harmonize_a_musicxml_melody_with_the_shipped_model(tmp_path):
    from music21 import converter

    mel = write_melody(tmp_path / "tune.mid", under=False)
    xml = tmp_path / "tune.musicxml"
    converter.parse(str(mel)).write("musicxml", fp=str(xml))
    res = harmonize(["--melody", str(xml), "--out", str(tmp_path / "out"), "--key", "G major"])
    assert res.exit_code == 0, res.output
    assert "shipped" in res.output or "triad rule" in res.output
    doc = json.loads((tmp_path / "out" / "chords.json").read_text())
    assert doc["key"] == "G major" and len(doc["chords"]) >= 4
    assert (tmp_path / "out" / "harmony.mid").stat().st_size > 0


def _one_error_line(res, *needles: str) -> None:
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert "Traceback" not in res.output
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_bad_input_gets_one_error_line(tmp_path):
    out = str(tmp_path / "out")
    _one_error_line(
        harmonize(["--melody", str(tmp_path / "nope.mid"), "--out", out]), "nope.mid", "no such file"
    )
    (tmp_path / "text.mid").write_text("not midi")
    _one_error_line(
        harmonize(["--melody", str(tmp_path / "text.mid"), "--out", out]), "text.mid", "not a MIDI"
    )
    (tmp_path / "tune.txt").write_text("C D E")
    _one_error_line(
        harmonize(["--melody", str(tmp_path / "tune.txt"), "--out", out]), "tune.txt", "not a melody"
    )
    empty = mido.MidiFile(type=1)
    empty.tracks.append(mido.MidiTrack([mido.MetaMessage("set_tempo", tempo=500000)]))
    empty.save(str(tmp_path / "empty.mid"))
    _one_error_line(
        harmonize(["--melody", str(tmp_path / "empty.mid"), "--out", out]), "empty.mid", "empty melody"
    )
    (tmp_path / "broken.musicxml").write_text("<score-partwise><part")
    _one_error_line(
        harmonize(["--melody", str(tmp_path / "broken.musicxml"), "--out", out]), "broken.musicxml"
    )
    mel = str(write_melody(tmp_path / "ok.mid"))
    _one_error_line(harmonize(["--melody", mel, "--out", out, "--style", "waltz"]), "--style")
    _one_error_line(harmonize(["--melody", mel, "--out", out, "--key", "H major"]), "--key")
    _one_error_line(harmonize(["--melody", mel, "--out", out, "--model", str(tmp_path / "none")]), "none")
    assert not (tmp_path / "out").exists()  # nothing half-written
