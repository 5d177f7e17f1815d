"""Rows -> LeRobot-identical batches: observation windows, action chunks, pads and tasks.

Item semantics follow ``lerobot/datasets/dataset_reader.py``:

* window rows ``clamp(index + delta, ep_start, ep_end - 1)``, ``<key>_is_pad = index + delta`` outside
  ``[ep_start, ep_end)`` (episode bounds from ``meta/episodes``), window keys replace the frame's value;
* ``(1,)``-shaped features are 0-d per item, ``(B,)`` per batch; floats come back ``float32`` and integers
  ``int64`` (what ``torch.tensor`` makes of the HF row's Python values); ``task`` is the string of
  ``meta/tasks.parquet`` row ``task_index``; key order as LeRobot's (columns, pads, ``task``).

Both readers (memory-mapped and streaming) assemble their batches here, from a
:class:`~pianoverse.data.columns.RowStore`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from pianoverse.data.columns import RowStore
from pianoverse.data.dataset_meta import DatasetMeta, feature_widths

INDEX_COLUMNS = ("index", "episode_index")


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


def torch_dtype_of(np_dtype: np.dtype) -> np.dtype:
    """What ``torch.tensor`` makes of a HF row's Python values: float → float32, int → int64."""
    if np_dtype.kind == "f":
        return np.dtype(np.float32)
    if np_dtype.kind in "iu":
        return np.dtype(np.int64)
    return np_dtype


class WindowAssembler:
    """Turns absolute rows into LeRobot-identical batches, given a :class:`RowStore`."""

    def __init__(
        self,
        meta: DatasetMeta,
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
        self.load_keys = list(dict.fromkeys([*self.out_keys, *self.delta, *INDEX_COLUMNS]))
        if return_task:
            self.load_keys = list(dict.fromkeys([*self.load_keys, "task_index"]))
        self.return_task = return_task and bool(meta.tasks)
        self.widths = feature_widths(meta, self.load_keys)
        self.tail = {k: (() if w is None else (w,)) for k, w in self.widths.items()}
        self.dtypes = {k: torch_dtype_of(np.dtype(meta.features[k]["dtype"])) for k in self.load_keys}

    def batch(self, store: RowStore, rows: np.ndarray) -> dict[str, Any]:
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
