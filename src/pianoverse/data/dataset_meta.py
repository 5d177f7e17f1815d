"""What the readers need to know about a LeRobot v3.0 dataset, from its ``meta/`` folder alone.

Read with pyarrow only (no ``datasets`` / ``lerobot`` import), so opening a reader stays cheap: the fps, the
features, the numeric data columns, every episode's row range and data file, the task strings and the data
files in LeRobot's load order.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


@dataclass
class DatasetMeta:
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
    def load(cls, root: Path) -> DatasetMeta:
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
        ep_from, ep_to, ep_file = _episode_ranges(ep_files)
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


def _episode_ranges(ep_files: Sequence[Path]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per episode index: first row, row after the last, and (data chunk, data file); -1 where absent."""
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
    return ep_from, ep_to, ep_file


def feature_widths(meta: DatasetMeta, keys: Sequence[str]) -> dict[str, int | None]:
    """Per key: the vector width, or None for a ``(1,)``-shaped feature (a scalar per row)."""
    return {
        k: (None if tuple(meta.features[k]["shape"]) == (1,) else int(meta.features[k]["shape"][0]))
        for k in keys
    }
