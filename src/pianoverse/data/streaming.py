"""Streaming reads of a LeRobot v3.0 dataset, no cache: shuffled batches from whole-episode parquet shards.

Shards are runs of parquet row groups holding whole episodes; they are shuffled per epoch, dealt to ``rank``
/ DataLoader worker, decoded a few at a time into a shuffle buffer, and served as batches assembled by
:class:`~pianoverse.data.windows.WindowAssembler` (the same items as the memory-mapped reader).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import torch

from pianoverse.data.columns import Column, RowStore, column_to_numpy
from pianoverse.data.dataset_meta import DatasetMeta
from pianoverse.data.windows import WindowAssembler


@dataclass(frozen=True)
class Shard:
    """A run of row groups of one data file that holds whole episodes (rows ``start..stop`` absolute)."""

    file: Path
    row_groups: tuple[int, ...]
    start: int
    stop: int


def episode_shards(meta_root: str | Path) -> list[Shard]:
    """Split every data file at row-group boundaries that are also episode boundaries."""
    meta = DatasetMeta.load(Path(meta_root))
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
        self._meta = DatasetMeta.load(self.root)
        self._asm = WindowAssembler(
            self._meta, delta_timestamps, delta_indices, keys, tolerance_s, return_task
        )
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

    def _load(self, shards: Sequence[Shard]) -> RowStore:
        """Decode ``shards`` into one in-memory block per column (a single gather per key afterwards)."""
        widths = self._asm.widths
        parts: dict[str, list[np.ndarray]] = {k: [] for k in self._asm.load_keys}
        for sh in shards:
            t = pq.ParquetFile(sh.file).read_row_groups(
                list(sh.row_groups), columns=self._asm.load_keys, use_threads=False
            )
            for k in self._asm.load_keys:
                parts[k].append(column_to_numpy(t[k], widths[k]))
        cols = {k: Column(np.concatenate(v) if len(v) > 1 else v[0]) for k, v in parts.items()}
        offsets = np.r_[0, np.cumsum([s.stop - s.start for s in shards])[:-1]]
        return RowStore([s.start for s in shards], [s.stop for s in shards], [cols], offsets)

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
