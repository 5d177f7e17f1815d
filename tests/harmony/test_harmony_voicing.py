"""Voicings one hand can play: within the IK's reach, below the melody, near the previous voicing; block and
broken styles; the constants are robopianist's and the IK's."""

from __future__ import annotations

import itertools

import pytest

from pianoverse.harmony.labels import N_FULL, full_id
from pianoverse.harmony.voicing import (
    LOWEST_PITCH,
    RELEASE_S,
    VOICING_SPAN_M,
    WHITE_KEY_PITCH_M,
    Voicing,
    choose_voicing,
    chord_pitch_classes,
    key_x,
    realise,
    span_m,
    voice,
)


def test_the_constants_are_the_simulators_and_the_iks():
    from robopianist.models.piano import piano_constants as pc

    from pianoverse.control import schedule

    assert WHITE_KEY_PITCH_M == pytest.approx(pc.WHITE_KEY_WIDTH + pc.SPACING_BETWEEN_WHITE_KEYS)
    assert VOICING_SPAN_M == pytest.approx(schedule.REACH) and VOICING_SPAN_M <= schedule.SPAN
    assert key_x(72) - key_x(60) == pytest.approx(7 * WHITE_KEY_PITCH_M)  # an octave: 7 white-key steps
    assert key_x(61) - key_x(60) == pytest.approx(WHITE_KEY_PITCH_M / 2)  # C#: halfway between C and D


@pytest.mark.parametrize("ceiling", [52, 60, 67, 79])
def test_every_chord_is_voiced_within_reach_and_below_the_melody(ceiling):
    for cls in range(N_FULL):
        v = choose_voicing(cls, ceiling)
        assert v.pitches, (cls, ceiling)
        assert span_m(v.pitches) <= VOICING_SPAN_M + 1e-9
        assert max(v.pitches) < ceiling and min(v.pitches) >= LOWEST_PITCH
        pcs = chord_pitch_classes(cls)
        got = {p % 12 for p in v.pitches}
        assert got <= set(pcs) and {pcs[0], pcs[1]} <= got  # root and third always
        if len(pcs) == 4:
            assert pcs[3] in got  # a seventh chord keeps its seventh
        assert len(got) == len(v.pitches)  # close position: no doubling


def test_a_melody_in_the_bass_gets_no_harmony():
    assert choose_voicing(full_id(0, "maj"), ceiling=LOWEST_PITCH + 2).pitches == ()


def test_the_next_voicing_stays_near_the_previous():
    progression = [
        full_id(r, q) for r, q in [(0, "maj"), (5, "maj"), (7, "7"), (0, "maj"), (9, "min"), (2, "min")]
    ]
    previous = None
    for cls in progression:
        v = choose_voicing(cls, 67, previous)
        if previous is not None:
            # Each note moves at most a few semitones on average, and the hand's centre barely shifts.
            moves = sum(min(abs(p - q) for q in previous.pitches) for p in v.pitches) / len(v.pitches)
            assert moves <= 3.0, (previous, v)
            assert abs(sum(v.pitches) / len(v.pitches) - sum(previous.pitches) / len(previous.pitches)) <= 5
        previous = v


def test_a_voicing_avoids_a_semitone_against_the_melody_when_it_can():
    g = full_id(7, "maj")
    assert 2 in {p % 12 for p in choose_voicing(g, 72).pitches}  # G major in full: G B D
    # A C# in the melody clashes with D: the voicing leaves the fifth out (root and third stay).
    assert {p % 12 for p in choose_voicing(g, 72, avoid=frozenset({1})).pitches} == {7, 11}


def test_block_and_broken_styles():
    v = Voicing((48, 52, 55))
    block = realise(v, 1.0, 2.0, "block")
    assert sorted(n.pitch for n in block) == [48, 52, 55]
    assert all(n.onset_s == 1.0 and n.offset_s == pytest.approx(2.0 - RELEASE_S) for n in block)
    broken = realise(v, 1.0, 2.0, "broken", beat_s=0.5)  # two beats in half beats: an Alberti figure
    assert [n.pitch for n in broken] == [48, 55, 52, 55]
    assert [n.onset_s for n in broken] == [1.0, 1.25, 1.5, 1.75]
    assert all(b.onset_s >= a.offset_s - 1e-9 for a, b in itertools.pairwise(broken))
    with pytest.raises(ValueError, match="style"):
        realise(v, 0.0, 1.0, "arpeggio")


def test_voice_returns_notes_and_the_voicing_chosen():
    notes, v = voice(full_id(2, "min"), 0.0, 0.5, ceiling=69, style="block", velocity=50)
    assert [n.pitch for n in notes] == list(v.pitches) and all(n.velocity == 50 for n in notes)
    assert {p % 12 for p in v.pitches} == {2, 5, 9}
