"""``pianoverse songs``: list, show, export and import songs (segments); build the catalogue cache.

Contract (used by acceptance checks): ``songs list [--source NAME] [--split in|ood] [--json]``,
``songs import PATH... [--into DIR]`` (exit 1 when any file is rejected, one line per rejected file),
``songs show ID``, ``songs export ID --out FILE.mid``, ``songs build``, ``songs splits``.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from pianoverse.cli.common import FAILED, USAGE, fail, reported

songs_app = typer.Typer(help="Songs: MIDI files and the music21 corpus cut into segments with stable ids.",
                        no_args_is_help=True)  # fmt: skip


def register(app: typer.Typer) -> None:
    app.add_typer(songs_app, name="songs")


def _err(msg: str) -> None:
    typer.echo(msg, err=True)


def _catalogue(source: str | None, user_dir: Path | None, need_music21: bool = True):
    from pianoverse.music.catalog import Catalog, UserCatalogue, catalog

    if source == "user":
        return Catalog(UserCatalogue(user_dir).segments())
    if source in ("robopianist", "music21"):
        return catalog([source])
    srcs = ["robopianist", "music21"] if need_music21 else ["robopianist"]
    return catalog(srcs, user=user_dir or True)


def _find(seg_id: str, user_dir: Path | None, no_build: bool = False):
    from pianoverse.music import load_segment
    from pianoverse.music.catalog import UserCatalogue

    if user_dir is not None:
        for s in UserCatalogue(user_dir).segments():
            if s.id == seg_id:
                return s
    with reported():  # UnknownSegmentError: exit 2
        return load_segment(seg_id, build=not no_build)


@songs_app.command("list")
def list_cmd(
    source: str = typer.Option(
        None, "--source", help="robopianist, music21, user, or a collection (e.g. bach)."
    ),
    split: str = typer.Option(None, "--split", help="in or ood."),
    subset: str = typer.Option(None, "--subset", help="A named subset, e.g. train-12, ood-100."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list of segment objects."),
    limit: int = typer.Option(0, "--limit", help="Show at most this many (0: all)."),
    user_dir: Path = typer.Option(
        None, "--user-dir", help="User catalogue folder (default $PIANOVERSE_HOME/user)."
    ),
) -> None:
    """List segments (builds the music21 catalogue on first use unless --source robopianist/user)."""
    if split not in (None, "in", "ood"):
        fail(f"--split must be 'in' or 'ood', not {split!r}", USAGE)
    base = source if source in ("robopianist", "music21", "user") else None
    cat = _catalogue(base, user_dir)
    segs = cat.segments
    try:
        if source and base is None:
            segs = cat.select(source)
        if subset:
            keep = {s.id for s in cat.select(subset)}
            segs = [s for s in segs if s.id in keep]
    except (KeyError, ValueError) as e:
        fail(str(e.args[0] if e.args else e), USAGE)
    if split:
        segs = [s for s in segs if s.split == split]
    if limit:
        segs = segs[:limit]
    if as_json:
        typer.echo(json.dumps([s.meta() for s in segs], indent=1))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{len(segs)} segment(s)")
    for col in ("id", "source", "title", "start_s", "duration_s", "n_notes", "split"):
        t.add_column(col, overflow="fold")
    for s in segs:
        t.add_row(s.id, s.collection or s.source, s.title[:48], f"{s.start_s:.1f}", f"{s.duration_s:.1f}",
                  str(s.n_notes), s.split)  # fmt: skip
    Console().print(t)


@songs_app.command("show")
def show_cmd(
    seg_id: str = typer.Argument(..., metavar="ID"),
    user_dir: Path = typer.Option(None, "--user-dir"),
    no_build: bool = typer.Option(
        False, "--no-build", help="Do not build the music21 catalogue to find the id."
    ),
) -> None:
    """Show one segment's metadata and a summary of its notes."""
    s = _find(seg_id, user_dir, no_build)
    meta = s.meta()
    hands = s.hands
    meta.update(
        n_steps=s.n_steps,
        pitch_range=[int(s.pitch.min()), int(s.pitch.max())] if s.n_notes else None,
        left_notes=hands.count("left"),
        right_notes=hands.count("right"),
        sustain_intervals=len(s.sustain),
    )
    for k, v in meta.items():
        typer.echo(f"{k:>18}: {v}")


@songs_app.command("export")
def export_cmd(
    seg_id: str = typer.Argument(..., metavar="ID"),
    out: Path = typer.Option(..., "--out", help="Output .mid file."),
    user_dir: Path = typer.Option(None, "--user-dir"),
    no_build: bool = typer.Option(
        False, "--no-build", help="Do not build the music21 catalogue to find the id."
    ),
) -> None:
    """Write a segment as a MIDI file (one track per hand, 1 ms resolution)."""
    s = _find(seg_id, user_dir, no_build)
    s.write_midi(str(out))
    typer.echo(f"wrote {out} ({s.n_notes} notes, {s.duration_s:.1f} s)")


@songs_app.command("import")
def import_cmd(
    paths: list[Path] = typer.Argument(
        ..., metavar="PATH...", help="MIDI files or folders (searched recursively)."
    ),
    into: Path = typer.Option(None, "--into", help="User catalogue folder (default $PIANOVERSE_HOME/user)."),
) -> None:
    """Add MIDI files to the user catalogue. Exit 1 if any file is rejected (one line each)."""
    from pianoverse.music.catalog import UserCatalogue

    uc = UserCatalogue(into)
    results = uc.import_paths(paths)
    ok = [r for r in results if r.ok]
    bad = [r for r in results if not r.ok]
    for r in bad:
        _err(f"rejected {r.path}: {r.reason}")
    n_seg = sum(r.n_segments for r in ok)
    typer.echo(f"imported {len(ok)} file(s), {n_seg} segment(s) into {uc.dir}; rejected {len(bad)}")
    if not results:
        fail("no MIDI files found in the given paths")
    if bad:
        raise typer.Exit(FAILED)


@songs_app.command("build")
def build_cmd(
    rebuild: bool = typer.Option(False, "--rebuild", help="Rebuild even if cached."),
    processes: int = typer.Option(2, "--processes", "-j", help="Worker processes for the music21 corpus."),
    one_hand: bool = typer.Option(
        False, "--one-hand", help="Also add the folk melodies (one-hand segments)."
    ),
) -> None:
    """Build (or refresh) the cached default catalogue, with progress, and print what it holds."""
    from pianoverse.music.catalog import cache_path, load_source
    from pianoverse.music.segments import SegmentConfig

    for src in ("robopianist", "music21"):
        got = load_source(src, SegmentConfig(), one_hand=one_hand, rebuild=rebuild, progress=True,
                          processes=processes)  # fmt: skip
        assert got is not None
        segs, rep = got
        typer.echo(f"{src}: {len(segs)} segments ({sum(s.hands_used == 2 for s in segs)} two-hand), "
                   f"built in {rep.get('build_s', '?')} s -> {cache_path(src, one_hand=one_hand)}")  # fmt: skip
        for k in ("works", "works_skipped", "files_left_out", "segment_drops"):
            if k in rep:
                typer.echo(f"  {k}: {rep[k]}")


@songs_app.command("splits")
def splits_cmd(as_json: bool = typer.Option(False, "--json")) -> None:
    """Named subsets and split sizes of the default catalogue."""
    from pianoverse.music import catalog
    from pianoverse.music.splits import SPLITS_VERSION, SUBSETS

    cat = catalog()
    sizes = cat.subsets()
    counts = cat.counts()["split"]
    data = {
        "version": SPLITS_VERSION,
        "splits": {"in": counts.get("in", 0), "ood": counts.get("ood", 0)},
        "subsets": {
            k: {"split": SUBSETS[k][0], "wanted": SUBSETS[k][1], "size": v} for k, v in sizes.items()
        },
    }
    if as_json:
        typer.echo(json.dumps(data, indent=1))
        return
    typer.echo(f"splits {SPLITS_VERSION}: in={data['splits']['in']} ood={data['splits']['ood']} segments")
    for k, v in data["subsets"].items():
        typer.echo(f"  {k:<10} {v['split']:<4} {v['size']:>5} / {v['wanted']}")
