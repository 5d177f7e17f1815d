"""Write whole episodes into a LeRobot v3.0 dataset, in column batches instead of frame by frame.

``LeRobotDataset.add_frame`` + ``save_episode`` runs Python per frame and computes its statistics with a
per-dimension histogram loop. Here an episode arrives as column arrays, becomes one Arrow table and one parquet
row group, and its statistics come from a vectorised twin of that code (:mod:`pianoverse.data.episode_stats`).

The on-disk result follows LeRobot's own writer rule for rule (``dataset_writer.py``, ``dataset_metadata.py``):
same file names and chunk/file rollover (``data_files_size_in_mb``, ``chunks_size``), same parquet schema
(HF features metadata included), one row group per episode, the same ``meta/episodes`` columns (flushed every
``metadata_buffer_size`` episodes, :mod:`pianoverse.data.episodes_meta`), ``tasks.parquet``, ``info.json``,
and ``stats.json`` aggregated episode by episode with lerobot's ``aggregate_stats``. Differences, on purpose:

* every file is written to a hidden temp name and renamed into place when complete
  (:mod:`pianoverse.data.dataset_files`); ``info.json`` / ``stats.json`` / ``tasks.parquet`` are rewritten
  when a file completes and on ``close()``, not after every episode;
* ``stats.json`` lists its features in ``info.json`` order (lerobot's follows ``set`` order, which varies
  with ``PYTHONHASHSEED``), so a rebuild gives the same bytes;
  a crash therefore never leaves a half-written parquet/JSON file, but it can leave ``info.json`` ahead of
  the episode metadata; :meth:`EpisodeWriter.resume` refuses to append while temp files are left over
  (recovering such a dataset is not automated);
* the ``fingerprint`` that ``datasets`` stores in each data file's schema metadata is a content hash of
  the file's first episode here (``datasets`` hashes its in-memory table; neither is read back by anyone);
* several tasks in one episode are registered in first-appearance order (lerobot uses ``set`` order);
* only numeric features of shape ``(1,)`` or ``(D,)`` (no images / videos) — that is all RP1M++ has;
* parquet encoding of an episode runs in a helper thread while its statistics are computed.

Parquet encoding is configurable (:class:`~pianoverse.data.parquet_options.ParquetOptions`, re-exported here
with :data:`LEROBOT_PARQUET` and :data:`COMPACT_PARQUET`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pianoverse.atomic import is_temp
from pianoverse.data.dataset_files import (
    AtomicParquet,
    atomic_json,
    atomic_parquet_df,
    schema_with_fingerprint,
)
from pianoverse.data.episode_stats import DEFAULT_QUANTILES, EDGE_PADDING, NUM_QUANTILE_BINS, episode_stats
from pianoverse.data.episodes_meta import EpisodesMetaWriter
from pianoverse.data.parquet_options import COMPACT_PARQUET, LEROBOT_PARQUET, ParquetOptions

__all__ = [
    "COMPACT_PARQUET",
    "DEFAULT_QUANTILES",
    "EDGE_PADDING",
    "LEROBOT_PARQUET",
    "NUM_QUANTILE_BINS",
    "EpisodeWriter",
    "ParquetOptions",
    "episode_stats",
    "rp1m_features",
    "write_episodes",
]


class EpisodeWriter:
    """Append whole episodes to a LeRobot v3.0 dataset; use :meth:`create` or :meth:`resume`, then ``close()``.

    Example::

        with EpisodeWriter.create(root, "local/rp1m", fps=20, features=FEATURES) as w:
            w.add_episode({"observation.state": s, "action": a}, task="play song 0")
    """

    def __init__(
        self,
        meta: Any,
        parquet: ParquetOptions = LEROBOT_PARQUET,
        metadata_buffer_size: int = 10,
        background_write: bool = True,
    ):
        from lerobot.datasets.feature_utils import get_hf_features_from_features
        from lerobot.utils.constants import DEFAULT_FEATURES

        self._meta = meta
        self.root = Path(meta.root)
        self._features = meta.features
        for key, ft in self._features.items():
            if ft["dtype"] in {"image", "video", "string"} or len(ft["shape"]) != 1:
                raise ValueError(
                    f"{self.root}: feature {key!r} ({ft['dtype']}, shape {ft['shape']}) is not supported by the "
                    "batched writer (numeric features of shape (1,) or (D,) only)"
                )
        self._user_keys = [k for k in self._features if k not in DEFAULT_FEATURES]
        self._scalar = {k: tuple(ft["shape"]) == (1,) for k, ft in self._features.items()}
        self._schema = get_hf_features_from_features(self._features).arrow_schema
        self._parquet = parquet

        self._tasks: dict[str, int] = {}
        if meta.tasks is not None:
            self._tasks = {
                str(t): int(i) for t, i in zip(meta.tasks.index, meta.tasks["task_index"], strict=True)
            }
        self._tasks_dirty = False
        self._stats = meta.stats if meta.stats else None
        self._last_ep = meta.episodes[-1] if meta.episodes is not None and len(meta.episodes) > 0 else None

        # data-file state (dataset_writer.DatasetWriter._save_episode_data)
        self._data: AtomicParquet | None = None
        self._data_chunk_file: tuple[int, int] | None = None
        self._file_start_frame = 0
        self._next_frame = int(meta.total_frames)
        # the meta/episodes rows (dataset_metadata.LeRobotDatasetMetadata._save_episode_metadata)
        self._episodes_meta = EpisodesMetaWriter(self.root, meta, self._last_ep, metadata_buffer_size)
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="parquet") if background_write else None
        self._closed = False

    # -- construction ---------------------------------------------------------------------------------

    @classmethod
    def create(
        cls,
        root: str | Path,
        repo_id: str,
        fps: int,
        features: dict,
        robot_type: str | None = None,
        *,
        parquet: ParquetOptions = LEROBOT_PARQUET,
        chunks_size: int | None = None,
        data_files_size_in_mb: float | None = None,
        metadata_buffer_size: int = 10,
        background_write: bool = True,
    ) -> EpisodeWriter:
        """A new dataset at ``root`` (which must not exist), with lerobot's ``info.json``."""
        from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

        root = Path(root)
        if root.exists():
            raise FileExistsError(f"{root}: dataset root already exists; use EpisodeWriter.resume to append")
        meta = LeRobotDatasetMetadata.create(
            repo_id,
            fps,
            features,
            robot_type=robot_type,
            root=root,
            use_videos=False,
            chunks_size=chunks_size,
            data_files_size_in_mb=data_files_size_in_mb,
        )
        return cls(meta, parquet, metadata_buffer_size, background_write)

    @classmethod
    def resume(
        cls,
        root: str | Path,
        repo_id: str = "local/dataset",
        *,
        parquet: ParquetOptions = LEROBOT_PARQUET,
        metadata_buffer_size: int = 10,
        background_write: bool = True,
    ) -> EpisodeWriter:
        """Append to an existing dataset; like ``LeRobotDataset.resume`` new episodes start new files."""
        from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

        root = Path(root)
        if not (root / "meta" / "info.json").is_file():
            raise FileNotFoundError(f"{root}: no meta/info.json, not a LeRobot dataset")
        leftovers = sorted(str(p.relative_to(root)) for p in root.rglob(".*") if is_temp(p))
        if leftovers:
            raise RuntimeError(f"{root}: unfinished files from an interrupted write: {leftovers}")
        meta = LeRobotDatasetMetadata(repo_id, root=root)
        return cls(meta, parquet, metadata_buffer_size, background_write)

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def total_episodes(self) -> int:
        return int(self._meta.info.total_episodes)

    @property
    def total_frames(self) -> int:
        return int(self._meta.info.total_frames)

    # -- episodes -------------------------------------------------------------------------------------

    def _columns(
        self, columns: Mapping[str, Any], task: str | Sequence[str]
    ) -> tuple[dict[str, np.ndarray], list[str]]:
        """Validate one episode's user columns → (arrays, per-frame tasks)."""
        given, expected = set(columns) - {"task"}, set(self._user_keys)
        if given != expected:
            raise ValueError(
                f"{self.root}: episode features mismatch; missing {sorted(expected - given)}, "
                f"extra {sorted(given - expected)}"
            )
        out: dict[str, np.ndarray] = {}
        n = None
        for key in self._user_keys:
            ft = self._features[key]
            arr = columns[key]
            if hasattr(arr, "numpy"):
                arr = arr.numpy()
            arr = np.asarray(arr)
            if arr.dtype != np.dtype(ft["dtype"]):
                raise ValueError(
                    f"{self.root}: feature {key!r} has dtype {arr.dtype}, expected {ft['dtype']}"
                )
            shape = tuple(ft["shape"])
            if self._scalar[key] and arr.ndim == 2 and arr.shape[1] == 1:
                arr = arr[:, 0]
            want = () if self._scalar[key] else shape
            if arr.ndim != 1 + len(want) or tuple(arr.shape[1:]) != want:
                raise ValueError(
                    f"{self.root}: feature {key!r} has shape {arr.shape}, expected (n_frames, *{shape})"
                )
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(f"{self.root}: feature {key!r} has {arr.shape[0]} frames, others have {n}")
            out[key] = np.ascontiguousarray(arr)
        if "task" in columns:
            task = columns["task"]
        if not n:
            raise ValueError(f"{self.root}: empty episode")
        tasks = [task] * n if isinstance(task, str) else [str(t) for t in task]
        if len(tasks) != n:
            raise ValueError(f"{self.root}: {len(tasks)} task strings for {n} frames")
        return out, tasks

    def add_episode(self, columns: Mapping[str, Any], task: str | Sequence[str] = "") -> int:
        """Write one episode (column arrays ``(n, *shape)``; ``(n,)`` for shape-(1,) features) and its task.

        ``task`` is one string for the episode, or one per frame. Returns the episode index.
        """
        if self._closed:
            raise RuntimeError(f"{self.root}: writer is closed")
        cols, tasks = self._columns(columns, task)
        n = len(tasks)
        episode_index = self.total_episodes
        episode_tasks = list(dict.fromkeys(tasks))
        for t in episode_tasks:
            if t not in self._tasks:
                self._tasks[t] = len(self._tasks)
                self._tasks_dirty = True
        frame_index = np.arange(n, dtype=np.int64)
        cols["timestamp"] = frame_index / self._meta.fps  # float64, as lerobot's buffer (cast on write)
        cols["frame_index"] = frame_index
        cols["episode_index"] = np.full(n, episode_index, dtype=np.int64)
        cols["index"] = np.arange(self._next_frame, self._next_frame + n, dtype=np.int64)
        if len(episode_tasks) == 1:
            cols["task_index"] = np.full(n, self._tasks[episode_tasks[0]], dtype=np.int64)
        else:
            cols["task_index"] = np.array([self._tasks[t] for t in tasks], dtype=np.int64)
        cols = {k: cols[k] for k in self._features}  # lerobot's key order (stats order follows it)

        from lerobot.datasets.compute_stats import aggregate_stats

        ep_meta, pending = self._write_data(cols, n)  # parquet encoding runs in a thread (GIL released) ...
        try:
            ep_stats = episode_stats(cols, self._features)  # ... while the statistics are computed here
        finally:
            if pending is not None:
                pending.result()  # the caller may reuse its arrays once we return
        self._episodes_meta.add(episode_index, n, episode_tasks, ep_stats, ep_meta)
        self._stats = aggregate_stats([self._stats, ep_stats]) if self._stats is not None else ep_stats
        info = self._meta.info
        info.total_episodes += 1
        info.total_frames += n
        info.total_tasks = len(self._tasks)
        info.splits = {"train": f"0:{info.total_episodes}"}
        self._next_frame += n
        return episode_index

    def _table(self, cols: Mapping[str, np.ndarray]) -> pa.Table:
        arrays = []
        for field in self._schema:
            arr = cols[field.name]
            if pa.types.is_fixed_size_list(field.type):
                values = pa.array(arr.reshape(-1), type=field.type.value_type)
                arrays.append(pa.FixedSizeListArray.from_arrays(values, type=field.type))
            else:
                arrays.append(pa.array(arr, type=field.type))
        return pa.Table.from_arrays(arrays, schema=self._schema)

    def _write_data(self, cols: Mapping[str, np.ndarray], n: int) -> tuple[dict, Future | None]:
        """Append the episode to the current data file, rolling over exactly like lerobot.

        Returns the episode's data metadata and the pending write (None when writing inline)."""
        from lerobot.datasets.utils import update_chunk_file_indices

        info = self._meta.info
        global_index = self._next_frame
        if self._data_chunk_file is None:
            chunk_idx, file_idx = 0, 0
            self._file_start_frame = global_index
            if self._last_ep is not None:
                chunk_idx, file_idx = update_chunk_file_indices(
                    self._last_ep["data/chunk_index"], self._last_ep["data/file_index"], info.chunks_size
                )
        else:
            chunk_idx, file_idx = self._data_chunk_file
            size_mb = self._data.size_in_mb() if self._data is not None else 0.0
            in_file = global_index - self._file_start_frame
            per_frame = size_mb / in_file if in_file > 0 else 0
            if size_mb + per_frame * n >= info.data_files_size_in_mb:
                chunk_idx, file_idx = update_chunk_file_indices(chunk_idx, file_idx, info.chunks_size)
                self._close_data()
                self._file_start_frame = global_index
        table = self._table(cols)
        if self._data is None:
            path = self.root / info.data_path.format(chunk_index=chunk_idx, file_index=file_idx)
            schema = schema_with_fingerprint(self._schema, cols)
            self._data = AtomicParquet(path, schema, **self._parquet.writer_kwargs(schema))
        self._data_chunk_file = (chunk_idx, file_idx)
        table = table.replace_schema_metadata(self._data.writer.schema.metadata)
        pending = None
        if self._pool is not None:
            pending = self._pool.submit(self._data.write_table, table)
        else:
            self._data.write_table(table)
        meta = {
            "data/chunk_index": chunk_idx,
            "data/file_index": file_idx,
            "dataset_from_index": global_index,
            "dataset_to_index": global_index + n,
        }
        return meta, pending

    def _close_data(self) -> None:
        if self._data is not None:
            self._data.close()
            self._data = None
            self.flush()

    # -- metadata files -------------------------------------------------------------------------------

    def flush(self) -> None:
        """Rewrite ``info.json``, ``stats.json`` and (if new tasks) ``tasks.parquet``, each atomically."""
        import pandas as pd
        from lerobot.datasets.utils import DEFAULT_TASKS_PATH, INFO_PATH, STATS_PATH, serialize_dict

        if self._tasks_dirty:
            df = pd.DataFrame(
                {"task_index": list(self._tasks.values())}, index=pd.Index(list(self._tasks), name="task")
            )
            atomic_parquet_df(df, self.root / DEFAULT_TASKS_PATH)
            self._tasks_dirty = False
        atomic_json(self._meta.info.to_dict(), self.root / INFO_PATH)
        if self._stats is not None:
            atomic_json(serialize_dict(self._ordered_stats()), self.root / STATS_PATH)

    def _ordered_stats(self) -> dict[str, Any]:
        """The statistics in ``info.json`` feature order: lerobot's ``aggregate_stats`` builds its keys from a
        set, whose order follows ``PYTHONHASHSEED``; a fixed order makes ``stats.json`` the same bytes on every
        build of the same data (checksums and the Hub's content addressing depend on it)."""
        assert self._stats is not None
        order = [k for k in self._features if k in self._stats]
        return {k: self._stats[k] for k in order + sorted(set(self._stats) - set(order))}

    def close(self) -> None:
        """Finish the open data and metadata files and write the metadata; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._pool is not None:
            self._pool.shutdown(wait=True)
        if self._data is not None:
            self._data.close()
            self._data = None
        self._episodes_meta.close()
        self.flush()


def write_episodes(
    root: str | Path,
    repo_id: str,
    fps: int,
    features: dict,
    episodes: Iterable[Mapping[str, Any]],
    robot_type: str | None = None,
    *,
    parquet: ParquetOptions = LEROBOT_PARQUET,
    resume: bool = False,
    chunks_size: int | None = None,
    data_files_size_in_mb: float | None = None,
    progress: bool = False,
) -> int:
    """Write ``episodes`` (dicts of column arrays plus ``"task"``) to ``root``; returns the episodes written.

    ``resume=True`` appends to an existing dataset at ``root`` (its features must match ``features``).
    """
    if resume and Path(root).exists():
        writer = EpisodeWriter.resume(root, repo_id, parquet=parquet)
        given = {k: (v["dtype"], tuple(v["shape"])) for k, v in features.items()}
        have = {
            k: (writer._features[k]["dtype"], tuple(writer._features[k]["shape"])) for k in writer._user_keys
        }
        if given != have:
            writer.close()
            raise ValueError(f"{root}: features differ from the existing dataset's: {given} vs {have}")
    else:
        writer = EpisodeWriter.create(
            root,
            repo_id,
            fps,
            features,
            robot_type,
            parquet=parquet,
            chunks_size=chunks_size,
            data_files_size_in_mb=data_files_size_in_mb,
        )
    count = 0
    iterator: Iterable[Mapping[str, Any]] = episodes
    if progress:
        from rich.progress import track

        iterator = track(episodes, description=f"writing {root}")
    with writer:
        for ep in iterator:
            task = ep.get("task", "")
            writer.add_episode({k: v for k, v in ep.items() if k != "task"}, task=task)
            count += 1
    return count


def rp1m_features() -> dict[str, dict]:
    """LeRobot features of an RP1M++ episode: 76-d state, 1068-d environment state, 39-d action."""
    from pianoverse.env import layout

    return {
        "observation.state": {"dtype": "float32", "shape": (layout.AGENT_POS.size,), "names": None},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (layout.ENVIRONMENT_STATE.size,),
            "names": None,
        },
        "action": {"dtype": "float32", "shape": (layout.ACTION_DIM,), "names": None},
    }
