"""``pianoverse dataset verify DIR``: is this an intact RP1M(++) LeRobot v3.0 dataset?

Checks, each problem reported as ``<relative file>: <what is wrong>``:

* ``meta/info.json``: codebase version and the features of :mod:`pianoverse.data.features`;
* ``meta/pianoverse_checksums.json`` (written at build time): every listed file exists with its sha256 and size,
  and no unlisted file sits under ``data/`` or ``meta/``;
* every data parquet file reads completely (a truncated or corrupted file names itself) with the expected
  columns; per episode the frame count and global index range match ``meta/episodes``; episode indices are
  0..N-1 with no gap; totals match ``info.json``;
* ``meta/stats.json`` min / max / mean of every numeric feature agree with the data;
* ``meta/pianoverse_episodes.parquet`` has one row per episode whose song and length agree with LeRobot's
  metadata;
* the content (:mod:`pianoverse.data.quality`): no NaN / Inf, no duplicated or near-duplicate episodes, and no
  normaliser of the policies or of the relabel student that divides by a vanishing spread.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_write_json
from pianoverse.data import features as F
from pianoverse.data.build_record import BuildRecordError, read_build_record
from pianoverse.data.columns import column_array
from pianoverse.data.quality import ContentChecks, normaliser_problems
from pianoverse.music.selector import song_id_of_task

_SKIP_CHECKSUM = {F.CHECKSUMS_FILE}
_STATS_RTOL, _STATS_ATOL = 1e-4, 1e-5
_HASH_BLOCK = 1 << 20


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        while block := fh.read(_HASH_BLOCK):
            h.update(block)
    return h.hexdigest()


def _tracked_files(root: Path) -> list[str]:
    files = [p for d in ("data", "meta") for p in (root / d).rglob("*") if p.is_file()]
    return sorted(str(p.relative_to(root)) for p in files if str(p.relative_to(root)) not in _SKIP_CHECKSUM)


def write_checksums(root: Path) -> dict[str, Any]:
    """meta/pianoverse_checksums.json: sha256 and size of every file under data/ and meta/ (itself excluded)."""
    manifest = {
        "algorithm": "sha256",
        "files": {
            rel: {"sha256": sha256_file(root / rel), "bytes": (root / rel).stat().st_size}
            for rel in _tracked_files(root)
        },
    }
    atomic_write_json(root / F.CHECKSUMS_FILE, manifest, sort_keys=True)
    return manifest


def _check_checksums(root: Path, problems: list[str]) -> None:
    path = root / F.CHECKSUMS_FILE
    if not path.is_file():
        problems.append(f"{F.CHECKSUMS_FILE}: missing (the build writes it; cannot check file integrity)")
        return
    try:
        listed = json.loads(path.read_text())["files"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        problems.append(f"{F.CHECKSUMS_FILE}: unreadable manifest ({e})")
        return
    for rel, want in sorted(listed.items()):
        p = root / rel
        if not p.is_file():
            problems.append(f"{rel}: missing (listed in {F.CHECKSUMS_FILE})")
        elif p.stat().st_size != want["bytes"]:
            problems.append(
                f"{rel}: size {p.stat().st_size} B, expected {want['bytes']} B (truncated or modified)"
            )
        elif sha256_file(p) != want["sha256"]:
            problems.append(f"{rel}: sha256 mismatch (corrupted or modified)")
    for rel in sorted(set(_tracked_files(root)) - set(listed)):
        problems.append(f"{rel}: not listed in {F.CHECKSUMS_FILE} (unexpected file)")


def _check_info(root: Path, problems: list[str]) -> dict[str, Any] | None:
    path = root / "meta" / "info.json"
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        problems.append("meta/info.json: missing (not a LeRobot dataset)")
        return None
    except json.JSONDecodeError as e:
        problems.append(f"meta/info.json: invalid JSON ({e})")
        return None
    if info.get("codebase_version") != F.CODEBASE_VERSION:
        problems.append(
            f"meta/info.json: codebase_version {info.get('codebase_version')!r}, expected {F.CODEBASE_VERSION}"
        )
    have = info.get("features", {})
    for key, ft in F.dataset_features().items():
        got = have.get(key)
        if got is None:
            problems.append(f"meta/info.json: feature {key!r} missing")
        elif got.get("dtype") != ft["dtype"] or tuple(got.get("shape", ())) != tuple(ft["shape"]):
            problems.append(
                f"meta/info.json: feature {key!r} is {got.get('dtype')} {got.get('shape')}, expected {ft['dtype']} {list(ft['shape'])}"
            )
    return info


def _read_parquet(root: Path, rel: str, problems: list[str], columns: list[str] | None = None):
    import pyarrow.parquet as pq

    try:
        return pq.read_table(root / rel, columns=columns)
    except Exception as e:  # noqa: BLE001 - arrow raises many types for a damaged file
        problems.append(f"{rel}: unreadable parquet ({type(e).__name__}: {str(e).splitlines()[0][:200]})")
        return None


class _Stats:
    """Running min / max / sum / count of one numeric feature, per dimension."""

    def __init__(self) -> None:
        self.mn: np.ndarray | None = None
        self.mx: np.ndarray | None = None
        self.sum: np.ndarray | None = None
        self.n = 0

    def add(self, x: np.ndarray) -> None:
        x = x.astype(np.float64)
        if x.ndim == 1:
            x = x[:, None]
        mn, mx, s = x.min(0), x.max(0), x.sum(0)
        self.mn = mn if self.mn is None else np.minimum(self.mn, mn)
        self.mx = mx if self.mx is None else np.maximum(self.mx, mx)
        self.sum = s if self.sum is None else self.sum + s
        self.n += len(x)


def _check_data(
    root: Path, info: dict[str, Any], problems: list[str]
) -> tuple[dict[int, list[int]], dict[str, _Stats], ContentChecks]:
    """Read every data file fully; per episode [count, min index, max index, file]; running stats; content."""
    per_ep: dict[int, list[int]] = {}
    stats = {
        k: _Stats()
        for k, ft in info.get("features", {}).items()
        if ft.get("dtype") not in ("string", "image", "video")
    }
    content = ContentChecks(list(stats))
    expected_cols = set(info.get("features", {}))
    files = sorted(str(p.relative_to(root)) for p in (root / "data").rglob("*.parquet"))
    if not files:
        problems.append("data/: no parquet files")
    for rel in files:
        table = _read_parquet(root, rel, problems)
        if table is None:
            continue
        cols = set(table.column_names)
        if cols != expected_cols:
            problems.append(
                f"{rel}: columns differ from meta/info.json (missing {sorted(expected_cols - cols)}, extra {sorted(cols - expected_cols)})"
            )
            continue
        ep = column_array(table, "episode_index").astype(np.int64)
        idx = column_array(table, "index").astype(np.int64)
        for e in np.unique(ep):
            sel = idx[ep == e]
            rec = per_ep.setdefault(int(e), [0, int(sel.min()), int(sel.max())])
            rec[0] += len(sel)
            rec[1], rec[2] = min(rec[1], int(sel.min())), max(rec[2], int(sel.max()))
        for key, st in stats.items():
            st.add(column_array(table, key))
        content.add(table)
    return per_ep, stats, content


def _check_episodes(
    root: Path, info: dict[str, Any], per_ep: dict[int, list[int]], problems: list[str]
) -> list[dict]:
    import pyarrow as pa

    files = sorted(str(p.relative_to(root)) for p in (root / "meta" / "episodes").rglob("*.parquet"))
    tables = [t for rel in files if (t := _read_parquet(root, rel, problems)) is not None]
    if not files:
        problems.append("meta/episodes/: no episodes metadata")
    if not tables:
        return []
    rows = (
        pa.concat_tables(tables)
        .select(["episode_index", "length", "tasks", "dataset_from_index", "dataset_to_index"])
        .to_pylist()
    )
    rows.sort(key=lambda r: r["episode_index"])
    n = info.get("total_episodes")
    got = [r["episode_index"] for r in rows]
    if got != list(range(len(rows))):
        missing = sorted(set(range(max(got, default=-1) + 1)) - set(got))
        problems.append(f"meta/episodes: episode indices are not 0..{len(rows) - 1} (missing {missing[:10]})")
    if len(rows) != n:
        problems.append(f"meta/episodes: {len(rows)} episodes, meta/info.json says total_episodes={n}")
    total = sum(r["length"] for r in rows)
    if total != info.get("total_frames"):
        problems.append(
            f"meta/episodes: lengths sum to {total}, meta/info.json says total_frames={info.get('total_frames')}"
        )
    expect_from = 0
    for r in rows:
        e = r["episode_index"]
        if (
            r["dataset_from_index"] != expect_from
            or r["dataset_to_index"] - r["dataset_from_index"] != r["length"]
        ):
            problems.append(
                f"meta/episodes: episode {e} frame range [{r['dataset_from_index']}, {r['dataset_to_index']}) is not contiguous with length {r['length']}"
            )
        expect_from = r["dataset_to_index"]
        rec = per_ep.get(e)
        if rec is None:
            problems.append(f"data/: episode {e} has no frames (listed in meta/episodes)")
        elif (
            rec[0] != r["length"] or rec[1] != r["dataset_from_index"] or rec[2] != r["dataset_to_index"] - 1
        ):
            problems.append(
                f"data/: episode {e} has {rec[0]} frames at index {rec[1]}..{rec[2]}, meta/episodes says {r['length']} at {r['dataset_from_index']}..{r['dataset_to_index'] - 1}"
            )
    for e in sorted(set(per_ep) - set(got)):
        problems.append(f"data/: frames of episode {e}, which meta/episodes does not list")
    return rows


def _check_stats(root: Path, stats: dict[str, _Stats], problems: list[str]) -> None:
    path = root / "meta" / "stats.json"
    try:
        saved = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError) as e:
        problems.append(f"meta/stats.json: unreadable ({type(e).__name__})")
        return
    for key, st in stats.items():
        if st.n == 0:
            continue
        s = saved.get(key)
        if s is None:
            problems.append(f"meta/stats.json: no statistics for {key!r}")
            continue
        for name, value in (("min", st.mn), ("max", st.mx), ("mean", st.sum / st.n)):
            want = np.asarray(s.get(name, []), dtype=np.float64).reshape(-1)
            if want.shape != value.shape or not np.allclose(want, value, rtol=_STATS_RTOL, atol=_STATS_ATOL):
                problems.append(f"meta/stats.json: {key} {name} does not match the data")
                break


def _check_side_table(root: Path, rows: list[dict], problems: list[str]) -> None:
    rel = F.EPISODES_TABLE
    if not (root / rel).is_file():
        problems.append(f"{rel}: missing (per-episode song / specialist / seed / F1)")
        return
    table = _read_parquet(root, rel, problems)
    if table is None:
        return
    missing = [c for c in F.EPISODE_COLUMNS if c not in table.column_names]
    if missing:
        problems.append(f"{rel}: missing columns {missing}")
        return
    side = table.to_pylist()
    if [r["episode_index"] for r in side] != list(range(len(side))):
        problems.append(f"{rel}: episode_index is not 0..{len(side) - 1} in order")
    if len(side) != len(rows):
        problems.append(f"{rel}: {len(side)} rows, meta/episodes lists {len(rows)} episodes")
    for s, r in zip(side, rows, strict=False):
        if s["length"] != r["length"] or [s["song_id"]] != [song_id_of_task(t) for t in r["tasks"]]:
            problems.append(
                f"{rel}: episode {s['episode_index']} says song {s['song_id']!r} / {s['length']} frames, "
                f"meta/episodes says {list(r['tasks'])} / {r['length']}"
            )
            break
        if s["label_source"] not in F.LABEL_SOURCES:
            problems.append(f"{rel}: episode {s['episode_index']} has label_source {s['label_source']!r}")
            break


def verify(root: str | Path, checksums: bool = True, normalisers: bool = True) -> list[str]:
    """All problems found in the dataset at ``root`` (empty list: it is intact and fit to train on).

    ``normalisers=False`` skips building the policies' processors (the only check that imports LeRobot)."""
    root = Path(root)
    if not root.is_dir():
        return [f"{root}: not a directory"]
    problems: list[str] = []
    info = _check_info(root, problems)
    if checksums:
        _check_checksums(root, problems)
    if info is None:
        return problems
    per_ep, stats, content = _check_data(root, info, problems)
    rows = _check_episodes(root, info, per_ep, problems)
    _check_stats(root, stats, problems)
    problems += content.problems()
    if normalisers:
        problems += normaliser_problems(root)
    _check_side_table(root, rows, problems)
    try:
        read_build_record(root, required=True)
    except BuildRecordError as e:
        problems.append(str(e).removeprefix(f"{root}/"))  # like every problem here: relative to the dataset
    return problems
