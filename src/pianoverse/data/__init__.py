"""RP1M++ data: LeRobot v3.0 datasets, written in whole episodes and read as vectorised windows.

Submodules are imported lazily, so ``import pianoverse.data`` stays cheap (no torch, no lerobot):

* :mod:`pianoverse.data.writer` — :class:`EpisodeWriter`, :func:`write_episodes`, :class:`ParquetOptions`;
  with ``parquet_options`` (encodings), ``episode_stats`` (vectorised statistics), ``episodes_meta``
  (the ``meta/episodes`` rows) and ``dataset_files`` (atomic parquet / JSON files).
* :mod:`pianoverse.data.loader` — :class:`WindowedFrames` (map-style, memmapped) and
  :class:`WindowedIterableDataset` (parquet streaming, ``streaming``), both ``LeRobotDataset``-identical
  items; with ``dataset_meta`` (what ``meta/`` says), ``frame_cache`` (the ``.npy`` cache), ``columns``
  (row-addressed column storage) and ``windows`` (rows -> windows, pads and tasks).
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "EpisodeWriter": "writer",
    "ParquetOptions": "writer",
    "write_episodes": "writer",
    "LEROBOT_PARQUET": "writer",
    "COMPACT_PARQUET": "writer",
    "WindowedFrames": "loader",
    "WindowedIterableDataset": "loader",
    "SortedBatchSampler": "loader",
    "passthrough_collate": "loader",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
