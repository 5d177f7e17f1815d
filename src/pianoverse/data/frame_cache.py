"""The ``.npy`` cache of a LeRobot dataset's data files, which :class:`~pianoverse.data.loader.WindowedFrames`
memory-maps.

Each data parquet file is converted once, one row group at a time, into one ``.npy`` per column, in an
entry keyed by the file's size and parquet footer (content-addressed: a rewritten file gets a new entry).
Float columns whose every value is exactly 0.0 or 1.0 in a file (the RP1M goal rows) are stored as packed
bits beside the dense dims, which keeps the cache small for RP1M-shaped data.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pianoverse.atomic import atomic_dir
from pianoverse.data.columns import Column, binary_mask, column_to_numpy, long_runs
from pianoverse.data.dataset_meta import DatasetMeta, feature_widths

DEFAULT_CACHE_DIR = Path(
    os.environ.get("PIANOVERSE_FRAME_CACHE", Path.home() / ".cache" / "pianoverse" / "frames")
)
CACHE_FORMAT = 2  # bump when the cache layout changes


def file_fingerprint(path: Path) -> str:
    """Content key of a parquet file from its size and footer (schema, row groups, column statistics)."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        if size < 12:
            raise ValueError(f"{path}: too small to be a parquet file")
        f.seek(size - 8)
        tail = f.read(8)
        if tail[4:] != b"PAR1":
            raise ValueError(f"{path}: not a parquet file (no PAR1 footer)")
        footer_len = struct.unpack("<I", tail[:4])[0]
        f.seek(max(0, size - 8 - footer_len))
        footer = f.read(footer_len)
    h = hashlib.blake2b(digest_size=12)
    h.update(f"v{CACHE_FORMAT}:{size}:".encode())
    h.update(footer)
    return h.hexdigest()


def cache_files(
    meta: DatasetMeta, cache_dir: Path, keys: Sequence[str], pack_binary: bool, progress: bool = False
) -> tuple[list[Path], list[int], list[int]]:
    """The cache entry of every data file (built where missing or lacking one of ``keys``), with the
    absolute first row and the row after the last of each file."""
    entries: list[Path] = []
    starts, stops, row = [], [], 0
    files = meta.files
    if progress:
        from rich.progress import track

        files = track(files, description=f"caching {meta.root.name}")
    for path in files:
        n = pq.ParquetFile(path).metadata.num_rows
        entry = cache_dir / f"{file_fingerprint(path)}-{'p' if pack_binary else 'd'}"
        if not (entry / "done.json").is_file() or not entry_has_keys(entry, keys):
            if entry.exists():
                shutil.rmtree(entry)
            build_file_cache(path, entry, meta.columns, feature_widths(meta, meta.columns), pack_binary)
        entries.append(entry)
        starts.append(row)
        stops.append(row + n)
        row += n
    return entries, starts, stops


def entry_has_keys(entry: Path, keys: Sequence[str]) -> bool:
    done = json.loads((entry / "done.json").read_text())
    return set(keys) <= set(done.get("keys", []))


def build_file_cache(
    path: Path, entry: Path, keys: Sequence[str], widths: Mapping[str, int | None], pack_binary: bool
) -> None:
    """Convert one parquet file to ``.npy`` columns under ``entry``, one row group at a time.

    Written through :func:`pianoverse.atomic.atomic_dir` with ``replace=False``: when another process finished
    the same entry first, its copy is kept and this one dropped."""
    pf = pq.ParquetFile(path)
    n = pf.metadata.num_rows
    with atomic_dir(entry, replace=False) as tmp:
        masks = _binary_masks(pf, keys, widths) if pack_binary else {}
        outs: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
        for k in keys:
            arrow_type = pf.schema_arrow.field(k).type
            np_dtype = np.dtype((arrow_type.value_type if widths[k] else arrow_type).to_pandas_dtype())
            if k in masks and masks[k].any():
                m = masks[k]
                np.save(tmp / f"{k}.mask.npy", m)
                dense = np.lib.format.open_memmap(
                    tmp / f"{k}.dense.npy", "w+", np_dtype, (n, int((~m).sum()))
                )
                bits = np.lib.format.open_memmap(
                    tmp / f"{k}.bits.npy", "w+", np.uint8, (n, math.ceil(m.sum() / 8))
                )
                outs[k] = (dense, bits)
            else:
                shape = (n,) if widths[k] is None else (n, widths[k])
                outs[k] = (np.lib.format.open_memmap(tmp / f"{k}.npy", "w+", np_dtype, shape), None)
        _fill_columns(pf, keys, widths, masks, outs)
        del outs
        (tmp / "done.json").write_text(json.dumps({"rows": n, "source": str(path), "keys": list(keys)}))


def _binary_masks(
    pf: pq.ParquetFile, keys: Sequence[str], widths: Mapping[str, int | None]
) -> dict[str, np.ndarray]:
    """Per float vector column: which of its dims are 0/1 everywhere in this file (in long runs), to bit-pack."""
    floats = [k for k in keys if widths[k] and pf.schema_arrow.field(k).type.value_type == pa.float32()]
    if not floats:
        return {}
    masks = {k: np.ones(widths[k], bool) for k in floats}
    for rg in range(pf.num_row_groups):
        t = pf.read_row_group(rg, columns=floats, use_threads=False)
        for k in floats:
            masks[k] &= binary_mask(column_to_numpy(t[k], widths[k]))
    return {k: long_runs(m) for k, m in masks.items()}


def _fill_columns(
    pf: pq.ParquetFile,
    keys: Sequence[str],
    widths: Mapping[str, int | None],
    masks: Mapping[str, np.ndarray],
    outs: Mapping[str, tuple[np.ndarray, np.ndarray | None]],
) -> None:
    """Copy every row group into the memory-mapped columns (dense part + packed bits), then flush them."""
    row = 0
    for rg in range(pf.num_row_groups):
        t = pf.read_row_group(rg, columns=list(keys), use_threads=False)
        m_rows = t.num_rows
        for k in keys:
            x = column_to_numpy(t[k], widths[k])
            dense, bits = outs[k]
            if bits is None:
                dense[row : row + m_rows] = x
            else:
                m = masks[k]
                dense[row : row + m_rows] = x[:, ~m]
                bits[row : row + m_rows] = np.packbits(x[:, m] != 0, axis=1)
        row += m_rows
    for dense, bits in outs.values():
        dense.flush()
        if bits is not None:
            bits.flush()


def open_entry(entry: Path, keys: Sequence[str]) -> dict[str, Column]:
    """The columns ``keys`` of one cache entry, memory-mapped."""
    cols = {}
    for k in keys:
        if (entry / f"{k}.mask.npy").exists():
            cols[k] = Column(
                np.load(entry / f"{k}.dense.npy", mmap_mode="r"),
                np.load(entry / f"{k}.bits.npy", mmap_mode="r"),
                np.load(entry / f"{k}.mask.npy"),
            )
        else:
            cols[k] = Column(np.load(entry / f"{k}.npy", mmap_mode="r"))
    return cols
