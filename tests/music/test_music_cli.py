"""The ``pianoverse songs`` contract: list --json, show, export, import (good and bad files)."""

from __future__ import annotations

import json

import mido
import pytest
from typer.testing import CliRunner

from pianoverse.cli import app
from pianoverse.music import DEMO_SEGMENTS, load_midi, segment_id

REQUIRED = {"id", "source", "title", "start_s", "duration_s", "n_notes", "split", "licence"}


@pytest.fixture()
def runner(tmp_path, monkeypatch):
    monkeypatch.setenv("PIANOVERSE_HOME", str(tmp_path / "home"))
    return CliRunner()


def write_song(path, base: int = 60, seconds: int = 30):
    """A two-hand MIDI file: a right-hand line over left-hand fifths, 4 notes a second."""
    mf = mido.MidiFile(type=1, ticks_per_beat=480)
    tr = mido.MidiTrack()
    mf.tracks.append(tr)
    for i in range(seconds * 4):
        p = base + (i % 8)
        tr += [
            mido.Message("note_on", note=p, velocity=70, time=0),
            mido.Message("note_on", note=p - 24, velocity=60, time=0),
        ]
        tr += [mido.Message("note_off", note=p, time=240), mido.Message("note_off", note=p - 24, time=0)]
    mf.save(str(path))
    return path


def test_list_json_contract(runner):
    res = runner.invoke(app, ["songs", "list", "--source", "robopianist", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert isinstance(rows, list) and len(rows) == 9  # 8 pieces; NocturneRousseau is two 550-step windows
    for r in rows:
        assert REQUIRED <= set(r)
        assert r["source"] == "robopianist" and r["split"] == "in" and r["licence"]
    assert {r["id"] for r in rows} >= set(DEMO_SEGMENTS)
    res = runner.invoke(app, ["songs", "list", "--source", "robopianist", "--split", "ood", "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout) == []
    res = runner.invoke(app, ["songs", "list", "--source", "robopianist"])  # the table form
    assert res.exit_code == 0 and "9 segment(s)" in res.stdout
    assert runner.invoke(app, ["songs", "list", "--split", "sideways"]).exit_code == 2


def test_show_and_export(runner, tmp_path):
    sid = DEMO_SEGMENTS[0]
    res = runner.invoke(app, ["songs", "show", sid])
    assert res.exit_code == 0 and sid in res.stdout and "C major scale" in res.stdout
    out = tmp_path / "out" / "scale.mid"
    res = runner.invoke(app, ["songs", "export", sid, "--out", str(out)])
    assert res.exit_code == 0, res.output
    back = load_midi(out)
    assert segment_id(back.notes, back.sustain) == sid


def test_unknown_id_is_one_clear_line(runner, tmp_path):
    # --no-build: with no music21 cache in this fresh home, an unknown id would otherwise build it.
    res = runner.invoke(
        app, ["songs", "export", "seg-000000000000", "--out", str(tmp_path / "x.mid"), "--no-build"]
    )
    assert res.exit_code == 2  # bad input
    assert "unknown segment id 'seg-000000000000'" in res.stderr and "pianoverse songs list" in res.stderr
    assert "Traceback" not in res.output


def test_import_mix_of_good_and_bad_files(runner, tmp_path):
    src = tmp_path / "midi"
    (src / "sub").mkdir(parents=True)
    write_song(src / "good1.mid", 60)
    write_song(src / "sub" / "good2.MID", 64)
    (src / "empty.mid").write_bytes(b"")
    (src / "notes.txt").write_text("ignored: not a MIDI suffix inside a folder")
    (src / "fake.mid").write_text("hello")
    (src / "cut.mid").write_bytes((src / "good1.mid").read_bytes()[:200])
    explicit_bad = tmp_path / "readme.txt"
    explicit_bad.write_text("not midi")
    into = tmp_path / "cat"
    res = runner.invoke(app, ["songs", "import", str(src), str(explicit_bad), "--into", str(into)])
    assert res.exit_code == 1
    bad_lines = [ln for ln in res.stderr.splitlines() if ln.startswith("rejected ")]
    assert len(bad_lines) == 4
    for name, why in [("empty.mid", "empty file"), ("fake.mid", "not a MIDI file"), ("cut.mid", "truncated"),
                      ("readme.txt", "not a MIDI file")]:  # fmt: skip
        assert any(name in ln and why in ln for ln in bad_lines), (name, bad_lines)
    assert "Traceback" not in res.output
    assert "imported 2 file(s)" in res.stdout

    res = runner.invoke(app, ["songs", "list", "--source", "user", "--user-dir", str(into), "--json"])
    rows = json.loads(res.stdout)
    assert {r["source"] for r in rows} == {"user"} and len({r["song_id"] for r in rows}) == 2
    assert all(REQUIRED <= set(r) and "licence unknown" in r["licence"] for r in rows)
    assert len(list((into / "midi").glob("*.mid"))) == 2

    # A later import with only bad files changes nothing; a good one adds to what is there.
    assert runner.invoke(app, ["songs", "import", str(src / "fake.mid"), "--into", str(into)]).exit_code == 1
    write_song(tmp_path / "good3.mid", 55)
    res = runner.invoke(app, ["songs", "import", str(tmp_path / "good3.mid"), "--into", str(into)])
    assert res.exit_code == 0, res.output
    rows = json.loads(
        runner.invoke(app, ["songs", "list", "--source", "user", "--user-dir", str(into), "--json"]).stdout
    )
    assert len({r["song_id"] for r in rows}) == 3
    # Import is idempotent: the same file again replaces its own segments.
    res = runner.invoke(app, ["songs", "import", str(tmp_path / "good3.mid"), "--into", str(into)])
    rows2 = json.loads(
        runner.invoke(app, ["songs", "list", "--source", "user", "--user-dir", str(into), "--json"]).stdout
    )
    assert sorted(r["id"] for r in rows2) == sorted(r["id"] for r in rows)
    # show / export find user segments too.
    assert runner.invoke(app, ["songs", "show", rows[0]["id"], "--user-dir", str(into)]).exit_code == 0


def test_import_default_dir_and_load_segment(runner, tmp_path, monkeypatch):
    from pianoverse.music import load_segment

    write_song(tmp_path / "mine.mid", 62)
    res = runner.invoke(app, ["songs", "import", str(tmp_path / "mine.mid")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "home" / "user" / "index.json").exists()
    rows = json.loads(runner.invoke(app, ["songs", "list", "--source", "user", "--json"]).stdout)
    seg = load_segment(rows[0]["id"])  # robopianist first, then (no music21 cache) the user catalogue
    assert seg.source == "user" and seg.n_notes == rows[0]["n_notes"]


def test_import_nothing_found(runner, tmp_path):
    (tmp_path / "empty_dir").mkdir()
    res = runner.invoke(app, ["songs", "import", str(tmp_path / "empty_dir")])
    assert res.exit_code == 1 and "no MIDI files" in res.stderr
