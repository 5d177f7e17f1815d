"""Melody + chord pairs from the Bach chorales of the music21 corpus, split by tune, built once and cached.

**What a piece holds.** ``corpus.chorales.Iterator()`` lists 371 chorales (Riemenschneider's numbering), 350
distinct files; each file is one piece. The melody is the first part (the soprano; see
:mod:`pianoverse.harmony.melody` for the beat grid). The chords are music21's: ``chordify()`` stacks all parts
into a chord at every change of any voice, and each beat takes the chord sounding at its onset, labelled with
:func:`pianoverse.harmony.labels.label_chord` in the key of the whole score (``analyze('key')`` over all four
voices). Where music21 calls that chord ``other`` (a suspension on the beat, a bare fifth), the next chord within
the same beat with a quality is used (the suspension's resolution); a beat with none stays unlabelled (``-1``)
and is left out of training and of every accuracy. Other corpus works are not included: the Monteverdi
madrigals (the only other pieces with Roman-numeral analyses) are five-voice modal polyphony, another task.

**Ids and splits** (the catalogue's discipline, :mod:`pianoverse.music.splits`): ``source_id`` is the catalogue's
song id (``music21:bach/bwv269.mxl``); a piece's ``id`` is ``hp-`` + SHA-256 of its melody, beat grid and labels,
so it names exactly this content. Bach set many tunes more than once, so the split is by **tune**: pieces whose
melodies start with the same 16 beat-to-beat intervals share a tune (``tune`` = a hash of those intervals), and
a tune's split is a pure function of it: ``test`` when the first 32 bits of SHA-256(``pianoverse-harmony-split-
v1:`` + tune) fall below :data:`TEST_FRACTION`, else ``val`` under :data:`VAL_FRACTION` with the salt
``pianoverse-harmony-val-v1:``, else ``train``. No tune of a held-out piece is ever trained on.

**Augmentation** (train only): :func:`augment` adds each piece transposed to all 12 keys (-5..+6 semitones,
the register kept near the original).

**Cache**: ``$PIANOVERSE_HOME/harmony/chorales-<key>.json.gz`` (written with :mod:`pianoverse.atomic`), ``key``
hashing :data:`HARMONY_DATA_VERSION`, the split version and the music21 version. Parsing takes a few minutes on
one core; a rich progress bar shows it and each parsed piece is kept under ``<cache>.partial/`` so an interrupted
build resumes. **Licence**: every piece carries the music21 corpus licence (:data:`pianoverse.music.corpus.
MUSIC21_LICENCE`), non-commercial research use.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import shutil
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_write_bytes, atomic_write_json
from pianoverse.harmony.labels import ChordLabel, label_chord
from pianoverse.harmony.melody import EPS, Melody, estimate_key, melody_from_score

HARMONY_DATA_VERSION = "1"
SPLIT_VERSION = "v1"
TEST_FRACTION = 0.2
VAL_FRACTION = 0.1
TRAIN, VAL, TEST = "train", "val", "test"
TUNE_INTERVALS = 16  # beat-to-beat intervals that identify a tune
SHIFTS = tuple(range(-5, 7))  # the 12 keys of the augmentation (0 = the original)


@dataclass
class Piece:
    """A melody with the composer's chord on each beat (``chord_full`` / ``chord_degree``: -1 = unlabelled)."""

    melody: Melody
    chord_full: np.ndarray
    chord_degree: np.ndarray
    figures: list[str]
    id: str
    source_id: str
    title: str
    tune: str
    split: str
    licence: str
    melody_key: tuple[int, str]  # the key estimated from the melody alone (reported, never trained on)

    def transposed(self, semitones: int) -> Piece:
        """The piece moved by ``semitones``: melody, chord roots and key (degrees and figures unchanged)."""
        from pianoverse.harmony.labels import N_QUALITIES

        notes = self.melody.notes.copy()
        notes[:, 0] += semitones
        mel = replace(self.melody, notes=notes, tonic=(self.melody.tonic + semitones) % 12)
        full = np.where(self.chord_full >= 0,
                        ((self.chord_full // N_QUALITIES + semitones) % 12) * N_QUALITIES + self.chord_full % N_QUALITIES,
                        -1)  # fmt: skip
        return replace(self, melody=mel, chord_full=full, melody_key=((self.melody_key[0] + semitones) % 12,
                                                                       self.melody_key[1]))  # fmt: skip


# --------------------------------------------------------------------------- labels of one score


def beat_labels(score: Any, melody: Melody, key: Any) -> list[ChordLabel | None]:
    """The chord on each beat of ``melody``'s grid, from ``score.chordify()`` (see the module doc)."""
    chordified = score.chordify()
    chords = []
    for c in chordified.recurse().getElementsByClass("Chord"):
        on = float(c.getOffsetInHierarchy(chordified))
        chords.append((on, on + float(c.duration.quarterLength), c))
    chords.sort(key=lambda x: x[0])
    out: list[ChordLabel | None] = []
    j = 0
    for t, d in zip(melody.beat_onset_q, melody.beat_dur_q, strict=True):
        while j + 1 < len(chords) and chords[j][1] <= t + EPS:
            j += 1
        label = None
        k = j
        while label is None and k < len(chords) and chords[k][0] < t + d - EPS:
            if chords[k][1] > t + EPS:
                label = label_chord(chords[k][2], key)
            k += 1
        out.append(label)
    return out


def tune_of(melody: Melody) -> str:
    """The tune id: a hash of the first beat-to-beat intervals of the melody (transposition-free)."""
    pitches = []
    for t in melody.beat_onset_q:
        sounding = melody.notes[(melody.notes[:, 1] <= t + EPS) & (melody.notes[:, 2] > t + EPS)]
        if len(sounding):
            pitches.append(int(sounding[0, 0]))
    steps = np.diff(pitches)[:TUNE_INTERVALS].tolist()
    return "tune-" + hashlib.sha256(json.dumps(steps).encode()).hexdigest()[:12]


def _u32(text: str) -> int:
    return int(hashlib.sha256(text.encode()).hexdigest()[:8], 16)


def split_of(tune: str) -> str:
    """``train`` / ``val`` / ``test`` of a tune (deterministic, machine-independent; see the module doc)."""
    if _u32(f"pianoverse-harmony-split-{SPLIT_VERSION}:{tune}") < TEST_FRACTION * 2**32:
        return TEST
    if _u32(f"pianoverse-harmony-val-{SPLIT_VERSION}:{tune}") < VAL_FRACTION * 2**32:
        return VAL
    return TRAIN


def piece_id(melody: Melody, full: np.ndarray) -> str:
    """``hp-`` + a hash of the content: melody notes, beat grid and chord labels."""
    blob = json.dumps([np.round(melody.notes, 4).tolist(), np.round(melody.beat_onset_q, 4).tolist(),
                       melody.beat_bar.tolist(), full.tolist(), melody.tonic, melody.mode])  # fmt: skip
    return "hp-" + hashlib.sha256(blob.encode()).hexdigest()[:12]


def piece_from_score(score: Any, source_id: str, title: str = "", licence: str = "") -> Piece:
    """One chorale (a parsed music21 score, soprano first) as a :class:`Piece`."""
    k = score.analyze("key")
    mel = melody_from_score(score, part=0, key=(int(k.tonic.pitchClass), str(k.mode)), title=title)
    labels = beat_labels(score, mel, k)
    full = np.asarray([lab.full_id if lab else -1 for lab in labels], dtype=int)
    degree = np.asarray([lab.degree_id if lab else -1 for lab in labels], dtype=int)
    figures = [lab.figure if lab else "" for lab in labels]
    tune = tune_of(mel)
    return Piece(mel, full, degree, figures, piece_id(mel, full), source_id, title, tune, split_of(tune),
                 licence, estimate_key(score.parts[0]))  # fmt: skip


# --------------------------------------------------------------------------- (de)serialising


def piece_to_dict(p: Piece) -> dict[str, Any]:
    m = p.melody
    return {
        "id": p.id, "source_id": p.source_id, "title": p.title, "tune": p.tune, "split": p.split,
        "licence": p.licence, "melody_key": list(p.melody_key), "tonic": m.tonic, "mode": m.mode,
        "beats_per_bar": m.beats_per_bar, "tempo": [list(x) for x in m.tempo], "notes": m.notes.tolist(),
        "beat_onset_q": m.beat_onset_q.tolist(), "beat_dur_q": m.beat_dur_q.tolist(),
        "beat_bar": m.beat_bar.tolist(), "beat_pos": m.beat_pos.tolist(), "chord_full": p.chord_full.tolist(),
        "chord_degree": p.chord_degree.tolist(), "figures": p.figures,
    }  # fmt: skip


def piece_from_dict(d: dict[str, Any]) -> Piece:
    mel = Melody(np.asarray(d["notes"], float).reshape(-1, 3), np.asarray(d["beat_onset_q"], float),
                 np.asarray(d["beat_dur_q"], float), np.asarray(d["beat_bar"], int),
                 np.asarray(d["beat_pos"], int), int(d["beats_per_bar"]), int(d["tonic"]), d["mode"],
                 [tuple(x) for x in d["tempo"]], d["title"])  # fmt: skip
    return Piece(mel, np.asarray(d["chord_full"], int), np.asarray(d["chord_degree"], int), list(d["figures"]),
                 d["id"], d["source_id"], d["title"], d["tune"], d["split"], d["licence"],
                 (int(d["melody_key"][0]), d["melody_key"][1]))  # fmt: skip


# --------------------------------------------------------------------------- building and caching


def chorale_names() -> list[str]:
    """The distinct chorale files of ``corpus.chorales.Iterator()``, sorted (``bach/bwv269``, ...)."""
    from music21 import corpus

    return sorted(set(corpus.chorales.Iterator(returnType="filename")))


def build_one(name: str) -> dict[str, Any] | None:
    """Parse one chorale by corpus name; its piece as a dict, or None where it has no labelled beat."""
    import warnings

    from music21 import converter, corpus

    from pianoverse.music.corpus import Work, corpus_root, licence_for

    warnings.filterwarnings("ignore")
    found = corpus.getWork(name)
    path = Path(str(found[0] if isinstance(found, list) else found))  # the file corpus.parse(name) reads
    rel = path.relative_to(corpus_root()).as_posix()
    score = converter.parse(str(path))
    md = score.metadata
    title = (md.title if md is not None and md.title else "") or path.stem
    rights = str(md.copyright) if md is not None and md.copyright else ""
    work = Work(rel, "bach")
    piece = piece_from_score(score, work.song_id, title, licence_for(work, rights))
    if not (piece.chord_full >= 0).any():
        return None
    return piece_to_dict(piece)


def cache_path() -> Path:
    from pianoverse.music._io import pianoverse_home
    from pianoverse.music.corpus import music21_version

    spec = {"data": HARMONY_DATA_VERSION, "split": SPLIT_VERSION, "music21": music21_version()}
    key = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:12]
    return pianoverse_home() / "harmony" / f"chorales-{key}.json.gz"


def build_chorales(names: Sequence[str] | None = None, progress: bool | None = None,
                   resume_dir: Path | None = None) -> list[Piece]:  # fmt: skip
    """Parse the chorales (or ``names``), one after another; each parsed piece is kept in ``resume_dir``."""
    from rich.console import Console
    from rich.progress import track

    names = list(names) if names is not None else chorale_names()
    progress = sys.stderr.isatty() if progress is None else progress
    out: list[Piece] = []
    steps = track(enumerate(names), "harmony: Bach chorales", total=len(names), disable=not progress,
                  console=Console(stderr=True))  # fmt: skip
    for i, name in steps:
        done = resume_dir / f"{i:04d}.json" if resume_dir is not None else None
        if done is not None and done.is_file():
            d = json.loads(done.read_text())
        else:
            d = {"name": name, "piece": build_one(name)}
            if done is not None:
                atomic_write_json(done, d, indent=0)
        if d["piece"] is not None and d["name"] == name:
            out.append(piece_from_dict(d["piece"]))
    return _dedupe(out)


def _dedupe(pieces: Iterable[Piece]) -> list[Piece]:
    seen: set[str] = set()
    out = []
    for p in pieces:
        if p.id not in seen:
            seen.add(p.id)
            out.append(p)
    return out


_MEMO: dict[Path, list[Piece]] = {}


def load_chorales(rebuild: bool = False, progress: bool | None = None) -> list[Piece]:
    """Every chorale piece, from the cache or built (then cached); see the module doc."""
    path = cache_path()
    if not rebuild and path in _MEMO:
        return _MEMO[path]
    if not rebuild and path.is_file():
        pieces = [piece_from_dict(d) for d in json.loads(gzip.decompress(path.read_bytes()))["pieces"]]
    else:
        partial = path.with_name(path.name + ".partial")
        if rebuild:
            shutil.rmtree(partial, ignore_errors=True)
        pieces = build_chorales(progress=progress, resume_dir=partial)
        blob = {"version": HARMONY_DATA_VERSION, "pieces": [piece_to_dict(p) for p in pieces]}
        atomic_write_bytes(path, gzip.compress(json.dumps(blob).encode()))
        shutil.rmtree(partial, ignore_errors=True)
    _MEMO[path] = pieces
    return pieces


def by_split(pieces: Sequence[Piece], split: str) -> list[Piece]:
    return [p for p in pieces if p.split == split]


def augment(pieces: Sequence[Piece], shifts: Sequence[int] = SHIFTS) -> list[Piece]:
    """Every piece in every key of ``shifts`` (the training set's augmentation; never the held-out set)."""
    return [p if s == 0 else p.transposed(s) for p in pieces for s in shifts]


def summary(pieces: Sequence[Piece]) -> dict[str, Any]:
    """Counts per split, labelled share, tunes, and how often the melody-only key matches the score's."""
    beats = sum(p.melody.n_beats for p in pieces)
    labelled = sum(int((p.chord_full >= 0).sum()) for p in pieces)
    key_ok = sum((p.melody_key[0], p.melody_key[1]) == (p.melody.tonic, p.melody.mode) for p in pieces)
    return {
        "pieces": len(pieces), "tunes": len({p.tune for p in pieces}), "beats": beats,
        "labelled_share": round(labelled / max(beats, 1), 4),
        "splits": {s: len(by_split(pieces, s)) for s in (TRAIN, VAL, TEST)},
        "melody_key_matches_score_key": round(key_ok / max(len(pieces), 1), 4),
    }  # fmt: skip
