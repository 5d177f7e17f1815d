"""Building the built-in sources' segments: robopianist's pieces, and the music21 corpus parsed and cut.

The music21 build parses several hundred corpus files, which takes minutes: :func:`build_music21` shows a rich
progress bar, runs ``processes`` worker processes, longest files first, and with ``resume_dir`` saves each
finished work so that an interrupted build resumes. robopianist's pieces build in seconds. The catalogue
(:mod:`pianoverse.music.catalog`) caches what these return.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pianoverse.music._io import atomic_write_bytes
from pianoverse.music.segment_io import row_to_segment, segment_to_row
from pianoverse.music.segments import DEFAULT_CONFIG, Segment, SegmentConfig, cut_song
from pianoverse.music.splits import song_split

Job = tuple[int, Any, SegmentConfig, int]  # (index in works, the work, segment settings, timeout in s)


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
    args: Job,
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
    from pianoverse.music.corpus import WORK_TIMEOUT_S, list_works, music21_version

    t0 = time.time()
    left_out: Counter = Counter()
    if works is None:
        works, left_out = list_works(one_hand=one_hand)
    jobs = _longest_first([(i, w, config, timeout_s or WORK_TIMEOUT_S) for i, w in enumerate(works)])
    results = _resumed_works(resume_dir, works) if resume_dir is not None else {}
    jobs = [j for j in jobs if j[0] not in results]
    work_s: list[float] = []

    def collect(res: tuple) -> None:
        idx, rows, st, why, dt = res
        results[idx] = (rows, st, why)
        work_s.append(dt)
        if resume_dir is not None:
            done = {"idx": idx, "rel_path": works[idx].rel_path, "rows": rows, "stats": st, "why": why}
            atomic_write_bytes(resume_dir / f"{idx:05d}.json", json.dumps(done).encode())

    _run_jobs(jobs, processes, progress, collect)
    segs, stats, skipped = _gather(len(works), results)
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


def _longest_first(jobs: list[Job]) -> list[Job]:
    """The jobs by corpus file size, largest first, so that the workers finish together."""
    from pianoverse.music.corpus import corpus_root

    root = corpus_root()

    def size(rel: str) -> int:
        p = root / rel.split("#")[0]
        return p.stat().st_size if p.exists() else 0

    jobs.sort(key=lambda j: -size(j[1].rel_path))
    return jobs


def _resumed_works(resume_dir: Path, works: Sequence[Any]) -> dict[int, tuple[list[dict], dict, str | None]]:
    """The works an interrupted build finished (saved in ``resume_dir``), by index, if they are still the same."""
    results: dict[int, tuple[list[dict], dict, str | None]] = {}
    for f in resume_dir.glob("*.json"):
        try:
            done = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        i = done.get("idx")
        if isinstance(i, int) and i < len(works) and done.get("rel_path") == works[i].rel_path:
            results[i] = (done["rows"], done["stats"], done["why"])
    return results


def _run_jobs(jobs: list[Job], processes: int, progress: bool, collect: Callable[[tuple], None]) -> None:
    """Run every job, in this process or in ``processes`` spawned workers, handing each result to ``collect``."""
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


def _gather(
    n_works: int, results: dict[int, tuple[list[dict], dict, str | None]]
) -> tuple[list[Segment], Counter, Counter]:
    """The segments of every work in order (repeated ids dropped), the drop counts and the skipped works' reasons."""
    stats: Counter = Counter()
    skipped: Counter = Counter()
    segs: list[Segment] = []
    for i in range(n_works):
        rows, st, why = results[i]
        stats.update(st)
        if why:
            skipped[why] += 1
        segs += [row_to_segment(r) for r in rows]
    return _finish(segs, stats), stats, skipped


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
