"""Column storage for the readers: per-file arrays (memmaps or in memory), addressed by absolute dataset row.

A :class:`Column` is one column of one file, either dense or with its 0/1 dimensions bit-packed (the goal
rows of RP1M-shaped data); a :class:`RowStore` puts the columns of consecutive row segments (cached files, or
decoded streaming shards) behind one ``take(key, rows)`` that gathers with numpy fancy indexing.
"""

from __future__ import annotations

import mmap
from collections.abc import Mapping, Sequence

import numpy as np
import pyarrow as pa

# pack only runs of >= 32 adjacent 0/1 dims (the goal block), so gathers stay slice copies
MIN_PACKED_RUN = 32
_ONE_F32 = np.float32(1.0).view(np.uint32)


def column_array(table: pa.Table, name: str) -> np.ndarray:
    """A parquet column as a numpy array; fixed-size list columns become (rows, size)."""
    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        return col.flatten().to_numpy(zero_copy_only=False).reshape(len(col), col.type.list_size)
    return col.to_numpy(zero_copy_only=False)


class Column:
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


class RowStore:
    """Columns of consecutive row segments (files or shards) addressed by absolute row."""

    def __init__(
        self,
        starts: Sequence[int],
        stops: Sequence[int],
        columns: Sequence[Mapping[str, Column]],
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


def column_to_numpy(col: pa.ChunkedArray | pa.Array, width: int | None) -> np.ndarray:
    """An Arrow column as numpy: ``(n,)`` for a scalar feature, ``(n, width)`` for a fixed-size list."""
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    if arr.null_count:
        raise ValueError(f"column {arr.type} has nulls; LeRobot numeric features have none")
    if width is None:
        return arr.to_numpy(zero_copy_only=False)
    return arr.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)


def binary_mask(x: np.ndarray) -> np.ndarray:
    """Dims of a float32 (n, D) block whose values are all exactly +0.0 or 1.0 (bit patterns)."""
    bits = x.view(np.uint32)
    return np.all((bits == 0) | (bits == _ONE_F32), axis=0)


def long_runs(mask: np.ndarray, min_run: int = MIN_PACKED_RUN) -> np.ndarray:
    """``mask`` with runs of True shorter than ``min_run`` cleared."""
    out = np.zeros_like(mask)
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if b - a >= min_run:
            out[a:b] = True
    return out


def resident_file_bytes() -> int:
    """File-backed resident bytes of this process (``/proc/self/statm`` "shared"); 0 where unavailable."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[2]) * mmap.PAGESIZE
    except (OSError, IndexError, ValueError):
        return 0
