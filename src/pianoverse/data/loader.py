"""Vectorised, out-of-core reading of LeRobot v3.0 datasets with observation windows and action chunks.

``LeRobotDataset[i]`` spends Python per item (HF row formatting, ``torch.tensor`` per value, a list
comprehension per delta). :class:`WindowedFrames` gives the same tensors from contiguous column arrays:
one numpy fancy-index per key per batch. Item semantics follow ``lerobot/datasets/dataset_reader.py``:

* window rows ``clamp(index + delta, ep_start, ep_end - 1)``, ``<key>_is_pad = index + delta`` outside
  ``[ep_start, ep_end)`` (episode bounds from ``meta/episodes``), window keys replace the frame's value;
* ``(1,)``-shaped features are 0-d per item, ``(B,)`` per batch; floats come back ``float32`` and integers
  ``int64`` (what ``torch.tensor`` makes of the HF row's Python values); ``task`` is the string of
  ``meta/tasks.parquet`` row ``task_index``; key order as LeRobot's (columns, pads, ``task``).

Two storage back ends, both bounded in memory:

* :class:`WindowedFrames` (map-style, random access): each data parquet file is converted once, one row
  group at a time, into ``.npy`` columns in a cache directory keyed by the file's size and parquet footer
  (content-addressed: a rewritten file gets a new entry). Float columns whose every value is exactly 0.0
  or 1.0 in a file (the RP1M goal rows) are stored as packed bits, so the cache is ~5× smaller than
  float32 for our layout. Reads are ``np.memmap`` gathers; the OS page cache is the only cache.
* :class:`WindowedIterableDataset` (streaming, no cache): shards are runs of parquet row groups holding
  whole episodes; they are shuffled per epoch, dealt to ``rank`` / DataLoader worker, decoded a few at a
  time into a shuffle buffer, and served as batches with the same assembly code.

For a ``torch.utils.data.DataLoader``, pass ``collate_fn=passthrough_collate``: the DataLoader then calls
``WindowedFrames.__getitems__`` once per batch (one gather), and plain ``DistributedSampler`` /
``accelerate`` sharding of the batch sampler keep working.
"""

from __future__ import annotations

import hashlib
import json
import math
import mmap
import os
import shutil
import struct
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from pianoverse.atomic import atomic_dir

DEFAULT_CACHE_DIR = Path(
    os.environ.get("PIANOVERSE_FRAME_CACHE", Path.home() / ".cache" / "pianoverse" / "frames")
)
CACHE_FORMAT = 2  # bump when the cache layout changes
_INDEX_COLUMNS = ("index", "episode_index")
_ONE_F32 = np.float32(1.0).view(np.uint32)


# ---------------------------------------------------------------------------------------------------------
# Dataset description (meta/ only; no datasets / lerobot import needed)
# ---------------------------------------------------------------------------------------------------------


@dataclass
class _Meta:
    root: Path
    fps: int
    features: dict[str, dict]
    columns: list[str]  # data columns, in info.json feature order
    ep_from: np.ndarray  # indexed by episode_index
    ep_to: np.ndarray
    ep_file: np.ndarray  # (E, 2): data chunk, file
    tasks: list[str]  # by task_index (row position in tasks.parquet, as LeRobot's iloc)
    files: list[Path]  # data files in LeRobot's load order

    @classmethod
    def load(cls, root: Path) -> _Meta:
        info_path = root / "meta" / "info.json"
        if not info_path.is_file():
            raise FileNotFoundError(f"{root}: no meta/info.json, not a LeRobot v3.0 dataset")
        info = json.loads(info_path.read_text())
        if not str(info.get("codebase_version", "")).startswith("v3"):
            raise ValueError(f"{info_path}: codebase_version {info.get('codebase_version')!r}, need v3.x")
        features = info["features"]
        columns = [k for k, ft in features.items() if ft["dtype"] not in ("video", "image")]
        for k in columns:
            if features[k]["dtype"] == "string" or len(features[k]["shape"]) > 1:
                raise ValueError(
                    f"{info_path}: feature {k!r} ({features[k]['dtype']}, {features[k]['shape']}) unsupported"
                )
        ep_files = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
        if not ep_files:
            raise FileNotFoundError(f"{root}: no meta/episodes/*/*.parquet")
        cols = [
            "episode_index",
            "dataset_from_index",
            "dataset_to_index",
            "data/chunk_index",
            "data/file_index",
        ]
        eps = pa.concat_tables([pq.read_table(p, columns=cols) for p in ep_files])
        e_idx = eps["episode_index"].to_numpy()
        n_eps = int(e_idx.max()) + 1
        ep_from = np.full(n_eps, -1, np.int64)
        ep_to = np.full(n_eps, -1, np.int64)
        ep_file = np.full((n_eps, 2), -1, np.int64)
        ep_from[e_idx] = eps["dataset_from_index"].to_numpy()
        ep_to[e_idx] = eps["dataset_to_index"].to_numpy()
        ep_file[e_idx, 0] = eps["data/chunk_index"].to_numpy()
        ep_file[e_idx, 1] = eps["data/file_index"].to_numpy()
        tasks_path = root / "meta" / "tasks.parquet"
        tasks: list[str] = []
        if tasks_path.is_file():
            t = pq.read_table(tasks_path)
            name = "task" if "task" in t.column_names else t.column_names[-1]
            tasks = [str(x) for x in t[name].to_pylist()]
        files = sorted((root / "data").glob("*/*.parquet"))
        if not files:
            raise FileNotFoundError(f"{root}: no data/*/*.parquet")
        return cls(root, int(info["fps"]), features, columns, ep_from, ep_to, ep_file, tasks, files)


def _resident_file_bytes() -> int:
    """File-backed resident bytes of this process (``/proc/self/statm`` "shared"); 0 where unavailable."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[2]) * mmap.PAGESIZE
    except (OSError, IndexError, ValueError):
        return 0


def _torch_dtype_of(np_dtype: np.dtype) -> np.dtype:
    """What ``torch.tensor`` makes of a HF row's Python values: float → float32, int → int64."""
    if np_dtype.kind == "f":
        return np.dtype(np.float32)
    if np_dtype.kind in "iu":
        return np.dtype(np.int64)
    return np_dtype


# ---------------------------------------------------------------------------------------------------------
# Column storage: per-file arrays (memmaps or in memory), row-addressable across files
# ---------------------------------------------------------------------------------------------------------


# pack only runs of >= 32 adjacent 0/1 dims (the goal block), so gathers stay slice copies
MIN_PACKED_RUN = 32


class _Column:
    """One column of one file: a dense array, or its 0/1 dims as packed bits plus the other dims dense."""

    def __init__(self, dense: np.ndarray, bits: np.ndarray | None = None, mask: np.ndarray | None = None):
        self.maps = [m for m in (dense, bits) if isinstance(m, np.memmap)]
        self.dense = dense.view(np.ndarray) if isinstance(dense, np.memmap) else dense
        self.bits = bits.view(np.ndarray) if isinstance(bits, np.memmap) else bits
        self.mask = mask
        self.runs: list[tuple[int, int, bool, int]] = []  # (out_start, out_stop, packed?, src_start)
        if mask is not None:
            n_bits = n_dense = 0
            edges = np.flatnonzero(np.diff(np.r_[-1, mask.astype(np.int8), -1])) if len(mask) else []
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                packed = bool(mask[a])
                self.runs.append((int(a), int(b), packed, n_bits if packed else n_dense))
                if packed:
                    n_bits += b - a
                else:
                    n_dense += b - a
            self.n_bits = n_bits

    def take(self, rows: np.ndarray, dtype: np.dtype, tail: tuple[int, ...]) -> np.ndarray:
        if self.mask is None:
            x = self.dense[rows]
            return x if x.dtype == dtype else x.astype(dtype)
        out = np.empty((len(rows), *tail), dtype)
        d = self.dense[rows]
        u = np.unpackbits(self.bits[rows], axis=1, count=self.n_bits)
        for a, b, packed, src in self.runs:
            out[:, a:b] = u[:, src : src + b - a] if packed else d[:, src : src + b - a]
        return out


class _Store:
    """Columns of consecutive row segments (files or shards) addressed by absolute row."""

    def __init__(
        self,
        starts: Sequence[int],
        stops: Sequence[int],
        columns: Sequence[Mapping[str, _Column]],
        offsets: Sequence[int] | None = None,
    ):
        """``columns``: one mapping per segment, or (with ``offsets``) one for all segments concatenated,
        segment i starting at local row ``offsets[i]``."""
        self.starts = np.asarray(starts, np.int64)
        self.stops = np.asarray(stops, np.int64)
        self.columns = list(columns)
        self.offsets = None if offsets is None else np.asarray(offsets, np.int64)

    def release_pages(self) -> None:
        """Drop this process's mapped pages (they stay in the OS page cache): bounds RSS out of core."""
        for cols in self.columns:
            for col in cols.values():
                for m in col.maps:
                    mm = getattr(m, "_mmap", None)
                    if mm is not None and hasattr(mmap, "MADV_DONTNEED"):
                        mm.madvise(mmap.MADV_DONTNEED)

    def take(self, key: str, rows: np.ndarray, dtype: np.dtype, tail: tuple[int, ...]) -> np.ndarray:
        rows = np.asarray(rows, np.int64).ravel()
        if len(self.starts) == 1:
            lo, hi = (int(rows.min()), int(rows.max())) if len(rows) else (0, -1)
            if len(rows) and (lo < self.starts[0] or hi >= self.stops[0]):
                raise IndexError(f"rows {lo}..{hi} outside the loaded data")
            return self.columns[0][key].take(rows - self.starts[0], dtype, tail)
        seg = np.searchsorted(self.starts, rows, side="right") - 1
        if len(rows) and (seg.min() < 0 or np.any(rows >= self.stops[seg])):
            raise IndexError(f"rows outside the loaded data ({rows.min()}..{rows.max()})")
        if self.offsets is not None:
            return self.columns[0][key].take(rows - self.starts[seg] + self.offsets[seg], dtype, tail)
        first, last = (int(seg.min()), int(seg.max())) if len(rows) else (0, 0)
        if first == last:
            return self.columns[first][key].take(rows - self.starts[first], dtype, tail)
        out = np.empty((len(rows), *tail), dtype)
        if np.all(seg[1:] >= seg[:-1]):  # rows grouped by segment (sorted batches): slice copies
            cuts = np.r_[0, np.flatnonzero(np.diff(seg)) + 1, len(rows)]
            for a, b in zip(cuts[:-1], cuts[1:], strict=True):
                s = int(seg[a])
                out[a:b] = self.columns[s][key].take(rows[a:b] - self.starts[s], dtype, tail)
            return out
        order = np.argsort(seg, kind="stable")
        cuts = np.flatnonzero(np.diff(seg[order])) + 1
        for part in np.split(order, cuts):
            s = int(seg[part[0]])
            out[part] = self.columns[s][key].take(rows[part] - self.starts[s], dtype, tail)
        return out


def _column_to_numpy(col: pa.ChunkedArray | pa.Array, width: int | None) -> np.ndarray:
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    if arr.null_count:
        raise ValueError(f"column {arr.type} has nulls; LeRobot numeric features have none")
    if width is None:
        return arr.to_numpy(zero_copy_only=False)
    return arr.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)


def _binary_mask(x: np.ndarray) -> np.ndarray:
    """Dims of a float32 (n, D) block whose values are all exactly +0.0 or 1.0 (bit patterns)."""
    bits = x.view(np.uint32)
    return np.all((bits == 0) | (bits == _ONE_F32), axis=0)


def _long_runs(mask: np.ndarray, min_run: int = MIN_PACKED_RUN) -> np.ndarray:
    """``mask`` with runs of True shorter than ``min_run`` cleared."""
    out = np.zeros_like(mask)
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if b - a >= min_run:
            out[a:b] = True
    return out


# ---------------------------------------------------------------------------------------------------------
# The npy cache of one parquet file
# ---------------------------------------------------------------------------------------------------------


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


def _widths(meta: _Meta, keys: Sequence[str]) -> dict[str, int | None]:
    return {
        k: (None if tuple(meta.features[k]["shape"]) == (1,) else int(meta.features[k]["shape"][0]))
        for k in keys
    }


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
            masks[k] &= _binary_mask(_column_to_numpy(t[k], widths[k]))
    return {k: _long_runs(m) for k, m in masks.items()}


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
            x = _column_to_numpy(t[k], widths[k])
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


def _open_entry(entry: Path, keys: Sequence[str]) -> dict[str, _Column]:
    cols = {}
    for k in keys:
        if (entry / f"{k}.mask.npy").exists():
            cols[k] = _Column(
                np.load(entry / f"{k}.dense.npy", mmap_mode="r"),
                np.load(entry / f"{k}.bits.npy", mmap_mode="r"),
                np.load(entry / f"{k}.mask.npy"),
            )
        else:
            cols[k] = _Column(np.load(entry / f"{k}.npy", mmap_mode="r"))
    return cols


# ---------------------------------------------------------------------------------------------------------
# Shared item assembly
# ---------------------------------------------------------------------------------------------------------


def delta_timestamps_to_indices(
    delta_timestamps: Mapping[str, Sequence[float]], fps: int, tolerance_s: float = 1e-4
) -> dict[str, list[int]]:
    """lerobot's ``check_delta_timestamps`` + ``get_delta_indices`` (feature_utils.py), without importing lerobot."""
    bad = {
        k: [t for t in ts if abs(t * fps - round(t * fps)) / fps > tolerance_s]
        for k, ts in delta_timestamps.items()
    }
    bad = {k: v for k, v in bad.items() if v}
    if bad:
        raise ValueError(f"delta_timestamps not multiples of 1/{fps} s (tolerance {tolerance_s} s): {bad}")
    return {k: [round(t * fps) for t in ts] for k, ts in delta_timestamps.items()}


class _Assembler:
    """Turns absolute rows into LeRobot-identical batches, given a :class:`_Store`."""

    def __init__(
        self,
        meta: _Meta,
        delta_timestamps: Mapping[str, Sequence[float]] | None,
        delta_indices: Mapping[str, Sequence[int]] | None,
        keys: Sequence[str] | None,
        tolerance_s: float,
        return_task: bool,
    ):
        if delta_timestamps is not None and delta_indices is not None:
            raise ValueError("pass delta_timestamps or delta_indices, not both")
        if delta_timestamps is not None:
            delta_indices = delta_timestamps_to_indices(delta_timestamps, meta.fps, tolerance_s)
        self.meta = meta
        self.delta = {k: np.asarray(v, np.int64) for k, v in (delta_indices or {}).items()}
        for k in self.delta:
            if k not in meta.columns:
                raise ValueError(
                    f"{meta.root}: delta key {k!r} is not a data column; columns: {meta.columns}"
                )
        out_keys = list(meta.columns) if keys is None else list(keys)
        for k in out_keys:
            if k not in meta.columns:
                raise ValueError(f"{meta.root}: key {k!r} is not a data column; columns: {meta.columns}")
        self.out_keys = [k for k in meta.columns if k in out_keys or k in self.delta]  # LeRobot's order
        self.load_keys = list(dict.fromkeys([*self.out_keys, *self.delta, *_INDEX_COLUMNS]))
        if return_task:
            self.load_keys = list(dict.fromkeys([*self.load_keys, "task_index"]))
        self.return_task = return_task and bool(meta.tasks)
        self.widths = _widths(meta, self.load_keys)
        self.tail = {k: (() if w is None else (w,)) for k, w in self.widths.items()}
        self.dtypes = {k: _torch_dtype_of(np.dtype(meta.features[k]["dtype"])) for k in self.load_keys}

    def batch(self, store: _Store, rows: np.ndarray) -> dict[str, Any]:
        rows = np.asarray(rows, np.int64)
        take = {
            k: store.take(k, rows, self.dtypes[k], self.tail[k])
            for k in self.load_keys
            if k not in self.delta
        }
        out: dict[str, Any] = {}
        pads: dict[str, torch.Tensor] = {}
        if self.delta:
            index = take["index"] if "index" in take else store.take("index", rows, np.dtype(np.int64), ())
            ep = (
                take["episode_index"]
                if "episode_index" in take
                else store.take("episode_index", rows, np.dtype(np.int64), ())
            )
            start = self.meta.ep_from[ep][:, None]
            stop = self.meta.ep_to[ep][:, None]
            for key, d in self.delta.items():
                q = index[:, None] + d[None, :]
                pads[f"{key}_is_pad"] = torch.from_numpy((q < start) | (q >= stop))
                q = np.minimum(np.maximum(q, start), stop - 1)
                vals = store.take(key, q, self.dtypes[key], self.tail[key])
                take[key] = vals.reshape(len(rows), len(d), *self.tail[key])
        for k in self.out_keys:
            out[k] = torch.from_numpy(take[k])
        out.update(pads)
        if self.return_task:
            out["task"] = [self.meta.tasks[int(t)] for t in take["task_index"]]
        return out


class SortedBatchSampler(torch.utils.data.BatchSampler):
    """``BatchSampler`` whose batches are sorted: the same sets of frames, gathered file by file in order
    (slice copies, sequential page access). The order of frames inside a batch carries no meaning in SGD."""

    def __iter__(self) -> Iterator[list[int]]:
        for batch in super().__iter__():
            yield sorted(batch)


def passthrough_collate(batch: Any) -> Any:
    """``collate_fn`` for DataLoaders over :class:`WindowedFrames`: the batch is already assembled."""
    return batch


# ---------------------------------------------------------------------------------------------------------
# Map-style: memmapped cache, random access
# ---------------------------------------------------------------------------------------------------------


class WindowedFrames(torch.utils.data.Dataset):
    """Random-access frames of a LeRobot v3.0 dataset, equal to ``LeRobotDataset(..., delta_timestamps)[i]``.

    ``frames[i]`` is one item; ``frames.get_batch(indices)`` (and ``__getitems__``, used by DataLoader) is
    the collated batch from one vectorised gather per key. ``episodes`` selects episodes like LeRobot's
    argument (rows stay in storage order). ``keys`` limits the returned columns (windows and pads of
    ``delta`` keys are always returned). ``max_resident_mb`` bounds the mapped pages this process keeps
    resident (checked after each batch; released with ``madvise(MADV_DONTNEED)``, the page cache keeps them).
    """

    def __init__(
        self,
        root: str | Path,
        delta_timestamps: Mapping[str, Sequence[float]] | None = None,
        *,
        delta_indices: Mapping[str, Sequence[int]] | None = None,
        keys: Sequence[str] | None = None,
        episodes: Sequence[int] | None = None,
        cache_dir: str | Path | None = None,
        pack_binary: bool = True,
        tolerance_s: float = 1e-4,
        return_task: bool = True,
        progress: bool = False,
        max_resident_mb: float | None = None,
    ):
        self.root = Path(root)
        self.max_resident_mb = max_resident_mb
        self._resident0 = 0
        self._meta = _Meta.load(self.root)
        self._asm = _Assembler(self._meta, delta_timestamps, delta_indices, keys, tolerance_s, return_task)
        self.cache_dir = Path(cache_dir) if cache_dir is not None else DEFAULT_CACHE_DIR
        self.pack_binary = pack_binary
        self.entries: list[Path] = []
        starts, stops, row = [], [], 0
        files = self._meta.files
        if progress:
            from rich.progress import track

            files = track(files, description=f"caching {self.root.name}")
        for path in files:
            n = pq.ParquetFile(path).metadata.num_rows
            entry = self.cache_dir / f"{file_fingerprint(path)}-{'p' if pack_binary else 'd'}"
            if not (entry / "done.json").is_file() or not self._entry_has(entry, self._asm.load_keys):
                if entry.exists():
                    shutil.rmtree(entry)
                build_file_cache(
                    path, entry, self._meta.columns, _widths(self._meta, self._meta.columns), pack_binary
                )
            self.entries.append(entry)
            starts.append(row)
            stops.append(row + n)
            row += n
        self._starts, self._stops = starts, stops
        self.num_rows = row
        self._store: _Store | None = None
        self._check_index()
        if episodes is None:
            self._rows = None
        else:
            sel = sorted(set(int(e) for e in episodes))
            bad = [e for e in sel if e >= len(self._meta.ep_from) or self._meta.ep_from[e] < 0]
            if bad:
                raise ValueError(f"{self.root}: episodes {bad} are not in the dataset")
            ranges = sorted((int(self._meta.ep_from[e]), int(self._meta.ep_to[e])) for e in sel)
            self._rows = np.concatenate([np.arange(a, b) for a, b in ranges]).astype(np.int64)

    @property
    def rows(self) -> np.ndarray | None:
        """The absolute dataset row of each item when ``episodes`` selects a subset (None: item i is row i)."""
        return self._rows

    @staticmethod
    def _entry_has(entry: Path, keys: Sequence[str]) -> bool:
        done = json.loads((entry / "done.json").read_text())
        return set(keys) <= set(done.get("keys", []))

    @property
    def store(self) -> _Store:
        if self._store is None:  # opened lazily, so DataLoader workers map the files themselves
            cols = [_open_entry(e, self._asm.load_keys) for e in self.entries]
            self._store = _Store(self._starts, self._stops, cols)
            self._resident0 = _resident_file_bytes()
        return self._store

    def _check_index(self) -> None:
        """LeRobot treats ``index`` as the row position; refuse datasets where it is not."""
        for start, stop, entry in zip(self._starts, self._stops, self.entries, strict=True):
            idx = np.load(entry / "index.npy", mmap_mode="r")
            if len(idx) and (idx[0] != start or idx[-1] != stop - 1):
                raise ValueError(
                    f"{self.root}: 'index' of {entry} runs {idx[0]}..{idx[-1]}, rows are {start}..{stop - 1}"
                )

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_store"] = None
        return state

    @property
    def fps(self) -> int:
        return self._meta.fps

    @property
    def keys(self) -> list[str]:
        return list(self._asm.out_keys)

    def __len__(self) -> int:
        return self.num_rows if self._rows is None else len(self._rows)

    def get_batch(self, indices: np.ndarray | Sequence[int]) -> dict[str, Any]:
        """The collated batch for dataset positions ``indices`` (what default_collate of items gives)."""
        idx = np.asarray(indices, np.int64)
        n = len(self)
        if idx.size and (idx.min() < -n or idx.max() >= n):
            raise IndexError(f"index out of range for {n} frames")
        idx = np.where(idx < 0, idx + n, idx)
        rows = idx if self._rows is None else self._rows[idx]
        out = self._asm.batch(self.store, rows)
        if self.max_resident_mb is not None:
            resident = _resident_file_bytes()
            if resident - self._resident0 > self.max_resident_mb * 2**20:
                self.store.release_pages()
        return out

    def __getitems__(self, indices: Sequence[int]) -> dict[str, Any]:
        return self.get_batch(np.asarray(indices, np.int64))

    def __getitem__(self, i: int) -> dict[str, Any]:
        b = self.get_batch(np.array([int(i)]))
        return {k: v[0] for k, v in b.items()}

    def dataloader(
        self,
        batch_size: int,
        *,
        shuffle: bool = True,
        drop_last: bool = False,
        num_workers: int = 0,
        rank: int = 0,
        world_size: int = 1,
        seed: int = 0,
        **kwargs: Any,
    ) -> torch.utils.data.DataLoader:
        """A DataLoader doing one gather per batch; with ``world_size > 1`` each rank sees its own shard."""
        sampler: torch.utils.data.Sampler | None = None
        if world_size > 1:
            sampler = torch.utils.data.DistributedSampler(
                self, num_replicas=world_size, rank=rank, shuffle=shuffle, seed=seed, drop_last=drop_last
            )
        elif shuffle:
            sampler = torch.utils.data.RandomSampler(self, generator=torch.Generator().manual_seed(seed))
        if sampler is None:
            sampler = torch.utils.data.SequentialSampler(self)
        batches = SortedBatchSampler(sampler, batch_size, drop_last)
        return torch.utils.data.DataLoader(
            self,
            batch_sampler=batches,
            num_workers=num_workers,
            collate_fn=passthrough_collate,
            persistent_workers=num_workers > 0,
            **kwargs,
        )


# ---------------------------------------------------------------------------------------------------------
# Streaming: whole-episode parquet shards, no cache
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Shard:
    """A run of row groups of one data file that holds whole episodes (rows ``start..stop`` absolute)."""

    file: Path
    row_groups: tuple[int, ...]
    start: int
    stop: int


def episode_shards(meta_root: str | Path) -> list[Shard]:
    """Split every data file at row-group boundaries that are also episode boundaries."""
    meta = _Meta.load(Path(meta_root))
    shards: list[Shard] = []
    row = 0
    ep_starts = set(meta.ep_from[meta.ep_from >= 0].tolist()) | set(meta.ep_to[meta.ep_to >= 0].tolist())
    for path in meta.files:
        md = pq.ParquetFile(path).metadata
        groups: list[int] = []
        start = row
        for rg in range(md.num_row_groups):
            groups.append(rg)
            row += md.row_group(rg).num_rows
            if row in ep_starts or rg == md.num_row_groups - 1:
                shards.append(Shard(path, tuple(groups), start, row))
                groups, start = [], row
    return shards


class WindowedIterableDataset(torch.utils.data.IterableDataset):
    """Shuffled batches streamed from parquet shards; memory ≈ ``buffer_shards`` decoded shards.

    Shards are permuted with ``seed + epoch`` (call :meth:`set_epoch`), dealt round-robin to
    ``rank`` × DataLoader worker, and rows are shuffled within the buffer. Use with
    ``DataLoader(ds, batch_size=None, num_workers=...)``. Each yielded batch equals LeRobot's items for
    its rows (``batch["index"]`` says which).
    """

    def __init__(
        self,
        root: str | Path,
        batch_size: int,
        delta_timestamps: Mapping[str, Sequence[float]] | None = None,
        *,
        delta_indices: Mapping[str, Sequence[int]] | None = None,
        keys: Sequence[str] | None = None,
        buffer_shards: int = 8,
        shuffle: bool = True,
        drop_last: bool = False,
        rank: int = 0,
        world_size: int = 1,
        seed: int = 0,
        tolerance_s: float = 1e-4,
        return_task: bool = True,
    ):
        self.root = Path(root)
        self._meta = _Meta.load(self.root)
        self._asm = _Assembler(self._meta, delta_timestamps, delta_indices, keys, tolerance_s, return_task)
        self.shards = episode_shards(self.root)
        self.batch_size, self.buffer_shards, self.shuffle, self.drop_last = (
            batch_size,
            buffer_shards,
            shuffle,
            drop_last,
        )
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} outside world_size {world_size}")
        self.rank, self.world_size, self.seed, self.epoch = rank, world_size, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def my_shards(self, worker_id: int = 0, num_workers: int = 1) -> list[Shard]:
        order = np.arange(len(self.shards))
        if self.shuffle:
            order = np.random.default_rng(self.seed + self.epoch).permutation(order)
        slot, n_slots = self.rank * num_workers + worker_id, self.world_size * num_workers
        return [self.shards[i] for i in order[slot::n_slots]]

    def _load(self, shards: Sequence[Shard]) -> _Store:
        """Decode ``shards`` into one in-memory block per column (a single gather per key afterwards)."""
        widths = self._asm.widths
        parts: dict[str, list[np.ndarray]] = {k: [] for k in self._asm.load_keys}
        for sh in shards:
            t = pq.ParquetFile(sh.file).read_row_groups(
                list(sh.row_groups), columns=self._asm.load_keys, use_threads=False
            )
            for k in self._asm.load_keys:
                parts[k].append(_column_to_numpy(t[k], widths[k]))
        cols = {k: _Column(np.concatenate(v) if len(v) > 1 else v[0]) for k, v in parts.items()}
        offsets = np.r_[0, np.cumsum([s.stop - s.start for s in shards])[:-1]]
        return _Store([s.start for s in shards], [s.stop for s in shards], [cols], offsets)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        info = torch.utils.data.get_worker_info()
        wid, nw = (info.id, info.num_workers) if info is not None else (0, 1)
        shards = self.my_shards(wid, nw)
        rng = np.random.default_rng((self.seed, self.epoch, self.rank, wid))
        carry: dict[str, Any] | None = None  # assembled rows left over from the previous buffer
        for i in range(0, len(shards), self.buffer_shards):
            group = sorted(shards[i : i + self.buffer_shards], key=lambda s: s.start)
            store = self._load(group)
            rows = np.concatenate([np.arange(s.start, s.stop) for s in group])
            if self.shuffle:
                rows = rng.permutation(rows)
            pos = 0
            if carry is not None:
                need = self.batch_size - _batch_len(carry)
                yield _concat(carry, self._asm.batch(store, rows[:need]))
                pos, carry = min(need, len(rows)), None
            while len(rows) - pos >= self.batch_size:
                yield self._asm.batch(store, rows[pos : pos + self.batch_size])
                pos += self.batch_size
            if pos < len(rows):
                carry = self._asm.batch(store, rows[pos:])
            del store
        if carry is not None and not self.drop_last:
            yield carry


def _batch_len(batch: Mapping[str, Any]) -> int:
    return len(next(iter(batch.values())))


def _concat(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (a[k] + b[k]) if isinstance(a[k], list) else torch.cat([a[k], b[k]]) for k in a}
