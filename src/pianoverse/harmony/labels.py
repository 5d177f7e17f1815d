"""Chord labels: the full vocabulary (root pitch class x quality) and Wang et al.'s 7 diatonic triad classes.

Both are read off music21, never guessed from pitch sets here:

* **full vocabulary** (:data:`N_FULL` classes): the chord's root pitch class (``Chord.root()``) times one of
  :data:`QUALITIES`. Sevenths keep their kind (``7`` dominant, ``maj7``, ``min7``, ``hdim7``, ``dim7``, from
  music21's ``isDominantSeventh`` / ``isDiminishedSeventh`` / ``isHalfDiminishedSeventh`` and ``Chord.seventh``);
  a chord without a seventh is ``maj`` / ``min`` / ``dim`` / ``aug`` from ``Chord.quality``. An incomplete triad
  (root and third) takes the quality its third gives, as music21 does. A chord music21 calls ``other`` (a
  suspension, a bare fifth or octave) has no class here: the caller looks for a clearer chord (see
  :mod:`pianoverse.harmony.corpus`).
* **7 triad classes** (Wang, Zhang & Iida, T-RO 2024; docs/references.md §9 cites its timing): the scale degree of the chord's root
  in the key, from ``roman.romanNumeralFromChord(chord, key).scaleDegree``, so I ii iii IV V vi vii in major and
  i ii III iv V VI VII in minor. A seventh chord takes its triad's class (V7 -> V); an altered or applied chord
  takes the degree of its root's letter (V/V = II -> class ii, the Neapolitan bII -> class ii, bVII -> vii).

The 7 diatonic triads of a key (for the rule baseline and for voicing a 7-class prediction) come from music21's
``RomanNumeral`` of :data:`MAJOR_FIGURES` / :data:`MINOR_FIGURES` (minor with the harmonic minor's V and vii).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

PITCH_NAMES = ("C", "C#", "D", "Eb", "E", "F", "F#", "G", "Ab", "A", "Bb", "B")
QUALITIES = ("maj", "min", "dim", "aug", "7", "maj7", "min7", "hdim7", "dim7")
N_QUALITIES = len(QUALITIES)
N_FULL = 12 * N_QUALITIES
N_DEGREES = 7
MAJOR, MINOR = "major", "minor"
MAJOR_FIGURES = ("I", "ii", "iii", "IV", "V", "vi", "viio")
MINOR_FIGURES = ("i", "iio", "III", "iv", "V", "VI", "viio")
DEGREE_NAMES = {MAJOR: MAJOR_FIGURES, MINOR: MINOR_FIGURES}
_TRIAD_QUALITY = {"major": "maj", "minor": "min", "diminished": "dim", "augmented": "aug"}


@dataclass(frozen=True)
class ChordLabel:
    """One chord: root pitch class (0 = C), quality (one of :data:`QUALITIES`), scale degree 1..7 in the key,
    and music21's Roman numeral figure (with inversion), kept for reading the output."""

    root: int
    quality: str
    degree: int
    figure: str

    @property
    def full_id(self) -> int:
        return full_id(self.root, self.quality)

    @property
    def degree_id(self) -> int:
        return self.degree - 1

    @property
    def name(self) -> str:
        return chord_name(self.full_id)

    def transposed(self, semitones: int) -> ChordLabel:
        """The same chord moved by ``semitones`` (degree and figure are relative to the key: unchanged)."""
        return ChordLabel((self.root + semitones) % 12, self.quality, self.degree, self.figure)


def full_id(root: int, quality: str) -> int:
    """The full-vocabulary class of a root pitch class and a quality."""
    return (int(root) % 12) * N_QUALITIES + QUALITIES.index(quality)


def split_full_id(cls: int) -> tuple[int, str]:
    """(root pitch class, quality) of a full-vocabulary class."""
    return int(cls) // N_QUALITIES, QUALITIES[int(cls) % N_QUALITIES]


def chord_name(cls: int) -> str:
    """A readable name: ``G7``, ``F#min``, ``Bbmaj``."""
    root, quality = split_full_id(cls)
    return f"{PITCH_NAMES[root]}{quality}"


def chord_quality(chord: Any) -> str | None:
    """The :data:`QUALITIES` entry of a music21 chord, or None where music21 calls it ``other``."""
    if chord.isDominantSeventh():
        return "7"
    if chord.isDiminishedSeventh():
        return "dim7"
    if chord.isHalfDiminishedSeventh():
        return "hdim7"
    triad = _TRIAD_QUALITY.get(chord.quality)
    if triad is None:
        return None
    if chord.seventh is not None and chord.isSeventh():
        if triad == "maj":
            return "maj7"
        if triad == "min":
            return "min7"
    return triad


def label_chord(chord: Any, key: Any) -> ChordLabel | None:
    """The label of a music21 chord in a music21 key, or None where its quality is ``other``."""
    from music21 import roman

    quality = chord_quality(chord)
    if quality is None:
        return None
    rn = roman.romanNumeralFromChord(chord, key)
    return ChordLabel(int(chord.root().pitchClass), quality, int(rn.scaleDegree), str(rn.figure))


def music21_key(tonic: int, mode: str) -> Any:
    """A music21 ``Key`` from a tonic pitch class and a mode (sharps or flats as music21 spells the tonic)."""
    from music21 import key

    name = PITCH_NAMES[int(tonic) % 12]
    return key.Key(name if mode == MAJOR else name.lower())


@lru_cache(maxsize=48)
def diatonic_triads(tonic: int, mode: str) -> tuple[tuple[int, str, frozenset[int]], ...]:
    """The 7 diatonic triads of a key, in degree order: (root pitch class, quality, pitch-class set)."""
    from music21 import roman

    k = music21_key(tonic, mode)
    out = []
    for fig in DEGREE_NAMES[mode]:
        rn = roman.RomanNumeral(fig, k)
        pcs = frozenset(int(p.pitchClass) for p in rn.pitches)
        out.append((int(rn.root().pitchClass), _TRIAD_QUALITY[rn.quality], pcs))
    return tuple(out)


def key_name(tonic: int, mode: str) -> str:
    """``G major`` / ``b minor`` (music21's spelling convention: lower case for minor)."""
    name = PITCH_NAMES[int(tonic) % 12]
    return f"{name} major" if mode == MAJOR else f"{name.lower()} minor"
