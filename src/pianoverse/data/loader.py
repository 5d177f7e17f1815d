"""Vectorised, out-of-core reading of LeRobot v3.0 datasets with observation windows and action chunks.

``LeRobotDataset[i]`` spends Python per item (HF row formatting, ``torch.tensor`` per value, a list
comprehension per delta). :class:`WindowedFrames` gives the same tensors from contiguous column arrays:
one numpy fancy-index per key per batch, with LeRobot's item semantics (:mod:`pianoverse.data.windows`).

Two storage back ends, both bounded in memory:

* :class:`WindowedFrames` (map-style, random access, here): ``np.memmap`` gathers from the ``.npy`` cache of
  the data files (:mod:`pianoverse.data.frame_cache`); the OS page cache is the only cache.
* :class:`~pianoverse.data.streaming.WindowedIterableDataset` (streaming, no cache): shuffled batches from
  whole-episode parquet shards (:mod:`pianoverse.data.streaming`).

For a ``torch.utils.data.DataLoader``, pass ``collate_fn=passthrough_collate``: the DataLoader then calls
``WindowedFrames.__getitems__`` once per batch (one gather), and plain ``DistributedSampler`` /
``accelerate`` sharding of the batch sampler keep working.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pianoverse.data.columns import MIN_PACKED_RUN, RowStore, resident_file_bytes
from pianoverse.data.dataset_meta import DatasetMeta
from pianoverse.data.frame_cache import (
    CACHE_FORMAT,
    DEFAULT_CACHE_DIR,
    build_file_cache,
    cache_files,
    file_fingerprint,
    open_entry,
)
from pianoverse.data.streaming import Shard, WindowedIterableDataset, episode_shards
from pianoverse.data.windows import WindowAssembler, delta_timestamps_to_indices

__all__ = [
    "CACHE_FORMAT",
    "DEFAULT_CACHE_DIR",
    "MIN_PACKED_RUN",
    "Shard",
    "SortedBatchSampler",
    "WindowedFrames",
    "WindowedIterableDataset",
    "build_file_cache",
    "delta_timestamps_to_indices",
    "episode_shards",
    "file_fingerprint",
    "passthrough_collate",
]


class SortedBatchSampler(torch.utils.data.BatchSampler):
    """``BatchSampler`` whose batches are sorted: the same sets of frames, gathered file by file in order
    (slice copies, sequential page access). The order of frames inside a batch carries no meaning in SGD."""

    def __iter__(self) -> Iterator[list[int]]:
        for batch in super().__iter__():
            yield sorted(batch)


def passthrough_collate(batch: Any) -> Any:
    """``collate_fn`` for DataLoaders over :class:`WindowedFrames`: the batch is already assembled."""
    return batch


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
        self._meta = DatasetMeta.load(self.root)
        self._asm = WindowAssembler(
            self._meta, delta_timestamps, delta_indices, keys, tolerance_s, return_task
        )
        self.cache_dir = Path(cache_dir) if cache_dir is not None else DEFAULT_CACHE_DIR
        self.pack_binary = pack_binary
        self.entries, self._starts, self._stops = cache_files(
            self._meta, self.cache_dir, self._asm.load_keys, pack_binary, progress
        )
        self.num_rows = self._stops[-1]
        self._store: RowStore | None = None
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

    @property
    def store(self) -> RowStore:
        if self._store is None:  # opened lazily, so DataLoader workers map the files themselves
            cols = [open_entry(e, self._asm.load_keys) for e in self.entries]
            self._store = RowStore(self._starts, self._stops, cols)
            self._resident0 = resident_file_bytes()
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
            resident = resident_file_bytes()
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
