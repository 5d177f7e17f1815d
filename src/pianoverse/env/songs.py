"""Turn the env's ``task`` string (one song id) into a robopianist ``MidiFile``.

Lists and splits of songs are :func:`pianoverse.music.select`'s job; the env plays one song. Accepted forms:

* a pianoverse segment id, resolved by :func:`pianoverse.music.load_segment` (``Segment.to_midi_file()``);
* ``robopianist/<Name>``: one of robopianist's bundled pieces, e.g. ``robopianist/CMajorScaleTwoHands``;
* a path to a ``.mid`` / ``.midi`` / ``.proto`` file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from robopianist.music import midi_file

from pianoverse.music.selector import MIDI_SUFFIXES, ROBOPIANIST_PREFIX


@dataclass(frozen=True)
class Song:
    """A resolved task: the MIDI (before stretch / trim) and the text LeRobot puts in ``batch['task']``."""

    task: str
    midi: midi_file.MidiFile
    description: str


def resolve(task: str) -> Song:
    """Resolve ``task`` (see module docstring); bad input raises ``ValueError`` naming the task and the problem."""
    if not task:
        raise ValueError("the env needs a task: a segment id, 'robopianist/<Name>' or a .mid path")
    if task.startswith(ROBOPIANIST_PREFIX):
        return _robopianist_piece(task)
    if task.lower().endswith(MIDI_SUFFIXES):
        return _midi_path(task)
    return _segment(task)


def _robopianist_piece(task: str) -> Song:
    from robopianist import music

    name = task[len(ROBOPIANIST_PREFIX) :]
    if name not in music.ALL:
        raise ValueError(f"unknown robopianist piece {name!r} in task {task!r}; known: {music.DEBUG_MIDIS}")
    return Song(task=task, midi=music.load(name), description=f"play {name}")


def _midi_path(task: str) -> Song:
    path = Path(task).expanduser()
    if not path.is_file():
        raise ValueError(f"MIDI file {path} does not exist")
    # robopianist's from_file wants the exact '.mid' suffix; '.midi' goes through mido-compatible note_seq too.
    try:
        if path.suffix.lower() == ".midi":
            from note_seq import midi_io

            midi = midi_file.MidiFile(seq=midi_io.midi_file_to_note_sequence(str(path)))
        else:
            midi = midi_file.MidiFile.from_file(path)
    except Exception as err:  # note_seq / protobuf raise many types for a corrupt file
        raise ValueError(f"could not read MIDI file {path}: {err}") from err
    if midi.n_notes == 0:
        raise ValueError(f"MIDI file {path} has no notes")
    return Song(task=task, midi=midi, description=f"play {path.stem}")


def _segment(task: str) -> Song:
    try:
        from pianoverse.music import load_segment
    except ImportError as err:
        raise ValueError(
            f"task {task!r} looks like a segment id, but pianoverse.music.load_segment is unavailable ({err}); "
            "use 'robopianist/<Name>' or a .mid path"
        ) from err
    try:
        segment = load_segment(task)
    except (KeyError, FileNotFoundError) as err:  # pianoverse.music.UnknownSegmentError is a KeyError
        raise ValueError(
            str(err) if "unknown segment" in str(err) else f"unknown segment id {task!r}: {err}"
        ) from err
    title = getattr(segment, "title", None) or task
    return Song(task=task, midi=segment.to_midi_file(), description=f"play {title}")
