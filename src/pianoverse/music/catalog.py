"""The song catalogue: every segment from robopianist's pieces, the music21 corpus and the user's MIDI
files, with splits and licences; built once, cached, and looked up by id.

Storage (all under ``$PIANOVERSE_HOME``, default ``~/.cache/pianoverse``; every write is atomic):

* ``catalog/<source>-<key>.parquet``: one row per segment (metadata + note arrays), the build
  report in the schema metadata. ``key`` hashes :data:`CATALOG_VERSION`, the source's version
  (music21 / robopianist) and the segment and reduction settings, so a change to any of them
  builds a new file and an old one is never read by mistake.
* ``user/index.json`` (or the folder given with ``--into``): the user catalogue — imported songs,
  their segments, and a copy of each imported MIDI file under ``midi/``.

The package ships the default build of each built-in source (``music/prebuilt/<source>-<key>.parquet``, made
by ``scripts/prebuild_catalog.py``): a cache miss whose key matches a shipped file copies it instead of
building, so a fresh machine with the same music21 / robopianist versions and settings skips the build; any
other key (another music21, other settings) builds as below.

The music21 build parses ~650 corpus files (minutes on 2 cores; :func:`build_music21` shows a rich
progress bar, runs ``processes`` worker processes, longest files first, and saves each finished
work under ``catalog/music21-<key>.partial/`` so an interrupted build resumes). robopianist's pieces
take ~2 s (importing note_seq) and are cached the same way, so :func:`load_segment` on a demo
segment never touches music21.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.errors import InputError
from pianoverse.music._io import atomic_write_bytes, atomic_write_json, pianoverse_home
from pianoverse.music.segments import DEFAULT_CONFIG, Segment, SegmentConfig, cut_song
from pianoverse.music.splits import DEFAULT_SOURCES, SPLITS_VERSION, select, song_split, subset_sizes

# bump when a change alters what a build produces. 3: windows cut in stretched time (segments.py), + stretch
CATALOG_VERSION = "3"
SOURCES = ("robopianist", "music21", "user")
USER_LICENCE = "user-supplied MIDI file: licence unknown, check it before publishing anything derived from it"
MIDI_SUFFIXES = (".mid", ".midi", ".kar")

_META_FIELDS = (
    "id", "song_id", "source", "title", "start_s", "duration_s", "n_notes", "split", "licence",
    "collection", "composer", "hands_used", "path", "stretch",
)  # fmt: skip
_ARRAY_FIELDS = {
    "pitch": np.int16, "onset": np.float64, "offset": np.float64, "velocity": np.int16,
    "fingering": np.int8, "left": bool,
}  # fmt: skip


class UnknownSegmentError(InputError, KeyError):
    """No catalogue holds this id. ``str()`` says where ids can be found."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "unknown segment"


# --------------------------------------------------------------------------- (de)serialising


def segment_to_row(seg: Segment) -> dict[str, Any]:
    row: dict[str, Any] = {k: getattr(seg, k) for k in _META_FIELDS}
    for k in _ARRAY_FIELDS:
        row[k] = getattr(seg, k).tolist()
    row["left"] = [int(x) for x in seg.left]  # stored as int8 (a bool column reads back through pandas)
    row["sustain_on"] = seg.sustain_arr[:, 0].tolist()
    row["sustain_off"] = seg.sustain_arr[:, 1].tolist()
    return row


def row_to_segment(row: dict[str, Any]) -> Segment:
    arrays = {k: np.asarray(row[k], dtype=t) for k, t in _ARRAY_FIELDS.items()}
    ped = np.stack([np.asarray(row["sustain_on"], float), np.asarray(row["sustain_off"], float)], axis=1)
    # A user index written before catalogue version 3 has no stretch: those windows were cut unstretched.
    meta = {k: row.get(k, 1.0) if k == "stretch" else row[k] for k in _META_FIELDS}
    return Segment(**meta, **arrays, sustain_arr=ped.reshape(-1, 2))


def write_parquet(path: Path, segments: Sequence[Segment], report: dict[str, Any]) -> None:
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [segment_to_row(s) for s in segments]
    list_types = {
        "pitch": pa.list_(pa.int16()), "onset": pa.list_(pa.float64()), "offset": pa.list_(pa.float64()),
        "velocity": pa.list_(pa.int16()), "fingering": pa.list_(pa.int8()), "left": pa.list_(pa.int8()),
        "sustain_on": pa.list_(pa.float64()), "sustain_off": pa.list_(pa.float64()),
    }  # fmt: skip
    meta_types = {k: pa.string() for k in _META_FIELDS}
    meta_types.update(start_s=pa.float64(), duration_s=pa.float64(), n_notes=pa.int32(), hands_used=pa.int8(),
                      stretch=pa.float64())  # fmt: skip
    schema = pa.schema([(k, meta_types[k]) for k in _META_FIELDS] + list(list_types.items()))
    schema = schema.with_metadata({"pianoverse": json.dumps(report, sort_keys=True)})
    table = pa.Table.from_pylist(rows, schema=schema)
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    atomic_write_bytes(path, buf.getvalue())


def _arrow_np(arr: Any) -> np.ndarray:
    """A null-free numeric Arrow array as numpy, straight from its buffer (pyarrow's own to_numpy
    imports pandas, 1 s, which would put robopianist's demo segments over a second)."""
    dtype = _ARROW_NP[str(arr.type)]
    if len(arr) == 0:
        return np.empty(0, dtype)
    return np.frombuffer(arr.buffers()[1], dtype=dtype)[arr.offset : arr.offset + len(arr)]


_ARROW_NP = {"int8": np.int8, "int16": np.int16, "int32": np.int32, "int64": np.int64, "double": np.float64}


def read_parquet(path: Path) -> tuple[list[Segment], dict[str, Any]]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.ParquetFile(path).read()  # not read_table: that imports pyarrow.dataset and pandas (1 s)
    report = json.loads((table.schema.metadata or {}).get(b"pianoverse", b"{}"))
    names = set(table.schema.names)  # a pre-version-3 file has no stretch (cut unstretched)
    cols = {k: table.column(k).to_pylist() if k in names else [1.0] * table.num_rows for k in _META_FIELDS}
    lists = {}
    for k in list(_ARRAY_FIELDS) + ["sustain_on", "sustain_off"]:
        col = table.column(k).combine_chunks()
        vals = col.values
        if pa.types.is_boolean(vals.type):
            vals = vals.cast(pa.int8())
        lists[k] = (_arrow_np(col.offsets), _arrow_np(vals))
    segs = []
    for i in range(table.num_rows):
        arr = {}
        for k, (off, vals) in lists.items():
            arr[k] = vals[off[i] : off[i + 1]]
        ped = (
            np.stack([arr.pop("sustain_on"), arr.pop("sustain_off")], axis=1)
            .astype(np.float64)
            .reshape(-1, 2)
        )
        for k, t in _ARRAY_FIELDS.items():
            arr[k] = np.asarray(arr[k], dtype=t)
        segs.append(Segment(**{k: cols[k][i] for k in _META_FIELDS}, **arr, sustain_arr=ped))
    return segs, report


# --------------------------------------------------------------------------- cache keys


def catalog_dir() -> Path:
    return pianoverse_home() / "catalog"


def default_user_dir() -> Path:
    return pianoverse_home() / "user"


def _source_version(source: str) -> str:
    if source == "music21":
        from pianoverse.music.corpus import music21_version

        return music21_version()
    if source == "robopianist":
        from pianoverse.music.builtin import robopianist_version

        return robopianist_version()
    raise ValueError(f"unknown built-in source {source!r}")


def cache_key(source: str, config: SegmentConfig, one_hand: bool = False) -> str:
    spec = {
        "catalog": CATALOG_VERSION,
        "splits": SPLITS_VERSION,
        "source": source,
        "source_version": _source_version(source),
        "segments": config.to_dict(),
        "one_hand": bool(one_hand) if source == "music21" else False,
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:12]


def cache_path(source: str, config: SegmentConfig = DEFAULT_CONFIG, one_hand: bool = False) -> Path:
    return catalog_dir() / f"{source}-{cache_key(source, config, one_hand)}.parquet"


PREBUILT_DIR = Path(__file__).with_name("prebuilt")  # shipped default builds, named as in the cache


def _copy_prebuilt(path: Path) -> bool:
    """Put the shipped build named like ``path`` (same source and key) into the cache; False if none ships."""
    shipped = PREBUILT_DIR / path.name
    if not shipped.is_file():
        return False
    atomic_write_bytes(path, shipped.read_bytes())
    return True


# --------------------------------------------------------------------------- building


def _finish(segments: list[Segment], stats: Counter) -> list[Segment]:
    """Drop repeated ids (first kept), count them, and return the segments in order."""
    seen: set[str] = set()
    out = []
    for s in segments:
        if s.id in seen:
            stats["duplicate_segment"] += 1
            continue
        seen.add(s.id)
        out.append(s)
    return out


def build_robopianist(config: SegmentConfig = DEFAULT_CONFIG) -> tuple[list[Segment], dict[str, Any]]:
    """robopianist's pieces: one segment each (they are 4-26 s long, so ``min_steps`` is waived)."""
    from dataclasses import replace

    from pianoverse.music.builtin import robopianist_songs, robopianist_version

    t0 = time.time()
    cfg = replace(config, min_steps=1)
    stats: Counter = Counter()
    segs: list[Segment] = []
    for song, lic in robopianist_songs():
        cut, st = cut_song(song, cfg, split=song_split(song.song_id, "robopianist"), licence=lic,
                           collection="robopianist", composer="robopianist")  # fmt: skip
        stats.update(st)
        segs += cut
    segs = _finish(segs, stats)
    report = {"source": "robopianist", "source_version": robopianist_version(), "segment_drops": dict(stats),
              "n_segments": len(segs), "build_s": round(time.time() - t0, 2)}  # fmt: skip
    return segs, report


def _music21_job(
    args: tuple[int, Any, SegmentConfig, int],
) -> tuple[int, list[dict], dict, str | None, float]:
    """Worker: parse one corpus file and cut it. Returns rows, not Segments (cheap to pickle)."""
    import warnings

    from pianoverse.music.corpus import licence_for, parse_work

    warnings.filterwarnings("ignore")
    idx, work, config, timeout_s = args
    t0 = time.time()
    songs, why = parse_work(work, timeout_s=timeout_s)
    rows: list[dict] = []
    stats: Counter = Counter()
    for song, composer, rights in songs:
        cut, st = cut_song(song, config, split=song_split(song.song_id, "music21"), licence=licence_for(work, rights),
                           collection=work.collection, composer=composer)  # fmt: skip
        stats.update(st)
        for s in cut:
            if work.one_hand:
                s.hands_used = 1
            rows.append(segment_to_row(s))
    return idx, rows, dict(stats), why, time.time() - t0


def build_music21(
    config: SegmentConfig = DEFAULT_CONFIG,
    *,
    one_hand: bool = False,
    processes: int = 2,
    progress: bool = True,
    works: Sequence[Any] | None = None,
    timeout_s: int | None = None,
    resume_dir: Path | None = None,
) -> tuple[list[Segment], dict[str, Any]]:
    """Parse and cut the music21 corpus (or the given ``works``); see :mod:`pianoverse.music.corpus`.

    With ``resume_dir``, each finished work is saved there (atomically) and an interrupted build
    picks up where it stopped; the caller deletes the folder once the catalogue is written.
    """
    from pianoverse.music.corpus import WORK_TIMEOUT_S, corpus_root, list_works, music21_version

    t0 = time.time()
    left_out: Counter = Counter()
    if works is None:
        works, left_out = list_works(one_hand=one_hand)
    timeout_s = timeout_s or WORK_TIMEOUT_S
    root = corpus_root()
    jobs = [(i, w, config, timeout_s) for i, w in enumerate(works)]

    # Longest files first, so two workers finish together.
    def size(rel: str) -> int:
        p = root / rel.split("#")[0]
        return p.stat().st_size if p.exists() else 0

    jobs.sort(key=lambda j: -size(j[1].rel_path))
    results: dict[int, tuple[list[dict], dict, str | None]] = {}
    work_s: list[float] = []
    if resume_dir is not None:
        for f in resume_dir.glob("*.json"):
            try:
                done = json.loads(f.read_text())
            except (OSError, ValueError):
                continue
            i = done.get("idx")
            if isinstance(i, int) and i < len(works) and done.get("rel_path") == works[i].rel_path:
                results[i] = (done["rows"], done["stats"], done["why"])
        jobs = [j for j in jobs if j[0] not in results]

    def collect(res: tuple) -> None:
        idx, rows, st, why, dt = res
        results[idx] = (rows, st, why)
        work_s.append(dt)
        if resume_dir is not None:
            done = {"idx": idx, "rel_path": works[idx].rel_path, "rows": rows, "stats": st, "why": why}
            atomic_write_bytes(resume_dir / f"{idx:05d}.json", json.dumps(done).encode())

    with _progress(progress, "music21 corpus", len(jobs)) as advance:
        if processes <= 1 or len(jobs) <= 1:
            for j in jobs:
                collect(_music21_job(j))
                advance()
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(processes, mp_context=mp.get_context("spawn")) as ex:
                futs = [ex.submit(_music21_job, j) for j in jobs]
                for f in as_completed(futs):
                    collect(f.result())
                    advance()

    stats: Counter = Counter()
    skipped: Counter = Counter()
    segs: list[Segment] = []
    for i in range(len(works)):
        rows, st, why = results[i]
        stats.update(st)
        if why:
            skipped[why] += 1
        segs += [row_to_segment(r) for r in rows]
    segs = _finish(segs, stats)
    report = {
        "source": "music21",
        "source_version": music21_version(),
        "works": len(works),
        "works_skipped": dict(skipped),
        "files_left_out": dict(left_out),
        "segment_drops": dict(stats),
        "n_segments": len(segs),
        "n_two_hand": sum(s.hands_used == 2 for s in segs),
        "build_s": round(time.time() - t0, 1),
        "work_s_max": round(max(work_s, default=0.0), 1),
        "processes": processes,
        "resumed_works": len(works) - len(jobs),
    }
    return segs, report


class _progress:
    """A rich progress bar on stderr (or nothing); ``with _progress(...) as advance: advance()``."""

    def __init__(self, enabled: bool, label: str, total: int):
        self.enabled, self.label, self.total = enabled, label, total
        self._p = None

    def __enter__(self):
        if not self.enabled:
            return lambda: None
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self._p = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                           console=Console(stderr=True))  # fmt: skip
        self._p.start()
        task = self._p.add_task(f"building {self.label}", total=self.total)
        return lambda: self._p.advance(task)

    def __exit__(self, *exc):
        if self._p is not None:
            self._p.stop()
        return False


# --------------------------------------------------------------------------- loading, cached

_MEMO: dict[Path, tuple[float, list[Segment], dict[str, Any]]] = {}


def load_source(
    source: str,
    config: SegmentConfig = DEFAULT_CONFIG,
    *,
    one_hand: bool = False,
    rebuild: bool = False,
    build: bool = True,
    progress: bool | None = None,
    processes: int = 2,
) -> tuple[list[Segment], dict[str, Any]] | None:
    """A built-in source's segments and build report, from the cache or built (then cached).

    ``build=False`` returns None instead of building. ``progress`` defaults to "stderr is a tty".
    """
    path = cache_path(source, config, one_hand)
    if not rebuild and not path.exists():
        _copy_prebuilt(path)
    if not rebuild and path.exists():
        mtime = path.stat().st_mtime
        hit = _MEMO.get(path)
        if hit is None or hit[0] != mtime:
            segs, report = read_parquet(path)
            _MEMO[path] = (mtime, segs, report)
        return _MEMO[path][1], _MEMO[path][2]
    if not build:
        return None
    if progress is None:
        progress = sys.stderr.isatty()
    if source == "robopianist":
        segs, report = build_robopianist(config)
    elif source == "music21":
        partial = path.with_suffix(".partial")
        if rebuild:
            shutil.rmtree(partial, ignore_errors=True)
        segs, report = build_music21(
            config, one_hand=one_hand, processes=processes, progress=progress, resume_dir=partial
        )
    else:
        raise ValueError(f"unknown source {source!r}; built-in sources: robopianist, music21")
    report.update(key=cache_key(source, config, one_hand), catalog_version=CATALOG_VERSION,
                  config=config.to_dict(), built_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))  # fmt: skip
    write_parquet(path, segs, report)
    if source == "music21":
        shutil.rmtree(path.with_suffix(".partial"), ignore_errors=True)
    _MEMO[path] = (path.stat().st_mtime, segs, report)
    return segs, report


@dataclass
class Catalog:
    """Segments from one or more sources. ``select`` takes what :func:`pianoverse.music.splits.select` takes."""

    segments: list[Segment]
    reports: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._by_id = {s.id: s for s in self.segments}

    def __len__(self) -> int:
        return len(self.segments)

    def __iter__(self):
        return iter(self.segments)

    def __contains__(self, seg_id: object) -> bool:
        return seg_id in self._by_id

    def __getitem__(self, seg_id: str) -> Segment:
        try:
            return self._by_id[seg_id]
        except KeyError:
            raise UnknownSegmentError(f"no segment {seg_id!r} in this catalogue") from None

    def get(self, seg_id: str) -> Segment | None:
        return self._by_id.get(seg_id)

    def select(self, selector: str | Iterable[str]) -> list[Segment]:
        return select(self.segments, selector)

    def subsets(self) -> dict[str, int]:
        """Named subsets → how many segments each holds in this catalogue."""
        return subset_sizes(self.segments)

    def counts(self) -> dict[str, Counter]:
        return {
            "source": Counter(s.source for s in self.segments),
            "split": Counter(s.split for s in self.segments),
            "collection": Counter(s.collection for s in self.segments),
        }


def catalog(
    sources: Sequence[str] = DEFAULT_SOURCES,
    *,
    user: bool | str | Path = False,
    config: SegmentConfig | None = None,
    one_hand: bool = False,
    rebuild: bool = False,
    progress: bool | None = None,
    processes: int = 2,
) -> Catalog:
    """The catalogue of ``sources`` (default: robopianist + music21, built and cached on first use).

    ``user=True`` adds the default user catalogue, ``user=PATH`` the one in PATH; ``"user"`` in
    ``sources`` means the same as ``user=True``.
    """
    config = config or SegmentConfig()
    segs: list[Segment] = []
    reports: dict[str, dict[str, Any]] = {}
    srcs = list(sources)
    if "user" in srcs:
        srcs.remove("user")
        user = user or True
    for src in srcs:
        got = load_source(
            src, config, one_hand=one_hand, rebuild=rebuild, progress=progress, processes=processes
        )
        assert got is not None
        s, rep = got
        segs += s
        reports[src] = rep
    if user:
        uc = UserCatalog(None if user is True else Path(user))
        segs += uc.segments()
        reports["user"] = {"dir": str(uc.dir), "songs": len(uc.songs())}
    return Catalog(_dedupe(segs), reports)


def _dedupe(segs: list[Segment]) -> list[Segment]:
    seen: set[str] = set()
    out = []
    for s in segs:
        if s.id not in seen:
            seen.add(s.id)
            out.append(s)
    return out


def load_segment(segment_id: str, *, build: bool = True) -> Segment:
    """The segment with this id: robopianist's pieces, then the music21 catalogue, then the user catalogue.

    robopianist's pieces never need the music21 catalogue. If the id is in neither the robopianist nor
    the user catalogue and the music21 catalogue is not cached yet, it is built (minutes, once)
    unless ``build=False``.
    """
    got = load_source("robopianist")
    assert got is not None
    for s in got[0]:
        if s.id == segment_id:
            return s
    m21 = load_source("music21", build=False)
    if m21 is not None:
        for s in m21[0]:
            if s.id == segment_id:
                return s
    for s in UserCatalog().segments():
        if s.id == segment_id:
            return s
    if m21 is None and build:
        print(
            "pianoverse: building the music21 catalogue once (a few minutes) to look up " + segment_id,
            file=sys.stderr,
        )
        m21 = load_source("music21")
        assert m21 is not None
        for s in m21[0]:
            if s.id == segment_id:
                return s
    raise UnknownSegmentError(
        f"unknown segment id {segment_id!r}: list ids with `pianoverse songs list` "
        "(or pianoverse.music.catalog().segments); user songs need `pianoverse songs import` first"
    )


# --------------------------------------------------------------------------- user catalogue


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
