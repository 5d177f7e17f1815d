"""WindowedFrames / WindowedIterableDataset against LeRobotDataset on a dataset written by lerobot itself."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.utils.data import default_collate

from pianoverse.data.loader import (
    WindowedFrames,
    WindowedIterableDataset,
    episode_shards,
    file_fingerprint,
)

FPS = 20
LENGTHS = [23, 31, 9, 40, 17, 28]
FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (6,), "names": None},
    # a 48-dim 0/1 block (packed in the cache) followed by 4 continuous dims, like goal + piano state
    "observation.environment_state": {"dtype": "float32", "shape": (52,), "names": None},
    "action": {"dtype": "float32", "shape": (3,), "names": None},
    "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
    "extra.f64": {"dtype": "float64", "shape": (2,), "names": None},
}
DELTAS = {
    "observation.state": [-2 / FPS, -1 / FPS, 0.0],
    "observation.environment_state": [-1 / FPS, 0.0],
    "action": [k / FPS for k in range(5)],
    "next.reward": [0.0, 1 / FPS],
}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("loader") / "ds"
    ds = LeRobotDataset.create(
        "local/loader", fps=FPS, features=FEATURES, root=root, use_videos=False, data_files_size_in_mb=0.01
    )
    rng = np.random.default_rng(0)
    for e, n in enumerate(LENGTHS):
        for j in range(n):
            env = np.concatenate([(rng.random(48) < 0.1), rng.random(4)]).astype(np.float32)
            ds.add_frame(
                {
                    "observation.state": rng.normal(size=6).astype(np.float32),
                    "observation.environment_state": env,
                    "action": rng.normal(size=3).astype(np.float32),
                    "next.reward": np.array([j * 0.5], np.float32),
                    "extra.f64": rng.normal(size=2),
                    "task": f"song {e % 2}",
                }
            )
        ds.save_episode()
    ds.finalize()
    assert len(list((root / "data").glob("*/*.parquet"))) >= 2, "fixture must span several data files"
    return root


def _reference(root, deltas=None, episodes=None):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset("local/loader", root=root, delta_timestamps=deltas, episodes=episodes)


def _borders() -> list[int]:
    ends = np.cumsum(LENGTHS)
    starts = ends - np.array(LENGTHS)
    return sorted({*starts.tolist(), *(starts + 1).tolist(), *(ends - 1).tolist(), *(ends - 2).tolist()})


def _assert_item_equal(a: dict, b: dict, where) -> None:
    assert list(a) == list(b), (where, list(a), list(b))
    for k in a:
        if k == "task":
            assert a[k] == b[k], (where, k)
        else:
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, (where, k, a[k].dtype, b[k].dtype)
            assert torch.equal(a[k], b[k]), (where, k)


@pytest.mark.parametrize("deltas", [None, DELTAS], ids=["frames", "windows"])
def test_items_equal_lerobot(dataset, tmp_path, deltas):
    ref = _reference(dataset, deltas)
    ours = WindowedFrames(dataset, deltas, cache_dir=tmp_path)
    assert len(ours) == len(ref)
    idx = sorted({*_borders(), *np.random.default_rng(1).integers(0, len(ref), 30).tolist()})
    for i in idx:
        _assert_item_equal(ref[i], ours[i], i)
    batch = ours.get_batch(np.array(idx[::-1]))
    _assert_item_equal(default_collate([ref[i] for i in idx[::-1]]), batch, "batch")


def test_delta_indices_packing_and_episode_filter(dataset, tmp_path):
    ref = _reference(dataset, DELTAS, episodes=[1, 4])
    deltas = {k: [round(t * FPS) for t in v] for k, v in DELTAS.items()}
    for pack in (True, False):
        ours = WindowedFrames(
            dataset, delta_indices=deltas, episodes=[4, 1], cache_dir=tmp_path, pack_binary=pack
        )
        assert len(ours) == len(ref) == LENGTHS[1] + LENGTHS[4]
        for i in range(len(ref)):
            _assert_item_equal(ref[i], ours[i], (pack, i))
    packed = [p for p in tmp_path.rglob("observation.environment_state.bits.npy")]
    assert packed, "the 0/1 block should be stored as bits"
    # pages released after every batch (max_resident_mb=0): still the same items
    bounded = WindowedFrames(dataset, DELTAS, cache_dir=tmp_path, max_resident_mb=0)
    full = _reference(dataset, DELTAS)
    for i in _borders()[:6]:
        _assert_item_equal(full[i], bounded[i], ("bounded", i))


def test_keys_subset_and_errors(dataset, tmp_path):
    ours = WindowedFrames(dataset, {"action": [0.0, 0.05]}, keys=["next.reward", "index"], cache_dir=tmp_path)
    b = ours.get_batch(np.arange(5))
    assert list(b) == ["action", "next.reward", "index", "action_is_pad", "task"]
    assert b["action"].shape == (5, 2, 3) and b["next.reward"].shape == (5,)
    assert len(ours.get_batch(np.zeros(0, np.int64))["index"]) == 0
    with pytest.raises(ValueError, match="not a data column"):
        WindowedFrames(dataset, {"observation.image": [0.0]}, cache_dir=tmp_path)
    with pytest.raises(FileNotFoundError, match="info.json"):
        WindowedFrames(tmp_path / "nowhere", cache_dir=tmp_path)
    with pytest.raises(IndexError):
        ours.get_batch(np.array([len(ours)]))


def test_cache_is_reused_and_keyed_by_content(dataset, tmp_path):
    WindowedFrames(dataset, cache_dir=tmp_path)
    entries = sorted(p for p in tmp_path.iterdir() if (p / "done.json").exists())
    stamps = [(p / "done.json").stat().st_mtime_ns for p in entries]
    WindowedFrames(dataset, cache_dir=tmp_path)
    assert [(p / "done.json").stat().st_mtime_ns for p in entries] == stamps
    files = sorted((dataset / "data").glob("*/*.parquet"))
    assert {e.name.split("-")[0] for e in entries} == {file_fingerprint(f) for f in files}


def test_dataloader_batches_workers_and_ranks(dataset, tmp_path):
    ours = WindowedFrames(dataset, DELTAS, cache_dir=tmp_path)
    ref = _reference(dataset, DELTAS)
    seen = []
    for rank in range(2):
        loader = ours.dataloader(batch_size=16, shuffle=True, num_workers=2, rank=rank, world_size=2, seed=3)
        for batch in loader:
            assert batch["index"].ndim == 1 and batch["action"].shape[1:] == (5, 3)
            seen.append(batch["index"].numpy())
        first = next(iter(loader))
        i = int(first["index"][0])
        _assert_item_equal(ref[i], {k: v[0] for k, v in first.items()}, i)
    seen = np.concatenate(seen)
    # 148 frames split evenly over 2 ranks: DistributedSampler pads nothing
    assert sorted(seen.tolist()) == list(range(len(ours)))


def test_streaming_covers_every_frame_once_per_epoch(dataset):
    ref = _reference(dataset, DELTAS)
    shards = episode_shards(dataset)
    assert sum(s.stop - s.start for s in shards) == len(ref)
    seen = []
    for rank in range(2):
        ds = WindowedIterableDataset(dataset, 16, DELTAS, buffer_shards=2, rank=rank, world_size=2, seed=1)
        loader = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2)
        for batch in loader:
            seen.append(batch["index"].numpy())
            j = int(torch.randint(len(batch["index"]), ()).item())
            i = int(batch["index"][j])
            _assert_item_equal(ref[i], {k: v[j] for k, v in batch.items()}, i)
    seen = np.concatenate(seen)
    assert sorted(seen.tolist()) == list(range(len(ref)))


def test_accelerate_shards_the_batch_sampler(dataset, tmp_path):
    from accelerate.data_loader import prepare_data_loader

    ours = WindowedFrames(dataset, {"action": [0.0, 1 / FPS]}, cache_dir=tmp_path)
    seen = []
    for rank in range(2):
        loader = prepare_data_loader(
            ours.dataloader(batch_size=8, seed=0), num_processes=2, process_index=rank, put_on_device=False
        )
        seen.extend(int(i) for batch in loader for i in batch["index"])
    assert set(seen) == set(range(len(ours)))  # accelerate may repeat a few frames to even out the ranks
