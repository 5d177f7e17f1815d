"""Write whole episodes into a LeRobot v3.0 dataset, in column batches instead of frame by frame.

``LeRobotDataset.add_frame`` + ``save_episode`` runs Python per frame and spends most of its time in the
per-dimension histogram loop of ``compute_stats.RunningQuantileStats`` (≈0.45 s per 550-frame episode of
our 1068-d ``observation.environment_state``). Here an episode arrives as column arrays, becomes one Arrow
table and one parquet row group, and its statistics come from a vectorised twin of that histogram code
(same bin edges, same interpolation, bit-identical on float32 data; tested against lerobot's).

The on-disk result follows LeRobot's own writer rule for rule (``dataset_writer.py``, ``dataset_metadata.py``):
same file names and chunk/file rollover (``data_files_size_in_mb``, ``chunks_size``), same parquet schema
(HF features metadata included), one row group per episode, the same ``meta/episodes`` columns (flushed every
``metadata_buffer_size`` episodes), ``tasks.parquet``, ``info.json``, and ``stats.json`` aggregated
episode by episode with lerobot's ``aggregate_stats``. Differences, on purpose:

* every file is written to a hidden temp name and renamed into place when complete (:mod:`pianoverse.atomic`);
  ``info.json`` / ``stats.json`` / ``tasks.parquet`` are rewritten when a file completes and on ``close()``,
  not after every episode;
  a crash therefore never leaves a half-written parquet/JSON file, but it can leave ``info.json`` ahead of
  the episode metadata; :meth:`EpisodeWriter.resume` refuses to append while temp files are left over
  (recovering such a dataset is not automated);
* the ``fingerprint`` that ``datasets`` stores in each data file's schema metadata is a content hash of
  the file's first episode here (``datasets`` hashes its in-memory table; neither is read back by anyone);
* several tasks in one episode are registered in first-appearance order (lerobot uses ``set`` order);
* only numeric features of shape ``(1,)`` or ``(D,)`` (no images / videos) — that is all RP1M++ has;
* parquet encoding of an episode runs in a helper thread while its statistics are computed.

Parquet encoding is configurable (:class:`ParquetOptions`); :data:`LEROBOT_PARQUET` reproduces lerobot's
``snappy`` + dictionary defaults, :data:`COMPACT_PARQUET` (zstd-9, byte-stream-split floats) is the
smallest setting measured that still writes fast (``benchmarks/data_path.py``; figures in
``docs/results/data_path.md``). Any of them stays readable by ``LeRobotDataset`` and ``datasets``.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pianoverse.atomic import atomic_file, is_temp

# RunningQuantileStats constants [lerobot/datasets/compute_stats.py:27-40]
NUM_QUANTILE_BINS = 5000
EDGE_PADDING = 1e-10
DEFAULT_QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)

_INDEX_KEYS = ("index", "episode_index", "task_index")


# ---------------------------------------------------------------------------------------------------------
# Parquet options
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParquetOptions:
    """How data parquet files are encoded (the meta/ files always use lerobot's defaults).

    ``dictionary``: ``"all"`` (lerobot), ``"none"``, or ``"non_float"`` (dictionary only for integer columns).
    ``byte_stream_split``: BYTE_STREAM_SPLIT for float columns — the byte planes of smooth trajectories
    and of 0/1 goal rows compress far better under zstd than interleaved floats.
    """

    compression: str = "snappy"
    compression_level: int | None = None
    dictionary: Literal["all", "none", "non_float"] = "all"
    byte_stream_split: bool = False
    data_page_size: int | None = None

    def writer_kwargs(self, schema: pa.Schema) -> dict[str, Any]:
        floats = [_leaf_path(f) for f in schema if _is_float_field(f)]
        non_floats = [_leaf_path(f) for f in schema if not _is_float_field(f)]
        kwargs: dict[str, Any] = {"compression": self.compression}
        if self.compression_level is not None:
            kwargs["compression_level"] = self.compression_level
        if self.dictionary == "all":
            kwargs["use_dictionary"] = True
        elif self.dictionary == "none":
            kwargs["use_dictionary"] = False
        else:
            kwargs["use_dictionary"] = non_floats
        if self.byte_stream_split and floats:
            kwargs["use_byte_stream_split"] = floats
        if self.data_page_size is not None:
            kwargs["data_page_size"] = self.data_page_size
        return kwargs


def _leaf_path(field: pa.Field) -> str:
    """Parquet column path of a (list-nested) Arrow field, e.g. ``action.list.element``."""
    path, t = field.name, field.type
    while pa.types.is_list(t) or pa.types.is_fixed_size_list(t) or pa.types.is_large_list(t):
        path, t = f"{path}.list.element", t.value_type
    return path


def _is_float_field(field: pa.Field) -> bool:
    t = field.type
    while pa.types.is_list(t) or pa.types.is_fixed_size_list(t) or pa.types.is_large_list(t):
        t = t.value_type
    return pa.types.is_floating(t)


LEROBOT_PARQUET = ParquetOptions()  # dataset_writer.py: compression="snappy", use_dictionary=True
# zstd + byte-stream-split floats, dictionary kept for integer columns: the smallest files at a write speed that
# keeps up with the rollouts on RP1M-shaped data (benchmarks/data_path.py, docs/results/data_path.md).
COMPACT_PARQUET = ParquetOptions(
    compression="zstd", compression_level=9, dictionary="non_float", byte_stream_split=True
)


# ---------------------------------------------------------------------------------------------------------
# Vectorised per-episode statistics (lerobot's RunningQuantileStats on one batch, without the Python loop)
# ---------------------------------------------------------------------------------------------------------


class _SortedRows:
    """Per-dimension sorted values answering "how many are < x[d]" for every dimension d at once."""

    def __init__(self, batch: np.ndarray):
        self.rows = np.sort(batch.T, axis=1)  # (D, n), each row sorted

    def column(self, m: int) -> np.ndarray:
        return self.rows[:, m]

    def count_less(self, x: np.ndarray) -> np.ndarray:
        return (self.rows < x.astype(self.rows.dtype)[:, None]).sum(axis=1)


class _Edges:
    """Bin edges ``np.linspace(min - 1e-10, max + 1e-10, NB + 1)`` per dimension, evaluated on demand.

    Reproduces numpy's linspace arithmetic element by element (``j * step + start``, or
    ``j / div * delta + start`` when the step is 0, last edge = stop), so edges are bit-identical.
    """

    def __init__(self, mn: np.ndarray, mx: np.ndarray):
        self.start = mn - EDGE_PADDING
        self.stop = mx + EDGE_PADDING
        self.dtype = np.result_type(self.start, self.stop, float(NUM_QUANTILE_BINS + 1))
        self.start = self.start.astype(self.dtype)
        self.stop = self.stop.astype(self.dtype)
        self.delta = self.stop - self.start
        self.step = self.delta / NUM_QUANTILE_BINS
        self.zero = self.step == 0

    def __call__(self, j: np.ndarray) -> np.ndarray:
        jf = j.astype(self.dtype)
        y = np.where(self.zero, (jf / NUM_QUANTILE_BINS) * self.delta, jf * self.step) + self.start
        return np.where(j == NUM_QUANTILE_BINS, self.stop, y).astype(self.dtype)

    def first_greater(self, v: np.ndarray) -> np.ndarray:
        """``np.searchsorted(edges, v, side="right")`` per row: arithmetic guess, then exact correction."""
        with np.errstate(divide="ignore", invalid="ignore"):
            guess = np.floor((v.astype(np.float64) - self.start) / self.step) + 1
        guess = np.where(self.zero | ~np.isfinite(guess), NUM_QUANTILE_BINS + 1, guess)
        j = np.clip(guess, 0, NUM_QUANTILE_BINS + 1).astype(np.int64)
        while True:  # edges[j-1] must be <= v
            bad = (j > 0) & (self(np.maximum(j - 1, 0)) > v)
            if not bad.any():
                break
            j -= bad
        while True:  # edges[j] must be > v
            bad = (j <= NUM_QUANTILE_BINS) & (self(np.minimum(j, NUM_QUANTILE_BINS)) <= v)
            if not bad.any():
                return j
            j += bad


def _single_batch_stats(batch: np.ndarray, quantiles: Sequence[float]) -> dict[str, np.ndarray]:
    """``RunningQuantileStats().update(batch); get_statistics()`` for one (n, D) batch, n >= 2."""
    batch = batch.astype(np.result_type(batch.dtype, np.float32), copy=False)
    n = batch.shape[0]
    mean = np.mean(batch, axis=0)
    mean_sq = np.mean(batch**2, axis=0)
    mn = np.min(batch, axis=0)
    mx = np.max(batch, axis=0)
    std = np.sqrt(np.maximum(0, mean_sq - mean**2))
    stats = {"min": mn.copy(), "max": mx.copy(), "mean": mean.copy(), "std": std, "count": np.array([n])}

    edges = _Edges(mn, mx)
    sorted_rows = _SortedRows(batch)
    last = NUM_QUANTILE_BINS - 1
    for q in quantiles:
        target = q * n
        m = max(int(np.ceil(target)) - 1, 0)
        v = sorted_rows.column(m)
        # idx = first bin whose cumulative count reaches target (np.searchsorted(cumsum, target))
        idx = np.minimum(edges.first_greater(v), NUM_QUANTILE_BINS) - 1
        idx = np.clip(idx, 0, last)
        e_lo = edges(idx)
        e_hi = edges(idx + 1)
        count_before = sorted_rows.count_less(e_lo).astype(np.float64)
        count_upto = np.where(idx < last, sorted_rows.count_less(e_hi), n).astype(np.float64)
        count_in_bin = count_upto - count_before
        with np.errstate(divide="ignore", invalid="ignore"):
            fraction = (target - count_before) / count_in_bin
        value = e_lo + fraction * (e_hi - e_lo)
        value = np.where(count_in_bin == 0, e_lo.astype(np.float64), value)
        value = np.where(idx == 0, e_lo.astype(np.float64), value)
        stats[f"q{int(q * 100):02d}"] = np.asarray(value, np.float64)
    return stats


def episode_stats(episode: Mapping[str, np.ndarray], features: Mapping[str, dict]) -> dict[str, dict]:
    """``lerobot.datasets.compute_stats.compute_episode_stats`` for numeric features, vectorised.

    Reuses lerobot's reshaping helpers; only the histogram/quantile loop is replaced.
    """
    from lerobot.datasets import compute_stats as cs

    out: dict[str, dict] = {}
    for key, data in episode.items():
        if features[key]["dtype"] in {"string", "language", "image", "video"}:
            if features[key]["dtype"] in {"image", "video"}:
                raise ValueError(
                    f"feature {key!r}: image/video features are not supported by the batched writer"
                )
            continue
        keepdims = data.ndim == 1
        reshaped, sample_count = cs._prepare_array_for_stats(data, 0)
        if reshaped.shape[0] < 2:
            out[key] = cs.get_feature_stats(
                data, axis=0, keepdims=keepdims, quantile_list=list(DEFAULT_QUANTILES)
            )
            continue
        stats = _single_batch_stats(reshaped, DEFAULT_QUANTILES)
        stats["count"] = np.array([sample_count])
        out[key] = cs._reshape_stats_by_axis(stats, 0, keepdims, data.shape)
    return out


# ---------------------------------------------------------------------------------------------------------
# Atomic file helpers
# ---------------------------------------------------------------------------------------------------------


def _atomic_json(obj: Any, path: Path) -> None:
    from lerobot.utils.io_utils import write_json

    with atomic_file(path) as tmp:
        write_json(obj, tmp)


def _atomic_parquet_df(df: Any, path: Path) -> None:
    with atomic_file(path) as tmp:
        df.to_parquet(tmp)


class _AtomicParquet:
    """A ``pq.ParquetWriter`` on :func:`atomic_file`'s temp path, which becomes ``path`` on ``close()``."""

    def __init__(self, path: Path, schema: pa.Schema, **kwargs: Any):
        self.path = path
        self._file = atomic_file(path)
        self.tmp = self._file.__enter__()
        try:
            self.writer = pq.ParquetWriter(self.tmp, schema=schema, **kwargs)
        except BaseException:
            self._file.__exit__(*sys.exc_info())
            raise

    def write_table(self, table: pa.Table) -> None:
        self.writer.write_table(table)

    def size_in_mb(self) -> float:
        return self.tmp.stat().st_size / (1024**2)

    def close(self) -> None:
        self.writer.close()
        self._file.__exit__(None, None, None)


# ---------------------------------------------------------------------------------------------------------
# The writer
# ---------------------------------------------------------------------------------------------------------


def _with_fingerprint(schema: pa.Schema, cols: Mapping[str, np.ndarray]) -> pa.Schema:
    """Schema metadata as ``datasets`` writes it: HF features plus a fingerprint of the file's first episode."""
    import hashlib
    import json

    digest = hashlib.blake2b(digest_size=8)
    for key in sorted(cols):
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(cols[key]).tobytes())
    hf = json.loads(schema.metadata[b"huggingface"])
    hf["fingerprint"] = digest.hexdigest()
    return schema.with_metadata({**schema.metadata, b"huggingface": json.dumps(hf).encode()})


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
        self._metadata_buffer_size = metadata_buffer_size

        self._tasks: dict[str, int] = {}
        if meta.tasks is not None:
            self._tasks = {
                str(t): int(i) for t, i in zip(meta.tasks.index, meta.tasks["task_index"], strict=True)
            }
        self._tasks_dirty = False
        self._stats = meta.stats if meta.stats else None
        self._last_ep = meta.episodes[-1] if meta.episodes is not None and len(meta.episodes) > 0 else None

        # data-file state (dataset_writer.DatasetWriter._save_episode_data)
        self._data: _AtomicParquet | None = None
        self._data_chunk_file: tuple[int, int] | None = None
        self._file_start_frame = 0
        self._next_frame = int(meta.total_frames)
        # episodes-metadata state (dataset_metadata.LeRobotDatasetMetadata._save_episode_metadata)
        self._meta_buffer: list[dict] = []
        self._meta_writer: _AtomicParquet | None = None
        self._meta_latest: dict | None = None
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
        self._save_episode_meta(episode_index, n, episode_tasks, ep_stats, ep_meta)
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
            schema = _with_fingerprint(self._schema, cols)
            self._data = _AtomicParquet(path, schema, **self._parquet.writer_kwargs(schema))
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

    def _save_episode_meta(
        self, episode_index: int, n: int, tasks: list[str], ep_stats: dict, ep_meta: dict
    ) -> None:
        """``LeRobotDatasetMetadata.save_episode`` → ``_save_episode_metadata``, rule for rule."""
        from lerobot.datasets.utils import DEFAULT_EPISODES_PATH, update_chunk_file_indices
        from lerobot.utils.utils import flatten_dict

        info = self._meta.info
        d: dict[str, Any] = {"episode_index": episode_index, "tasks": tasks, "length": n, **ep_meta}
        d.update(flatten_dict({"stats": ep_stats}))
        if self._meta_latest is None:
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
            chunk_idx = self._meta_latest["meta/episodes/chunk_index"]
            file_idx = self._meta_latest["meta/episodes/file_index"]
            path = (
                self.root / DEFAULT_EPISODES_PATH.format(chunk_index=chunk_idx, file_index=file_idx)
                if self._meta_writer is None
                else self._meta_writer.tmp
            )
            if path.exists():
                size_mb = path.stat().st_size / (1024**2)
                latest_num = self._meta_latest["episode_index"]  # sic: lerobot divides by the episode index
                per = size_mb / latest_num if latest_num > 0 else 0.0
                if size_mb + per * n >= info.data_files_size_in_mb:
                    self._flush_meta_buffer()
                    chunk_idx, file_idx = update_chunk_file_indices(chunk_idx, file_idx, info.chunks_size)
                    self._close_meta_writer()
            d["dataset_from_index"] = self._meta_latest["dataset_to_index"]
        d["dataset_to_index"] = d["dataset_from_index"] + n
        d["meta/episodes/chunk_index"] = chunk_idx
        d["meta/episodes/file_index"] = file_idx
        self._meta_buffer.append(d)
        self._meta_latest = d
        if len(self._meta_buffer) >= self._metadata_buffer_size:
            self._flush_meta_buffer()

    def _flush_meta_buffer(self) -> None:
        from lerobot.datasets.utils import DEFAULT_EPISODES_PATH

        if not self._meta_buffer:
            return
        combined: dict[str, list] = {}
        for ep in self._meta_buffer:
            for key, val in ep.items():
                combined.setdefault(key, []).append(val.tolist() if isinstance(val, np.ndarray) else val)
        table = pa.Table.from_pydict(combined)
        if self._meta_writer is None:
            first = self._meta_buffer[0]
            path = self.root / DEFAULT_EPISODES_PATH.format(
                chunk_index=first["meta/episodes/chunk_index"], file_index=first["meta/episodes/file_index"]
            )
            self._meta_writer = _AtomicParquet(path, table.schema, compression="snappy", use_dictionary=True)
        else:
            table = table.select(self._meta_writer.writer.schema.names)
        self._meta_writer.write_table(table)
        self._meta_buffer.clear()

    def _close_meta_writer(self) -> None:
        self._flush_meta_buffer()
        if self._meta_writer is not None:
            self._meta_writer.close()
            self._meta_writer = None

    # -- metadata files -------------------------------------------------------------------------------

    def flush(self) -> None:
        """Rewrite ``info.json``, ``stats.json`` and (if new tasks) ``tasks.parquet``, each atomically."""
        import pandas as pd
        from lerobot.datasets.utils import DEFAULT_TASKS_PATH, INFO_PATH, STATS_PATH, serialize_dict

        if self._tasks_dirty:
            df = pd.DataFrame(
                {"task_index": list(self._tasks.values())}, index=pd.Index(list(self._tasks), name="task")
            )
            _atomic_parquet_df(df, self.root / DEFAULT_TASKS_PATH)
            self._tasks_dirty = False
        _atomic_json(self._meta.info.to_dict(), self.root / INFO_PATH)
        if self._stats is not None:
            _atomic_json(serialize_dict(self._stats), self.root / STATS_PATH)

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
        self._close_meta_writer()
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


# ---------------------------------------------------------------------------------------------------------
# Synthetic RP1M-shaped episodes (tests and benchmarks/data_path.py)
# ---------------------------------------------------------------------------------------------------------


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
