"""The ``meta/episodes`` files of a dataset being written, as ``LeRobotDatasetMetadata`` writes them.

One row per episode (its tasks, length, row range, data file and flattened statistics), buffered and flushed
every ``buffer_size`` episodes into ``meta/episodes/chunk-*/file-*.parquet``, with lerobot's file and chunk
rollover (``_save_episode_metadata`` in ``dataset_metadata.py``, rule for rule).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pianoverse.data.dataset_files import AtomicParquet


class EpisodesMetaWriter:
    """Appends episode rows to ``meta/episodes``; ``meta`` is the dataset's ``LeRobotDatasetMetadata``,
    ``last_ep`` its last episode row before this writer (None for a new dataset)."""

    def __init__(self, root: Path, meta: Any, last_ep: Any, buffer_size: int):
        self.root = root
        self._meta = meta
        self._last_ep = last_ep
        self._buffer_size = buffer_size
        self._buffer: list[dict] = []
        self._writer: AtomicParquet | None = None
        self._latest: dict | None = None

    def add(self, episode_index: int, n: int, tasks: list[str], ep_stats: dict, ep_meta: dict) -> None:
        """``LeRobotDatasetMetadata.save_episode`` → ``_save_episode_metadata``, rule for rule."""
        from lerobot.datasets.utils import DEFAULT_EPISODES_PATH, update_chunk_file_indices
        from lerobot.utils.utils import flatten_dict

        info = self._meta.info
        d: dict[str, Any] = {"episode_index": episode_index, "tasks": tasks, "length": n, **ep_meta}
        d.update(flatten_dict({"stats": ep_stats}))
        if self._latest is None:
            chunk_idx, file_idx = 0, 0
            if self._last_ep is not None:
                chunk_idx, file_idx = update_chunk_file_indices(
                    self._last_ep["meta/episodes/chunk_index"],
                    self._last_ep["meta/episodes/file_index"],
                    info.chunks_size,
                )
                d["dataset_from_index"] = int(self._last_ep["dataset_to_index"])
            else:
                d["dataset_from_index"] = 0
        else:
            chunk_idx = self._latest["meta/episodes/chunk_index"]
            file_idx = self._latest["meta/episodes/file_index"]
            path = (
                self.root / DEFAULT_EPISODES_PATH.format(chunk_index=chunk_idx, file_index=file_idx)
                if self._writer is None
                else self._writer.tmp
            )
            if path.exists():
                size_mb = path.stat().st_size / (1024**2)
                latest_num = self._latest["episode_index"]  # sic: lerobot divides by the episode index
                per = size_mb / latest_num if latest_num > 0 else 0.0
                if size_mb + per * n >= info.data_files_size_in_mb:
                    self.flush()
                    chunk_idx, file_idx = update_chunk_file_indices(chunk_idx, file_idx, info.chunks_size)
                    self.close()
            d["dataset_from_index"] = self._latest["dataset_to_index"]
        d["dataset_to_index"] = d["dataset_from_index"] + n
        d["meta/episodes/chunk_index"] = chunk_idx
        d["meta/episodes/file_index"] = file_idx
        self._buffer.append(d)
        self._latest = d
        if len(self._buffer) >= self._buffer_size:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows to the open episodes file (opening it on the first rows)."""
        from lerobot.datasets.utils import DEFAULT_EPISODES_PATH

        if not self._buffer:
            return
        combined: dict[str, list] = {}
        for ep in self._buffer:
            for key, val in ep.items():
                combined.setdefault(key, []).append(val.tolist() if isinstance(val, np.ndarray) else val)
        table = pa.Table.from_pydict(combined)
        if self._writer is None:
            first = self._buffer[0]
            path = self.root / DEFAULT_EPISODES_PATH.format(
                chunk_index=first["meta/episodes/chunk_index"], file_index=first["meta/episodes/file_index"]
            )
            self._writer = AtomicParquet(path, table.schema, compression="snappy", use_dictionary=True)
        else:
            table = table.select(self._writer.writer.schema.names)
        self._writer.write_table(table)
        self._buffer.clear()

    def close(self) -> None:
        """Flush and finish the open episodes file; the next rows start a new one."""
        self.flush()
        if self._writer is not None:
            self._writer.close()
            self._writer = None
