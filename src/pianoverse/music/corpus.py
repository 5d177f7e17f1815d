"""The music21 corpus reduced to two-hand piano material, and its licences.

Which works (by corpus folder, see :func:`list_works`):

* **two-hand material**: Bach chorales and settings, the Beethoven / Haydn / Mozart quartets (and
  Mozart's K545), Monteverdi madrigals, Trecento, Josquin and other early polyphony, and the few
  keyboard, song and chamber scores (Joplin, Chopin, the Schumanns, Schoenberg, Schubert, ...).
  All parts are merged into one piano part (a keyboard reduction); where a score has keyboard staves
  next to other parts (a song with piano), only the keyboard staves are used. Whether two hands
  can play it is decided later, window by window (:mod:`pianoverse.music.hands`).
* **one-hand material** (melodies): Essen, Ryan's Mammoth, O'Neill's, Aird's, Nottingham, lead
  sheets. Left out of the default catalogue; ``one_hand=True`` adds it (``hands_used`` = 1).
* **excluded**: Palestrina and any file whose notice says "Rights to all derivative electronic
  formats reserved" (the CCARH / John Miller Humdrum encodings); music21's demo and exercise files;
  roman-numeral analyses (``.rntxt``). Where a work exists in two encodings in one folder
  (``movement1.mxl`` and ``movement1.krn``), only one is used (MusicXML first).

How notes are read — straight from the parsed score, never through music21's MIDI writer (slow,
expands or crashes on repeats): each part is flattened, tied notes are joined, written pitch is
moved to sounding pitch where a part declares a transposition, offsets (quarter notes) become
seconds through the score's metronome marks (120 bpm where a score has none, as music21 assumes),
repeats are not expanded, grace notes (no duration) are dropped, velocity is 80 (scores carry
dynamics, not velocities).

Licences: every segment carries :data:`MUSIC21_LICENCE` (the corpus licence, which allows
non-commercial use and warns of other restrictions) plus the file's own rights notice when it has
one; Essen segments are marked non-commercial.
"""

from __future__ import annotations

import bisect
import signal
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pianoverse.music.notes import Note, Song, resolve_notes

MUSIC21_LICENCE = (
    "music21 corpus (music21/corpus/license.txt): encodings distributed with the permission of the "
    "encoders; some may not be used for commercial uses or have other restrictions. Non-commercial "
    "research use; check the embedded notice before any other use."
)
ESSEN_LICENCE = (
    "Essen folksong database via music21: permission for non-commercial distribution and use only "
    "(music21/corpus/essenFolksong/license.txt)."
)
RESERVED_MARK = "derivative electronic formats reserved"

TWO_HAND = {
    "bach", "beethoven", "haydn", "mozart", "monteverdi", "trecento", "josquin", "ciconia", "luca",
    "lusitano", "joplin", "chopin", "schumann_robert", "schumann_clara", "schoenberg", "cpebach",
    "handel", "corelli", "beach", "schubert", "verdi", "weber", "webern", "johnson_j_r", "liliuokalani",
}  # fmt: skip
ONE_HAND = {
    "essenFolksong",
    "ryansMammoth",
    "oneills1850",
    "airdsAirs",
    "miscFolk",
    "nottingham-dataset",
    "leadSheet",
}
EXCLUDED = {"palestrina": "copyright: rights to all derivative electronic formats reserved"}
SKIPPED = {"demos": "music21 demo file", "theoryExercises": "exercise file"}
KEYBOARD_WORDS = ("piano", "klavier", "pianoforte", "harpsichord", "cembalo", "organ", "keyboard", "clavier")
_ENCODING_PREFERENCE = [".mxl", ".xml", ".musicxml", ".krn", ".abc"]
WORK_TIMEOUT_S = 600  # a guard against a hung parser only: the longest work takes ~10 s on an idle core


@dataclass(frozen=True)
class Work:
    """One corpus file (``number`` picks a score inside an opus file, e.g. an abc tune book)."""

    rel_path: str  # relative to music21/corpus, '/'-separated
    collection: str
    one_hand: bool = False

    @property
    def song_id(self) -> str:
        return f"music21:{self.rel_path}"


def corpus_root() -> Path:
    import music21

    return Path(music21.__file__).parent / "corpus"


def music21_version() -> str:
    """The installed music21 version, read from package metadata (importing music21 costs 0.4 s)."""
    from importlib.metadata import version

    return version("music21")


def list_works(one_hand: bool = False) -> tuple[list[Work], Counter]:
    """The corpus files to read, in a fixed order, and counts of the files left out and why."""
    from music21 import corpus

    root = corpus_root()
    skipped: Counter = Counter()
    by_stem: dict[tuple[str, str], list[Path]] = {}
    for p in sorted(Path(x) for x in corpus.getCorePaths()):
        rel = p.relative_to(root)
        coll = rel.parts[0]
        if p.suffix == ".rntxt":
            skipped["roman-numeral analysis"] += 1
            continue
        if coll in EXCLUDED:
            skipped[EXCLUDED[coll]] += 1
            continue
        if coll in SKIPPED:
            skipped[SKIPPED[coll]] += 1
            continue
        if coll in ONE_HAND and not one_hand:
            skipped["one-hand material (folk melodies)"] += 1
            continue
        if coll not in TWO_HAND and coll not in ONE_HAND:
            skipped["unknown collection"] += 1
            continue
        by_stem.setdefault((str(rel.parent), p.stem), []).append(p)
    works = []
    for (_, _), paths in sorted(by_stem.items()):
        paths.sort(
            key=lambda q: _ENCODING_PREFERENCE.index(q.suffix) if q.suffix in _ENCODING_PREFERENCE else 99
        )
        skipped["duplicate encoding of a work"] += len(paths) - 1
        rel = paths[0].relative_to(root)
        coll = rel.parts[0]
        works.append(Work(rel.as_posix(), coll, one_hand=coll in ONE_HAND))
    return works, skipped


def _rights_notice(path: Path, score: Any) -> str:
    """The file's own rights text (MusicXML <rights>, Humdrum !!!YEC/YEM), if any."""
    parts = []
    md = getattr(score, "metadata", None)
    if md is not None:
        for c in md.getContributorsByRole("copyright") if hasattr(md, "getContributorsByRole") else []:
            parts.append(str(c.name))
        cp = getattr(md, "copyright", None)
        if cp is not None and str(cp).strip():
            parts.append(str(cp).strip())
    if path.suffix == ".krn":
        for line in path.read_text(errors="ignore").splitlines():
            if line.startswith(("!!!YEC", "!!!YEM")):
                parts.append(line.split(":", 1)[-1].strip())
    seen, out = set(), []
    for x in parts:
        if x and x not in seen:
            seen.add(x)
            out.append(x)
    return " ".join(out)


def _is_keyboard(part: Any) -> bool:
    names = [str(part.partName or "")]
    inst = part.getInstrument(returnDefault=False)
    if inst is not None:
        names += [str(inst.instrumentName or ""), type(inst).__name__]
    low = " ".join(names).lower()
    return any(w in low for w in KEYBOARD_WORDS)


def _seconds_map(score: Any):
    """A function quarter-length offset → seconds from the score's metronome marks.

    Marks are collected from every part (the first one at an offset wins); before the first mark the
    first mark's tempo holds; a score without a usable mark plays at 120 bpm. This avoids music21's
    ``metronomeMarkBoundaries`` (it flattens the whole score: 2 s on a long quartet movement).
    """
    from music21 import tempo

    marks: dict[float, float] = {}
    for mm in score.recurse().getElementsByClass(tempo.MetronomeMark):
        if mm.number is None and mm.numberSounding is None:
            continue
        try:
            spq = float(mm.secondsPerQuarter())
        except Exception:  # noqa: BLE001 - an unreadable mark is ignored
            continue
        if not 0.005 < spq < 20:  # absurd marks (beyond 3..12000 bpm) are ignored
            continue
        marks.setdefault(float(mm.getOffsetInHierarchy(score)), spq)
    if not marks:
        marks = {0.0: 0.5}
    starts = sorted(marks)
    spqs = [marks[s] for s in starts]
    starts[0] = 0.0
    t_at = [0.0]
    for k in range(1, len(starts)):
        t_at.append(t_at[-1] + (starts[k] - starts[k - 1]) * spqs[k - 1])

    def to_s(ql: float) -> float:
        i = max(0, bisect.bisect_right(starts, float(ql)) - 1)
        return t_at[i] + (float(ql) - starts[i]) * spqs[i]

    return to_s


def _part_notes(part: Any) -> list[tuple[int, float, float]]:
    """(sounding pitch, onset ql, offset ql) for one part, tied notes joined."""
    shift = 0
    if part.atSoundingPitch is False or part.atSoundingPitch == "unknown":
        inst = part.getInstrument(returnDefault=False)
        if inst is not None and inst.transposition is not None and part.atSoundingPitch is False:
            shift = int(inst.transposition.semitones)
    out: list[list[float]] = []
    open_ties: dict[int, int] = {}  # pitch → index in out of the note a tie continues
    for el in part.flatten().notes:
        on = float(el.offset)
        dur = float(el.duration.quarterLength)
        if el.isChord:
            members = [(n.pitch.midi, n.tie if n.tie is not None else el.tie) for n in el.notes]
        else:
            members = [(el.pitch.midi, el.tie)]
        for midi, tie in members:
            p = int(midi) + shift
            tie_type = tie.type if tie is not None else None
            j = open_ties.get(p)
            if j is not None and tie_type in ("stop", "continue") and abs(out[j][2] - on) < 1e-6:
                out[j][2] = on + dur
                if tie_type == "stop":
                    del open_ties[p]
                continue
            out.append([p, on, on + dur])
            if tie_type in ("start", "continue"):
                open_ties[p] = len(out) - 1
            else:
                open_ties.pop(p, None)
    return [(int(p), a, b) for p, a, b in out]


def score_to_song(score: Any, work: Work) -> tuple[Song, str]:
    """Reduce a parsed music21 score to one piano part in canonical form; also returns the composer."""
    parts = list(score.parts) or [score]
    kb = [p for p in parts if _is_keyboard(p)]
    if kb and len(kb) < len(parts):
        parts = kb
    to_s = _seconds_map(score)
    raw = []
    for part in parts:
        for p, a, b in _part_notes(part):
            raw.append(Note(p, to_s(a), to_s(b)))
    title, composer = _title_composer(score, work, {str(p.partName or "") for p in score.parts})
    return Song(
        notes=resolve_notes(raw),
        sustain=[],
        title=title,
        song_id=work.song_id,
        source="music21",
        path=work.rel_path,
        hands=None,
    ), composer


COMPOSERS = {"monteverdi": "Claudio Monteverdi", "bach": "J. S. Bach", "josquin": "Josquin des Prez"}


def _clean(x: Any) -> str:
    return " ".join(str(x).split()) if x else ""


def _title_composer(score: Any, work: Work, part_names: set[str]) -> tuple[str, str]:
    """Title and composer from the score metadata, skipping file names and part names posing as titles
    (the Monteverdi files keep the madrigal's title in the composer field)."""
    md = score.metadata
    bad = lambda x: not x or x in part_names or x.endswith((".mxl", ".xml", ".krn", ".abc"))  # noqa: E731
    title_parts, composer = [], ""
    if md is not None:
        title_parts = [t for t in (_clean(md.title), _clean(md.movementName)) if not bad(t)]
        composer = _clean(md.composer)
    if work.collection == "monteverdi" and composer and "monteverdi" not in composer.lower():
        title_parts, composer = [composer], ""
    title = " - ".join(dict.fromkeys(title_parts)) or Path(work.rel_path.split("#")[0]).stem
    return title, composer or COMPOSERS.get(work.collection, work.collection)


class _Timeout(Exception):
    pass


def _alarm(signum, frame):  # noqa: ARG001
    raise _Timeout()


def parse_work(work: Work, timeout_s: int = WORK_TIMEOUT_S) -> tuple[list[tuple[Song, str, str]], str | None]:
    """Parse one corpus file → [(song, composer, rights notice)], or ([], why it was skipped).

    An opus file (several scores) gives several songs, ``song_id`` suffixed ``#<n>``. Guarded by a
    per-work timeout (SIGALRM, main thread only) and a try/except: a bad work is skipped, not fatal.
    """
    from music21 import converter, stream

    path = corpus_root() / work.rel_path
    use_alarm = hasattr(signal, "SIGALRM") and _in_main_thread()
    old = None
    if use_alarm:
        old = signal.signal(signal.SIGALRM, _alarm)
        signal.alarm(timeout_s)
    try:
        if path.suffix == ".krn" and RESERVED_MARK in path.read_text(errors="ignore").lower():
            return [], "copyright: rights to all derivative electronic formats reserved"
        parsed = converter.parse(str(path), forceSource=True)
        scores = list(parsed.scores) if isinstance(parsed, stream.Opus) else [parsed]
        out = []
        for i, sc in enumerate(scores):
            w = work if len(scores) == 1 else Work(f"{work.rel_path}#{i + 1}", work.collection, work.one_hand)
            rights = _rights_notice(path, sc)
            if RESERVED_MARK in rights.lower():
                return [], "copyright: rights to all derivative electronic formats reserved"
            song, composer = score_to_song(sc, w)
            if song.notes:
                out.append((song, composer, rights))
        if not out:
            return [], "no notes"
        return out, None
    except _Timeout:
        return [], f"parse timeout (> {timeout_s} s)"
    except Exception as e:  # noqa: BLE001 - any parser failure skips the work
        return [], f"parse error ({type(e).__name__})"
    finally:
        if use_alarm:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def licence_for(work: Work, rights: str) -> str:
    base = ESSEN_LICENCE if work.collection == "essenFolksong" else MUSIC21_LICENCE
    return f"{base} File notice: {rights}" if rights else base
