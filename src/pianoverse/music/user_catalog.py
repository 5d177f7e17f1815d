"""The user catalogue: songs imported from the user's own MIDI files, kept beside the built-in sources.

``<dir>/index.json`` holds the imported songs and their segments (as :mod:`pianoverse.music.segment_io` rows),
``<dir>/midi/<hash>.mid`` a copy of each imported file; the default ``<dir>`` is ``$PIANOVERSE_HOME/user``.
Importing never loses what was imported before: a rejected file is reported, and the index is rewritten
once, atomically.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pianoverse.music._io import atomic_write_bytes, atomic_write_json, pianoverse_home
from pianoverse.music.segment_io import row_to_segment, segment_to_row
from pianoverse.music.segments import Segment, SegmentConfig, cut_song
from pianoverse.music.splits import song_split

USER_LICENCE = "user-supplied MIDI file: licence unknown, check it before publishing anything derived from it"
MIDI_SUFFIXES = (".mid", ".midi", ".kar")


def default_user_dir() -> Path:
    return pianoverse_home() / "user"


@dataclass
class ImportResult:
    path: str
    ok: bool
    reason: str = ""
    song_id: str = ""
    n_segments: int = 0


def expand_midi_paths(paths: Iterable[str | Path]) -> list[Path]:
    """Files as given; folders recursively, MIDI files only (``.mid``, ``.midi``, ``.kar``), sorted."""
    out: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            out += sorted(q for q in p.rglob("*") if q.is_file() and q.suffix.lower() in MIDI_SUFFIXES)
        else:
            out.append(p)
    return out


class UserCatalogue:
    """Songs imported from the user's MIDI files: ``<dir>/index.json`` plus ``<dir>/midi/<hash>.mid``."""

    def __init__(self, directory: str | Path | None = None, config: SegmentConfig | None = None):
        self.dir = Path(directory).expanduser() if directory else default_user_dir()
        self.config = config or SegmentConfig()

    @property
    def index_path(self) -> Path:
        return self.dir / "index.json"

    def _read(self) -> dict[str, Any]:
        if not self.index_path.exists():
            return {"format": 1, "songs": {}, "segments": []}
        return json.loads(self.index_path.read_text())

    def songs(self) -> dict[str, dict[str, Any]]:
        return self._read()["songs"]

    def segments(self) -> list[Segment]:
        return [row_to_segment(r) for r in self._read()["segments"]]

    def import_paths(self, paths: Iterable[str | Path]) -> list[ImportResult]:
        """Import every MIDI file (folders recursively). A rejected file is reported, never fatal;
        the index is rewritten once, atomically, so songs imported before are never lost."""
        from pianoverse.music.midi import MidiError, load_midi

        index = self._read()
        results: list[ImportResult] = []
        files = expand_midi_paths(paths)
        for f in files:
            try:
                song = load_midi(f)
                song.source = "user"
                song.song_id = "user:" + song.song_id.split(":", 1)[1]
                segs, drops = cut_song(song, self.config, split=song_split(song.song_id, "user"),
                                       licence=USER_LICENCE, collection="user", composer="")  # fmt: skip
                if not segs:
                    why = ", ".join(f"{k} x{v}" for k, v in sorted(drops.items())) or "nothing to cut"
                    raise MidiError(f, f"no segment could be kept ({why})")
            except MidiError as e:
                results.append(ImportResult(str(f), False, e.reason))
                continue
            except Exception as e:  # noqa: BLE001 - one bad file must not stop the others
                results.append(ImportResult(str(f), False, f"unexpected error ({type(e).__name__}: {e})"))
                continue
            digest = song.song_id.split(":", 1)[1]
            copy = self.dir / "midi" / f"{digest}.mid"
            if not copy.exists():
                atomic_write_bytes(copy, f.read_bytes())
            index["segments"] = [r for r in index["segments"] if r["song_id"] != song.song_id]
            index["segments"] += [segment_to_row(s) for s in segs]
            index["songs"][song.song_id] = {
                "title": song.title,
                "source_path": str(f.resolve()),
                "file": f"midi/{digest}.mid",
                "n_segments": len(segs),
                "imported_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            }
            results.append(ImportResult(str(f), True, "", song.song_id, len(segs)))
        if any(r.ok for r in results):
            self.dir.mkdir(parents=True, exist_ok=True)
            atomic_write_json(self.index_path, index, indent=1, sort_keys=True)
        return results

    def remove_all(self) -> None:
        """Delete the user catalogue folder (tests, ``songs import --replace``)."""
        shutil.rmtree(self.dir, ignore_errors=True)


UserCatalog = UserCatalogue  # both spellings
