"""Segment ids, cutting songs into segments, and the two-hand playability check."""

from __future__ import annotations

import hashlib

import pytest

from pianoverse.music import Note, SegmentConfig, Song, check_hands, cut_song, segment_id
from pianoverse.music.notes import resolve_notes


def scale_song(seconds: float = 70.0, lead_in: float = 3.0, step: float = 0.25) -> Song:
    """Two hands in contrary motion within an octave each, an eighth note at a time."""
    rh, lh = [72, 74, 76, 77, 79, 77, 76, 74], [48, 47, 45, 43, 41, 43, 45, 47]
    notes = []
    t, i = lead_in, 0
    while t < lead_in + seconds - 1e-9:
        notes += [Note(rh[i % 8], t, t + step), Note(lh[i % 8], t, t + step)]
        t += step
        i += 1
    return Song(notes=resolve_notes(notes), title="scales", song_id="test:scales", source="test")


def independent_check(seg, max_keys=5, max_span=14):
    """Re-check a segment's recorded hands from scratch: at each onset, per hand, keys and span."""
    notes, hands = seg.notes, seg.hands
    for t in sorted({n.onset_s for n in notes}):
        for hand in ("left", "right"):
            keys = [
                n.pitch
                for n, h in zip(notes, hands, strict=True)
                if h == hand and n.onset_s <= t < n.offset_s
            ]
            assert len(keys) <= max_keys
            if keys:
                assert max(keys) - min(keys) <= max_span
        lefts = [
            n.pitch for n, h in zip(notes, hands, strict=True) if h == "left" and n.onset_s <= t < n.offset_s
        ]
        rights = [
            n.pitch for n, h in zip(notes, hands, strict=True) if h == "right" and n.onset_s <= t < n.offset_s
        ]
        if lefts and rights:
            assert max(lefts) < min(rights)  # no crossed hands


# --------------------------------------------------------------------------- ids


def test_segment_id_is_stable_and_content_derived():
    a = [Note(60, 0.0, 0.5, 80), Note(64, 0.5, 1.0, 80)]
    sid = segment_id(a, [(0.0, 1.0)])
    # The documented recipe, spelled out: SHA-256 of "v1|pitch,on_ms,off_ms;...|on_ms,off_ms;...".
    text = "v1|60,0,500;64,500,1000|0,1000"
    assert sid == "seg-" + hashlib.sha256(text.encode()).hexdigest()[:12] == "seg-55f01af0f1f6"
    assert sid.startswith("seg-") and len(sid) == 16
    assert segment_id(list(reversed(a)), [(0.0, 1.0)]) == sid  # order does not matter
    assert segment_id([n._replace(velocity=20) for n in a], [(0.0, 1.0)]) == sid  # velocity is not part of it
    assert segment_id([n._replace(onset_s=n.onset_s + 0.0002) for n in a], [(0.0, 1.0)]) == sid  # < 0.5 ms
    assert segment_id(a, [(0.0, 1.0)]) != segment_id(a, [])
    assert segment_id([a[0], a[1]._replace(pitch=65)], [(0.0, 1.0)]) != sid
    assert segment_id([a[0], a[1]._replace(onset_s=0.501)], [(0.0, 1.0)]) != sid


def test_cut_ids_match_recomputed_ids():
    segs, _ = cut_song(scale_song(step=0.3))  # a 2.4 s pattern: no two 21.96 s windows hold the same notes
    for s in segs:
        assert s.id == segment_id(s.notes, s.sustain)
    assert len({s.id for s in segs}) == len(segs)


# --------------------------------------------------------------------------- cutting


def test_cut_trims_silence_and_tiles_without_overlap():
    song = scale_song(seconds=70.0, lead_in=3.0, step=0.3)
    cfg = SegmentConfig()
    segs, drops = cut_song(song, cfg)
    # 550 steps after the env's 1.25 stretch: int(T * 1.25 * 20 + 1) <= 550 for T <= 549 / 25 s of score.
    assert cfg.stretch == 1.25 and cfg.length_s == pytest.approx(21.96)
    # 70 s of music: three full 21.96 s windows (each starts on the next onset) and a 3.4 s tail (dropped).
    assert [round(s.start_s, 3) for s in segs] == [3.0, 25.2, 47.4]
    assert [round(s.duration_s, 3) for s in segs] == [21.96, 21.96, 21.96]
    for s in segs:
        assert s.notes[0].onset_s == 0.0  # leading silence trimmed
        assert all(0 <= n.onset_s < n.offset_s <= cfg.length_s for n in s.notes)
        assert s.n_notes == len(s.notes) and s.hands_used == 2
        assert s.stretch == 1.25 and 549 <= s.n_steps <= 550  # the env plays the whole window
        independent_check(s)
    for a, b in zip(segs, segs[1:], strict=False):
        assert a.start_s + a.duration_s <= b.start_s + 1e-9  # no overlap
    assert drops == {"too_short": 1}


def test_tail_too_short_and_too_few_notes_are_counted():
    song = scale_song(seconds=50.0)  # 22 + 22 + 6 s tail
    segs, drops = cut_song(song)
    assert len(segs) == 2 and drops["too_short"] == 1
    sparse = Song(
        notes=resolve_notes([Note(60 + i, 2.0 * i, 2.0 * i + 1.5) for i in range(6)]), song_id="t:sparse"
    )
    segs, drops = cut_song(sparse, SegmentConfig(min_steps=1))
    assert segs == [] and drops["too_few_notes"] == 1


def test_configurable_length():
    segs, _ = cut_song(scale_song(seconds=40.0), SegmentConfig(n_steps=201, min_steps=100, stretch=1.0))
    assert [round(s.duration_s, 3) for s in segs] == [10.0, 10.0, 10.0, 10.0]
    assert [s.n_steps for s in segs] == [201] * 4
    segs, _ = cut_song(scale_song(seconds=40.0), SegmentConfig(n_steps=201, min_steps=100, stretch=2.0))
    assert [round(s.duration_s, 3) for s in segs] == [5.0] * 8 and {s.n_steps for s in segs} == {201}


def test_unplayable_onset_cuts_the_window_and_is_skipped():
    song = scale_song(seconds=60.0, lead_in=0.0)
    cluster = [Note(p, 20.0, 20.5) for p in range(40, 52)]  # 12 keys at once, on top of the scales
    bad = Song(notes=resolve_notes(list(song.notes) + cluster), song_id="t:bad")
    segs, drops = cut_song(bad)
    assert drops["unplayable_too_many_keys"] == 1
    # First window stops before the cluster (20 s >= 10 s, kept); the next starts after it.
    assert round(segs[0].start_s, 3) == 0.0 and segs[0].duration_s <= 20.0
    assert all(not (s.start_s <= 20.0 < s.start_s + s.duration_s) for s in segs)
    assert round(segs[1].start_s, 3) == 20.25
    for s in segs:
        independent_check(s)


# --------------------------------------------------------------------------- hands


def test_two_hands_split_low_and_high():
    notes = [Note(48, 0, 1), Note(52, 0, 1), Note(55, 0, 1), Note(72, 0, 1), Note(76, 0, 1), Note(79, 0, 1)]
    hc = check_hands(notes)
    assert hc.ok and hc.hands == ["left"] * 3 + ["right"] * 3


def test_lone_melody_goes_to_the_right_hand():
    hc = check_hands([Note(72 + i, i * 0.5, i * 0.5 + 0.5) for i in range(5)])
    assert hc.ok and set(hc.hands) == {"right"}


def test_split_is_chosen_per_onset_not_per_voice():
    # Two voices cross: A climbs C3 -> C5 while B falls B4 -> C#3. Assigning by voice would cross
    # the hands; the per-onset split keeps the lower key left at every onset, so each voice changes
    # hands (two keys within reach may share one hand).
    a = [Note(48 + 2 * i, i * 0.5, i * 0.5 + 0.5) for i in range(13)]
    b = [Note(71 - 2 * i, i * 0.5, i * 0.5 + 0.5) for i in range(12)]
    hc = check_hands(a + b)
    assert hc.ok
    ha, hb = hc.hands[:13], hc.hands[13:]
    for i in range(12):
        if ha[i] != hb[i]:  # never crossed: the left hand has the lower key
            assert (ha[i] == "left") == (a[i].pitch < b[i].pitch)
    # Each voice is played by both hands: low part left, high part right.
    assert ha[0] == "left" and ha[-1] == "right" and hb[0] == "right" and hb[-1] == "left"


def test_a_line_too_wide_for_one_position_is_still_playable():
    line = [Note(84 - 2 * i, i * 0.25, i * 0.25 + 0.25) for i in range(25)]  # C6 down to C2
    hc = check_hands(line)
    assert hc.ok and hc.hands[0] == "right" and hc.hands[-1] == "left"


@pytest.mark.parametrize(
    "pitches, reason",
    [
        (list(range(40, 51)), "too_many_keys"),  # 11 keys
        ([36, 55, 74], "span"),  # any cut leaves one hand spanning 19 semitones
        ([30, 31, 32, 33, 34, 35, 60, 61, 62, 63], "span"),  # 6 + 4: the 5/5 cut spans 25 in the right
    ],
)
def test_unplayable_chords(pitches, reason):
    hc = check_hands([Note(p, 1.0, 2.0) for p in pitches])
    assert not hc.ok and hc.reason == reason and hc.fail_time == 1.0


def test_held_keys_stay_in_their_hand():
    # The right hand must take C4..E4 at t=0 (the low E1 leaves no other cut) and holds them.
    # At t=1 a sixth key F#4 comes: every cut that fits five keys a hand would move a held key to
    # the other hand, so the passage is unplayable for that reason.
    held = [Note(60 + i, 0.0, 2.0) for i in range(5)]
    start = held + [Note(28, 0.0, 1.0)]
    hc = check_hands(start + [Note(66, 1.0, 1.5)])
    assert not hc.ok and hc.reason == "held_keys" and hc.fail_time == 1.0
    # Below them it is fine: the left hand takes it.
    hc = check_hands(start + [Note(50, 1.0, 1.5)])
    assert hc.ok and hc.hands[:5] == ["right"] * 5 and hc.hands[5:] == ["left", "left"]
    # And without the E1 the programme looks ahead: the held keys go left, F#4 right.
    hc = check_hands(held + [Note(66, 1.0, 1.5)])
    assert hc.ok and hc.hands == ["left"] * 5 + ["right"]


def test_span_limit_is_configurable():
    notes = [Note(60, 0, 1), Note(76, 0, 1)]  # 16 semitones
    assert check_hands(notes, max_span=14).ok  # two hands, one key each
    assert check_hands(notes + [Note(92, 0, 1)], max_span=14).reason == "span"
    assert check_hands(notes + [Note(92, 0, 1)], max_span=16).ok
