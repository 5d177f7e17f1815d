"""MIDI ingestion (mido): file types, tempo maps, running status, note rules, sustain, bad input."""

from __future__ import annotations

import struct

import mido
import pytest

from pianoverse.music import MidiError, Note, Song, load_midi, segment_id
from pianoverse.music.midi import MAX_FILE_BYTES
from pianoverse.music.notes import resolve_notes


def _save(path, tracks, *, type_=1, tpb=480):
    mf = mido.MidiFile(type=type_, ticks_per_beat=tpb)
    for msgs in tracks:
        tr = mido.MidiTrack()
        tr.extend(msgs)
        mf.tracks.append(tr)
    mf.save(str(path))
    return path


def on(note, t=0, vel=64, ch=0):
    return mido.Message("note_on", note=note, velocity=vel, time=t, channel=ch)


def off(note, t=0, ch=0, kind="note_off"):
    if kind == "vel0":
        return mido.Message("note_on", note=note, velocity=0, time=t, channel=ch)
    return mido.Message("note_off", note=note, velocity=0, time=t, channel=ch)


def tempo(bpm, t=0):
    return mido.MetaMessage("set_tempo", tempo=int(round(60e6 / bpm)), time=t)


def approx_notes(song: Song):
    return [(n.pitch, round(n.onset_s, 6), round(n.offset_s, 6), n.velocity) for n in song.notes]


def test_type0_single_track(tmp_path):
    p = _save(
        tmp_path / "t0.mid", [[tempo(60), on(60, 0, 70), off(60, 480), on(62, 0, 90), off(62, 240)]], type_=0
    )
    song = load_midi(p)
    assert approx_notes(song) == [(60, 0.0, 1.0, 70), (62, 1.0, 1.5, 90)]
    assert song.song_id.startswith("midi:") and song.path == str(p)


def test_type1_tracks_share_one_tempo_map(tmp_path):
    # Track 0 holds the tempo map: 120 bpm, then 60 bpm from beat 2. Notes live in tracks 1 and 2.
    conductor = [tempo(120), tempo(60, 960)]
    rh = [on(72), off(72, 960), on(74), off(74, 480)]  # beats 0-2 @120 (1 s), beat 2-3 @60 (1 s)
    lh = [on(48, 480), off(48, 960)]  # beat 1 (0.5 s) to beat 3 (1.0 + 1.0 = 2.0 s)
    song = load_midi(_save(tmp_path / "t1.mid", [conductor, rh, lh]))
    assert approx_notes(song) == [(72, 0.0, 1.0, 64), (48, 0.5, 2.0, 64), (74, 1.0, 2.0, 64)]


def test_tempo_change_inside_a_note_track(tmp_path):
    # A set_tempo in a non-conductor track applies to every track (type 1: one tempo map).
    a = [on(60), tempo(240, 480), off(60, 480)]  # 0.5 s at 120, then 480 ticks at 240 = 0.25 s
    b = [on(64, 960), off(64, 480)]  # starts at 0.75 s, lasts 0.25 s
    song = load_midi(_save(tmp_path / "tm.mid", [a, b]))
    assert approx_notes(song) == [(60, 0.0, 0.75, 64), (64, 0.75, 1.0, 64)]


def test_running_status_and_velocity_zero_note_off(tmp_path):
    # Hand-made track: one 0x90 status byte, then running status for three more events,
    # two of which are note-ons with velocity 0 (note-offs).
    body = bytes(
        [0x00, 0x90, 60, 100, 0x83, 0x60, 60, 0, 0x00, 62, 80, 0x83, 0x60, 62, 0, 0x00, 0xFF, 0x2F, 0x00]
    )
    data = b"MThd" + struct.pack(">IHHH", 6, 0, 1, 480) + b"MTrk" + struct.pack(">I", len(body)) + body
    p = tmp_path / "rs.mid"
    p.write_bytes(data)
    song = load_midi(p)
    assert approx_notes(song) == [(60, 0.0, 0.5, 100), (62, 0.5, 1.0, 80)]


def test_mido_writes_running_status_and_we_read_it(tmp_path):
    p = _save(tmp_path / "rs2.mid", [[on(60), off(60, 240, kind="vel0"), on(61), off(61, 240, kind="vel0")]])
    raw = p.read_bytes()
    assert raw.count(bytes([0x90])) == 1  # one status byte, the rest ride on running status
    assert approx_notes(load_midi(p)) == [(60, 0.0, 0.25, 64), (61, 0.25, 0.5, 64)]


def test_overlapping_same_pitch_new_onset_ends_previous(tmp_path):
    # on@0, on@0.5 (same pitch, still sounding), off@1.0, off@1.5: two notes, the 2nd off ignored.
    p = _save(tmp_path / "ov.mid", [[on(60), on(60, 480), off(60, 480), off(60, 480)]])
    assert approx_notes(load_midi(p)) == [(60, 0.0, 0.5, 64), (60, 0.5, 1.0, 64)]


def test_unison_across_tracks_keeps_one_key_down():
    # Two voices on one key: the same onset keeps the longer note; a later onset cuts the sounding one.
    notes = resolve_notes([Note(60, 0.0, 2.0), Note(60, 0.0, 1.0), Note(60, 1.5, 3.0)])
    assert [(n.onset_s, n.offset_s) for n in notes] == [(0.0, 1.5), (1.5, 3.0)]


def test_same_pitch_in_two_tracks(tmp_path):
    p = _save(tmp_path / "u.mid", [[on(60), off(60, 960)], [on(60, 0, 90, ch=1), off(60, 480, ch=1)]])
    assert approx_notes(load_midi(p)) == [(60, 0.0, 1.0, 64)]


def test_sustain_pedal_cc64(tmp_path):
    cc = lambda v, t: mido.Message("control_change", control=64, value=v, time=t)  # noqa: E731
    msgs = [on(60), cc(64, 240), cc(100, 240), cc(63, 480), off(60, 0), on(62, 0), cc(127, 240), off(62, 720)]
    song = load_midi(_save(tmp_path / "ped.mid", [msgs]))
    # Down at 0.25 s (64 counts as down), still down at 0.5, up at 1.0 (63), down again at 1.25
    # until the last note ends at 2.0 s (intervals are clipped to the music).
    assert [(round(a, 6), round(b, 6)) for a, b in song.sustain] == [(0.25, 1.0), (1.25, 2.0)]


def test_out_of_range_notes_move_by_octaves(tmp_path):
    p = _save(tmp_path / "r.mid", [[on(10), off(10, 480), on(120), off(120, 480), on(127), off(127, 480)]])
    pitches = [n.pitch for n in load_midi(p).notes]
    assert pitches == [22, 108, 103]  # 10+12, 120-12, 127-24
    assert all(21 <= q <= 108 for q in pitches)


def test_percussion_channel_skipped_and_hanging_note_closed(tmp_path):
    msgs = [on(36, 0, ch=9), off(36, 240, ch=9), on(60, 0), mido.MetaMessage("text", text="end", time=960)]
    song = load_midi(_save(tmp_path / "d.mid", [msgs]))
    assert approx_notes(song) == [(60, 0.25, 1.25, 64)]  # no note-off: ends at the last event


def test_title_from_track_name(tmp_path):
    msgs = [mido.MetaMessage("track_name", name="Étude", time=0), on(60), off(60, 480)]
    assert load_midi(_save(tmp_path / "n.mid", [msgs])).title == "Étude"
    assert load_midi(_save(tmp_path / "plain.mid", [[on(60), off(60, 480)]])).title == "plain"


def test_export_reimport_round_trip(tmp_path):
    song = Song(
        notes=resolve_notes(
            [Note(60, 0.0, 0.5, 70), Note(64, 0.25, 1.1234, 90), Note(60, 0.5, 1.0, 80), Note(30, 1.0, 2.0)]
        ),
        sustain=[(0.1, 0.9)],
        title="rt",
    )
    out = tmp_path / "rt.mid"
    song.write_midi(str(out))
    back = load_midi(out)
    assert [(n.pitch, n.velocity) for n in back.notes] == [(n.pitch, n.velocity) for n in song.notes]
    for a, b in zip(back.notes, song.notes, strict=True):
        assert abs(a.onset_s - b.onset_s) <= 5e-4 and abs(a.offset_s - b.offset_s) <= 5e-4
    assert segment_id(back.notes, back.sustain) == segment_id(song.notes, song.sustain)


# --------------------------------------------------------------------------- bad input


def _good_bytes(tmp_path) -> bytes:
    return _save(
        tmp_path / "g.mid",
        [[on(60 + i % 12, 10) if j == 0 else off(60 + i % 12, 100) for i in range(40) for j in (0, 1)]],
    ).read_bytes()


@pytest.mark.parametrize(
    "name, make, reason",
    [
        ("empty.mid", lambda tp: b"", "empty file"),
        ("text.mid", lambda tp: b"this is not a midi file\n" * 4, "not a MIDI file"),
        ("truncated.mid", lambda tp: _good_bytes(tp)[:-40], "truncated"),
        ("header-only.mid", lambda tp: _good_bytes(tp)[:14], "truncated"),
    ],
)
def test_bad_bytes(tmp_path, name, make, reason):
    p = tmp_path / name
    p.write_bytes(make(tmp_path))
    with pytest.raises(MidiError) as ei:
        load_midi(p)
    msg = str(ei.value)
    assert str(p) in msg and reason in msg
    assert isinstance(ei.value, ValueError) and ei.value.path == str(p)


def test_missing_file(tmp_path):
    with pytest.raises(MidiError, match="no such file"):
        load_midi(tmp_path / "nope.mid")


def test_noteless_file(tmp_path):
    p = _save(tmp_path / "silent.mid", [[tempo(100), mido.MetaMessage("text", text="hi", time=480)]])
    with pytest.raises(MidiError, match=r"silent\.mid: no notes"):
        load_midi(p)


def test_percussion_only_counts_as_noteless(tmp_path):
    p = _save(tmp_path / "drums.mid", [[on(36, 0, ch=9), off(36, 240, ch=9)]])
    with pytest.raises(MidiError, match="no notes"):
        load_midi(p)


@pytest.mark.parametrize("bpm", [2000.0, 4.0])  # MIDI tempo bottoms out at 3.58 bpm
def test_absurd_tempo(tmp_path, bpm):
    p = _save(tmp_path / "fast.mid", [[tempo(bpm), on(60), off(60, 480)]])
    with pytest.raises(MidiError, match=r"fast\.mid: absurd tempo"):
        load_midi(p)


def test_too_many_ticks(tmp_path):
    p = _save(tmp_path / "long.mid", [[on(60), off(60, 10_000_001)]])
    with pytest.raises(MidiError, match="tick limit"):
        load_midi(p)


def test_too_long_in_seconds(tmp_path):
    # 5 bpm is allowed, but 1,000,000 ticks at tpb 96 and 5 bpm is ~35 hours.
    p = _save(tmp_path / "slow.mid", [[tempo(5), on(60), off(60, 1_000_000)]], tpb=96)
    with pytest.raises(MidiError, match="over 3600 s"):
        load_midi(p)


def test_file_over_size_limit(tmp_path):
    p = tmp_path / "huge.mid"
    good = _good_bytes(tmp_path)
    p.write_bytes(good + b"\0" * (MAX_FILE_BYTES + 1 - len(good)))
    with pytest.raises(MidiError, match=r"huge\.mid: file is 5\.0 MiB, over the 5 MiB limit"):
        load_midi(p)
    with pytest.raises(MidiError, match="over the"):
        load_midi(tmp_path / "g.mid", max_bytes=100)


def test_type2_refused(tmp_path):
    p = _save(tmp_path / "t2.mid", [[on(60), off(60, 480)], [on(62), off(62, 480)]], type_=2)
    with pytest.raises(MidiError, match="type 2"):
        load_midi(p)
