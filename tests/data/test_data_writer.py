"""The batched EpisodeWriter against LeRobot's own add_frame/save_episode writer, file by file."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import torch

from pianoverse.data.writer import (
    COMPACT_PARQUET,
    EpisodeWriter,
    ParquetOptions,
    episode_stats,
    rp1m_features,
    write_episodes,
)
from pianoverse.testing import synthetic_episode

FPS = 20
SIZE_MB = 0.05  # tiny files, so data/meta file rollover and chunk rollover (chunks_size=2) all happen
CHUNKS = 2
FIRST, LATER = 9, 4  # episodes before and after a resume


def _episodes(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        ep = synthetic_episode(rng, int(rng.integers(20, 45)))
        ep["task"] = f"play segment {i % 3}"
        out.append(ep)
    return out


def _lerobot_write(root: Path, episodes: list[dict], resume: bool) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if resume:
        ds = LeRobotDataset.resume("local/ref", root=root)
    else:
        ds = LeRobotDataset.create(
            "local/ref",
            fps=FPS,
            features=rp1m_features(),
            root=root,
            use_videos=False,
            data_files_size_in_mb=SIZE_MB,
        )
        ds.meta.update_chunk_settings(chunks_size=CHUNKS)
    for ep in episodes:
        n = len(ep["action"])
        for j in range(n):
            ds.add_frame({k: (v[j] if k != "task" else v) for k, v in ep.items()})
        ds.save_episode()
    ds.finalize()


def _ours_write(
    root: Path, episodes: list[dict], resume: bool, parquet: ParquetOptions | None = None
) -> None:
    kw = {} if parquet is None else {"parquet": parquet}
    if resume:
        w = EpisodeWriter.resume(root, "local/ours", **kw)
    else:
        w = EpisodeWriter.create(
            root, "local/ours", FPS, rp1m_features(), data_files_size_in_mb=SIZE_MB, chunks_size=CHUNKS, **kw
        )
    with w:
        for ep in episodes:
            w.add_episode({k: v for k, v in ep.items() if k != "task"}, task=ep["task"])


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[Path, Path, Path]:
    """The same episodes written by lerobot, by us (default options) and by us compressed; with a resume."""
    base = tmp_path_factory.mktemp("writer")
    first, later = _episodes(FIRST, 0), _episodes(LATER, 1)
    ref, ours, compact = base / "ref", base / "ours", base / "compact"
    _lerobot_write(ref, first, resume=False)
    _lerobot_write(ref, later, resume=True)
    _ours_write(ours, first, resume=False)
    _ours_write(ours, later, resume=True)
    _ours_write(compact, first + later, resume=False, parquet=COMPACT_PARQUET)
    return ref, ours, compact


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def _schema_without_fingerprint(path: Path):
    schema = pq.read_schema(path)
    if not schema.metadata or b"huggingface" not in schema.metadata:
        return schema
    hf = json.loads(schema.metadata[b"huggingface"])
    hf.pop("fingerprint", None)
    return schema.with_metadata({**schema.metadata, b"huggingface": json.dumps(hf).encode()})


def test_episode_stats_equal_lerobot_bit_for_bit():
    from lerobot.datasets.compute_stats import compute_episode_stats

    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 550):
        data = {
            "binary": (rng.random((n, 300)) < 0.05).astype(np.float32),
            "smooth": np.cumsum(rng.normal(size=(n, 40)), axis=0).astype(np.float32),
            "const": np.full((n, 4), 0.25, np.float32),
            "negzero": np.where(rng.random((n, 20)) < 0.5, -0.0, 1.5).astype(np.float32),
            "scalar": rng.random(n).astype(np.float32),
            "timestamp": np.arange(n) / FPS,
            "index": np.arange(100, 100 + n, dtype=np.int64),
        }
        feats = {
            k: {"dtype": str(v.dtype), "shape": (v.shape[1],) if v.ndim == 2 else (1,)}
            for k, v in data.items()
        }
        want, got = compute_episode_stats(data, feats), episode_stats(data, feats)
        assert list(want) == list(got)
        for key in want:
            assert list(want[key]) == list(got[key]), key
            for stat, w in want[key].items():
                g = got[key][stat]
                assert w.shape == g.shape, (n, key, stat)
                np.testing.assert_array_equal(
                    w.astype(np.float64), g.astype(np.float64), err_msg=f"{n} {key} {stat}"
                )


def test_same_files_schemas_and_info(pair):
    ref, ours, _ = pair
    assert _files(ref) == _files(ours)
    n_data = [f for f in _files(ref) if f.startswith("data/")]
    assert len(n_data) >= 3 and any("chunk-001" in f for f in n_data), "the fixture must exercise rollover"
    assert len([f for f in _files(ref) if f.startswith("meta/episodes/")]) >= 2
    for f in _files(ref):
        if f.endswith(".parquet"):
            assert _schema_without_fingerprint(ref / f).equals(
                _schema_without_fingerprint(ours / f), check_metadata=True
            ), f
            assert (
                pq.ParquetFile(ref / f).metadata.num_row_groups
                == pq.ParquetFile(ours / f).metadata.num_row_groups
            ), f
    assert json.loads((ref / "meta/info.json").read_text()) == json.loads(
        (ours / "meta/info.json").read_text()
    )
    pd.testing.assert_frame_equal(
        pd.read_parquet(ref / "meta/tasks.parquet"), pd.read_parquet(ours / "meta/tasks.parquet")
    )


def test_same_episode_metadata_and_stats(pair):
    ref, ours, _ = pair
    for f in _files(ref):
        if not f.startswith("meta/episodes/"):
            continue
        a, b = pd.read_parquet(ref / f), pd.read_parquet(ours / f)
        assert list(a.columns) == list(b.columns), f
        for col in a.columns:
            if col.startswith("stats/"):
                np.testing.assert_allclose(
                    np.stack(a[col].to_numpy()), np.stack(b[col].to_numpy()), rtol=1e-6, err_msg=col
                )
            else:
                assert (
                    a[col].map(lambda v: list(v) if isinstance(v, np.ndarray) else v).tolist()
                    == b[col].map(lambda v: list(v) if isinstance(v, np.ndarray) else v).tolist()
                ), col
    sa, sb = (json.loads((r / "meta/stats.json").read_text()) for r in (ref, ours))
    assert sa.keys() == sb.keys()
    for key in sa:
        assert sa[key].keys() == sb[key].keys()
        for stat in sa[key]:
            np.testing.assert_allclose(
                np.asarray(sa[key][stat]), np.asarray(sb[key][stat]), rtol=1e-6, err_msg=f"{key} {stat}"
            )


def _items_equal(a_root: Path, b_root: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    a, b = LeRobotDataset("local/a", root=a_root), LeRobotDataset("local/b", root=b_root)
    assert len(a) == len(b) == a.meta.total_frames
    for i in [0, 1, len(a) // 2, len(a) - 1, *np.random.default_rng(0).integers(0, len(a), 20).tolist()]:
        x, y = a[i], b[i]
        assert list(x) == list(y)
        for k in x:
            assert x[k] == y[k] if k == "task" else torch.equal(x[k], y[k]), (i, k)
    assert a.hf_dataset.data.table.drop_columns([]).equals(b.hf_dataset.data.table)


def _load_dataset_equal(a_root: Path, b_root: Path, cache: Path) -> None:
    import datasets

    def load(root: Path):
        files = sorted(str(p) for p in (root / "data").glob("*/*.parquet"))
        return datasets.load_dataset("parquet", data_files=files, split="train", cache_dir=str(cache))

    da, db = load(a_root), load(b_root)
    assert da.features == db.features
    assert da.data.table.equals(db.data.table)


def test_lerobot_and_datasets_read_identically(pair, tmp_path):
    ref, ours, _ = pair
    _items_equal(ref, ours)
    _load_dataset_equal(ref, ours, tmp_path / "hf")


def test_compressed_variant_loads_identically(pair, tmp_path):
    ref, _, compact = pair
    _items_equal(ref, compact)
    _load_dataset_equal(ref, compact, tmp_path / "hf")
    md = pq.ParquetFile(next((compact / "data").glob("*/*.parquet"))).metadata
    cols = {
        md.row_group(0).column(i).path_in_schema: md.row_group(0).column(i) for i in range(md.num_columns)
    }
    env = next(c for p, c in cols.items() if p.startswith("observation.environment_state"))
    assert env.compression == "ZSTD" and "BYTE_STREAM_SPLIT" in env.encodings
    ref_bytes = sum(p.stat().st_size for p in (ref / "data").glob("*/*.parquet"))
    compact_bytes = sum(p.stat().st_size for p in (compact / "data").glob("*/*.parquet"))
    assert compact_bytes < ref_bytes


def test_atomic_files_and_resume_guard(tmp_path):
    from pianoverse.atomic import atomic_file, is_temp

    def temps() -> list[Path]:
        return [p for p in root.rglob(".*") if is_temp(p)]

    root = tmp_path / "ds"
    eps = _episodes(2, 5)
    assert write_episodes(root, "local/x", FPS, rp1m_features(), eps) == 2
    assert not temps()
    w = EpisodeWriter.resume(root, "local/x")
    w.add_episode({k: v for k, v in eps[0].items() if k != "task"}, task="again")
    assert temps(), "an open data file lives under a temp name until closed"
    w.close()
    assert not temps()
    assert json.loads((root / "meta/info.json").read_text())["total_episodes"] == 3
    killed = atomic_file(root / "data" / "chunk-000" / "file-009.parquet")  # a writer killed mid-file:
    killed.__enter__()  # its temp file stays (the context is never left)
    with pytest.raises(RuntimeError, match="interrupted"):
        EpisodeWriter.resume(root, "local/x")


def test_bad_input_names_the_problem(tmp_path):
    root = tmp_path / "ds"
    ep = _episodes(1, 6)[0]
    with EpisodeWriter.create(root, "local/x", FPS, rp1m_features()) as w:
        with pytest.raises(ValueError, match="dtype float64"):
            w.add_episode(
                {**{k: v for k, v in ep.items() if k != "task"}, "action": ep["action"].astype(np.float64)}
            )
        with pytest.raises(ValueError, match="missing \\['action'\\]"):
            w.add_episode({k: v for k, v in ep.items() if k not in ("task", "action")})
        with pytest.raises(ValueError, match="shape"):
            w.add_episode({**{k: v for k, v in ep.items() if k != "task"}, "action": ep["action"][:, :5]})
        w.add_episode({k: v for k, v in ep.items() if k != "task"}, task="ok")
    with pytest.raises(FileExistsError, match=str(root)):
        EpisodeWriter.create(root, "local/x", FPS, rp1m_features())
    shutil.rmtree(root)
    with pytest.raises(FileNotFoundError, match="info.json"):
        EpisodeWriter.resume(root)
