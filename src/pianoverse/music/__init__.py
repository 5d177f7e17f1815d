"""Songs for the piano env: MIDI files and the music21 corpus cut into segments with stable ids.

    from pianoverse.music import load_segment, catalog, DEMO_SEGMENTS
    seg = load_segment(DEMO_SEGMENTS[0])          # robopianist's two-hand C major scale, < 1 s
    midi = seg.to_midi_file()                     # robopianist MidiFile, for its tasks
    roll = seg.goal_roll(fps=20)                  # (T, 89) goal: 88 keys + sustain
    cat = catalog()                               # robopianist + music21 (built once, then cached)
    train = cat.select("train-12"); ood = cat.select("ood-100")
    select("train-12,robopianist/debug,my.mid")  # song ids: the one selector of every command and config

Modules: ``notes`` (canonical form, converters), ``midi`` (mido reader, :class:`MidiError`),
``hands`` (two-hand check), ``segments`` (cutting, ids), ``corpus`` (music21 reducer, licences),
``builtin`` (robopianist's pieces), ``splits`` (in/OOD, named subsets), ``catalog`` (cache, user
catalogue, lookup), ``selector`` (:func:`select`: a selector string -> song ids).
"""

from pianoverse.music.catalog import Catalog, UnknownSegmentError, UserCatalogue, catalog, load_segment
from pianoverse.music.hands import HandCheck, check_hands
from pianoverse.music.midi import MidiError, load_midi, write_midi
from pianoverse.music.notes import Note, NoteList, Song, goal_roll
from pianoverse.music.segments import Segment, SegmentConfig, cut_song, segment_id
from pianoverse.music.selector import SelectionError, select, select_groups
from pianoverse.music.splits import SUBSETS, song_split

# robopianist's easiest pieces, as segment ids (content hashes: tests check they still match the pieces).
DEMO_SEGMENTS: tuple[str, ...] = (
    "seg-e601d6377f0d",  # CMajorScaleTwoHands
    "seg-c22d71743e2d",  # TwinkleTwinkleRousseau
    "seg-2958ea084375",  # CMajorChordProgressionTwoHands
)
DEMO_PIECES: tuple[str, ...] = (
    "CMajorScaleTwoHands",
    "TwinkleTwinkleRousseau",
    "CMajorChordProgressionTwoHands",
)

__all__ = [
    "DEMO_PIECES",
    "DEMO_SEGMENTS",
    "SUBSETS",
    "Catalog",
    "HandCheck",
    "MidiError",
    "Note",
    "NoteList",
    "Segment",
    "SelectionError",
    "SegmentConfig",
    "Song",
    "UnknownSegmentError",
    "UserCatalogue",
    "catalog",
    "check_hands",
    "cut_song",
    "goal_roll",
    "load_midi",
    "load_segment",
    "segment_id",
    "select",
    "select_groups",
    "song_split",
    "write_midi",
]
