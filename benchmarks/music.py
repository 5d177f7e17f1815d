"""Song library benchmark: MIDI parse time (ours, mido, vs robopianist's note_seq / pretty_midi loader)
and catalogue build time (cold and cached), side by side, measured in the same run.

    python benchmarks/music.py                 # uses the cached default catalogue, builds it if missing
    python benchmarks/music.py --cold          # also times a cold build into a fresh temporary home
    python benchmarks/music.py --files 48 --repeat 5

The test set: ``--files`` segments exported from the default catalogue (robopianist's 8 pieces
first, then music21 segments in id order) as .mid files, plus robopianist's two Rousseau files.
Both loaders read the same bytes from disk; times are the median of ``--repeat`` runs per file.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _median_time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _fresh_process(code: str, home: str) -> float:
    """Wall time of ``code`` in a new interpreter (imports included)."""
    env = dict(os.environ, PIANOVERSE_HOME=home)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--files", type=int, default=36, help="catalogue segments to export as the parse test set"
    )
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cold", action="store_true", help="time a cold music21 catalogue build (minutes)")
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()

    import warnings

    warnings.filterwarnings("ignore")
    cat, rows = catalogue_rows(args.cold, args.processes)
    rows += parse_rows(cat, args.files, args.repeat)
    print_rows(rows)
    print(
        json.dumps({"segments": len(cat.segments), "two_hand": sum(s.hands_used == 2 for s in cat.segments)})
    )


def catalogue_rows(cold: bool, processes: int) -> tuple[Any, list[tuple[str, str, str, str]]]:
    """The default catalogue, and the times to build it cold (with ``cold``), load it and look up a segment."""
    from pianoverse.music import catalog
    from pianoverse.music.catalog import _MEMO, cache_path, load_source, read_parquet

    rows: list[tuple[str, str, str, str]] = []
    home = os.environ.get("PIANOVERSE_HOME", str(Path.home() / ".cache" / "pianoverse"))
    if cold:
        with tempfile.TemporaryDirectory() as tmp:
            code = (
                "from pianoverse.music.catalog import load_source;"
                f"load_source('robopianist'); load_source('music21', progress=False, processes={processes})"
            )
            cold_s = _fresh_process(code, tmp)
            cached = _fresh_process("from pianoverse.music import catalog; catalog(progress=False)", tmp)
        rows.append(
            (
                "default catalogue, cold build (fresh home, new process)",
                f"{cold_s:.1f} s",
                "",
                f"{processes} processes",
            )
        )
        rows.append(("default catalogue, cached load (new process)", f"{cached:.2f} s", "", ""))
    cat = catalog(progress=sys.stderr.isatty(), processes=processes)
    report = cat.reports.get("music21", {})
    if report.get("build_s") is not None:
        rows.append(("music21 catalogue build (as recorded in the cache)", f"{report['build_s']:.1f} s", "",
                     f"{report.get('processes', '?')} processes, {report.get('works', '?')} works"))  # fmt: skip
    _MEMO.clear()
    t0 = time.perf_counter()
    for src in ("robopianist", "music21"):
        read_parquet(cache_path(src))
    rows.append(("default catalogue, read cached parquet (in process)", f"{time.perf_counter() - t0:.3f} s", "",
                 f"{len(cat.segments)} segments"))  # fmt: skip
    load_source("robopianist")
    demo = _fresh_process(
        "from pianoverse.music import load_segment, DEMO_SEGMENTS; load_segment(DEMO_SEGMENTS[0])", home
    )
    rows.append(
        ("load_segment(demo), new process, cached", f"{demo:.2f} s", "", "includes Python + numpy start")
    )
    return cat, rows


def parse_rows(cat: Any, n_files: int, repeat: int) -> list[tuple[str, str, str, str]]:
    """MIDI parse times, ours against robopianist's loader, on ``n_files`` exported segments + the Rousseau files."""
    from robopianist.music import library
    from robopianist.music.midi_file import MidiFile

    from pianoverse.music import load_midi

    rows: list[tuple[str, str, str, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        tmpd = Path(tmp)
        rp = [s for s in cat.segments if s.source == "robopianist"]
        rest = sorted((s for s in cat.segments if s.source != "robopianist"), key=lambda s: s.id)
        chosen = (rp + rest)[:n_files]
        files = []
        for s in chosen:
            f = tmpd / f"{s.id}.mid"
            s.write_midi(str(f))
            files.append(f)
        data_dir = Path(library.__file__).parent / "data" / "rousseau"
        files += sorted(data_dir.glob("*.mid"))
        ours, theirs, n_notes = [], [], 0
        for f in files:
            load_midi(f)  # warm both code paths once (imports, caches)
            MidiFile.from_file(f)
            ours.append(_median_time(lambda f=f: load_midi(f), repeat))
            theirs.append(_median_time(lambda f=f: MidiFile.from_file(f), repeat))
            n_notes += len(load_midi(f).notes)
        mo, mt = statistics.median(ours), statistics.median(theirs)
        rows.append((f"MIDI parse, median per file ({len(files)} files, {n_notes} notes)", f"{mo * 1e3:.2f} ms",
                     f"{mt * 1e3:.2f} ms", f"ours {mt / mo:.1f}x faster" if mo < mt else f"ours {mo / mt:.1f}x slower"))  # fmt: skip
        rows.append(("MIDI parse, total", f"{sum(ours) * 1e3:.1f} ms", f"{sum(theirs) * 1e3:.1f} ms", ""))
    return rows


def print_rows(rows: list[tuple[str, str, str, str]]) -> None:
    w0 = max(len(r[0]) for r in rows)
    print(f"\n{'measurement':<{w0}}  {'pianoverse (mido)':>18}  {'robopianist loader':>18}  note")
    print("-" * (w0 + 60))
    for name, a, b, note in rows:
        print(f"{name:<{w0}}  {a:>18}  {b:>18}  {note}")
    print(f"\ncpu count {os.cpu_count()}, load average {os.getloadavg()[0]:.1f} (1 min)")


if __name__ == "__main__":
    main()
