"""``pianoverse dataset verify``: an intact dataset passes; each kind of damage fails naming the file.

The dataset here is merged from synthetic shards (real schema, no simulator), so these tests are fast.
Content checks are also run with ``checksums=False`` to show they catch damage on their own.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from pianoverse.cli.dataset import register
from pianoverse.data import features as F
from pianoverse.data.verify import verify, write_checksums
from pianoverse.testing import synthetic_dataset

CARD = Path(__file__).resolve().parents[2] / "dataset_cards" / "rp1m-plus-plus-tiny"
SONGS = ["robopianist/CMajorScaleOneHand", "robopianist/TwinkleTwinkleLittleStar"]
DATA_FILE = "data/chunk-000/file-000.parquet"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return synthetic_dataset(
        tmp_path_factory.mktemp("verify") / "ds", CARD, SONGS, episodes=3, frames=40, relabel=1
    )


@pytest.fixture
def copy(dataset: Path, tmp_path: Path) -> Path:
    out = tmp_path / "ds"
    shutil.copytree(dataset, out)
    return out


def _cli(*args: str):
    app = typer.Typer()
    register(app)
    return CliRunner().invoke(app, ["dataset", *args])


def test_intact_dataset_passes(dataset: Path) -> None:
    assert verify(dataset) == []
    res = _cli("verify", str(dataset))
    assert res.exit_code == 0 and "ok" in res.output
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert info["total_episodes"] == len(SONGS) * 4 and info["total_frames"] == len(SONGS) * 4 * 40
    side = pq.read_table(dataset / F.EPISODES_TABLE).to_pylist()
    assert [r["label_source"] for r in side[:4]] == ["expert"] * 3 + ["relabel"]
    assert [r["song_id"] for r in side] == [SONGS[0]] * 4 + [SONGS[1]] * 4


def test_truncated_parquet_names_the_file(copy: Path) -> None:
    path = copy / DATA_FILE
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    problems = verify(copy)
    assert any(p.startswith(DATA_FILE) and "size" in p for p in problems), problems
    assert any(p.startswith(DATA_FILE) and "unreadable parquet" in p for p in verify(copy, checksums=False))
    res = _cli("verify", str(copy))
    assert res.exit_code == 1 and DATA_FILE in res.output


def test_flipped_bytes_are_caught(copy: Path) -> None:
    path = copy / DATA_FILE
    raw = bytearray(path.read_bytes())
    mid = len(raw) // 2
    raw[mid : mid + 64] = bytes(64)
    path.write_bytes(bytes(raw))
    assert any(p.startswith(DATA_FILE) and "sha256 mismatch" in p for p in verify(copy))


def test_missing_episode_is_caught(copy: Path) -> None:
    rel = "meta/episodes/chunk-000/file-000.parquet"
    table = pq.read_table(copy / rel)
    pq.write_table(table.filter(pc.not_equal(table["episode_index"], 2)), copy / rel)
    problems = verify(copy, checksums=False)
    assert any(p.startswith("meta/episodes") and "missing [2]" in p for p in problems), problems
    assert any(rel in p for p in verify(copy))


def test_missing_data_file_is_caught(copy: Path) -> None:
    (copy / DATA_FILE).unlink()
    problems = verify(copy)
    assert any(p.startswith(DATA_FILE) and "missing" in p for p in problems), problems
    assert any("episode 0 has no frames" in p for p in verify(copy, checksums=False))


def test_mismatched_side_table_is_caught(copy: Path) -> None:
    table = pq.read_table(copy / F.EPISODES_TABLE)
    songs = table["song_id"].to_pylist()
    songs[1] = "robopianist/SomethingElse"
    table = table.set_column(table.schema.get_field_index("song_id"), "song_id", pa.array(songs))
    pq.write_table(table, copy / F.EPISODES_TABLE)
    assert any(p.startswith(F.EPISODES_TABLE) and "episode 1" in p for p in verify(copy, checksums=False))
    write_checksums(copy)  # even with a fresh manifest the content check fails
    assert any(p.startswith(F.EPISODES_TABLE) for p in verify(copy))


def test_tampered_stats_and_extra_file(copy: Path) -> None:
    stats = json.loads((copy / "meta" / "stats.json").read_text())
    stats[F.ACTION]["mean"] = (np.asarray(stats[F.ACTION]["mean"]) + 0.5).tolist()
    (copy / "meta" / "stats.json").write_text(json.dumps(stats))
    (copy / "data" / "chunk-000" / "stray.parquet").write_bytes(b"x")
    problems = verify(copy)
    assert any(p.startswith("meta/stats.json") and "action mean" in p for p in problems), problems
    assert any(p.startswith("data/chunk-000/stray.parquet") and "not listed" in p for p in problems)


def test_wrong_schema_is_caught(copy: Path) -> None:
    info = json.loads((copy / "meta" / "info.json").read_text())
    info["features"][F.ACTION]["shape"] = [40]
    (copy / "meta" / "info.json").write_text(json.dumps(info))
    assert any("feature 'action'" in p for p in verify(copy, checksums=False))


def test_damaged_or_missing_build_record_is_named(copy: Path) -> None:
    """The one build-record reader: verify, the build's resume check and the Hub push all name the file."""
    from pianoverse.data.build import BuildError, plan
    from pianoverse.data.build_record import read_build_record

    assert read_build_record(copy)["spec"]["name"]
    (copy / F.BUILD_FILE).write_text('{"spec": ')
    assert any(p.startswith(F.BUILD_FILE) and "not valid JSON" in p for p in verify(copy, checksums=False))
    with pytest.raises(BuildError, match="pianoverse_build.json: build record is not valid JSON"):
        plan(CARD, copy)
    res = _cli("build", str(CARD), "--out", str(copy), "--dry-run")
    assert res.exit_code == 1 and "not valid JSON" in res.output and "Traceback" not in res.output
    (copy / F.BUILD_FILE).write_text("[1, 2]")
    assert any("must be a JSON object" in p for p in verify(copy, checksums=False))
    (copy / F.BUILD_FILE).unlink()
    assert read_build_record(copy) is None
    assert any(p.startswith(F.BUILD_FILE) and "not found" in p for p in verify(copy, checksums=False))


def test_loaders_read_the_dataset(dataset: Path) -> None:
    """LeRobotDataset with action-chunk delta_timestamps, a torch DataLoader, and plain datasets."""
    import datasets
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(
        "pianoverse/test",
        root=dataset,
        delta_timestamps={F.ACTION: [k / 20 for k in range(4)]},
        video_backend="pyav",
    )
    item = ds[38]
    assert item[F.ACTION].shape == (4, 39) and item["action_is_pad"].tolist() == [False, False, True, True]
    assert item[F.ENV_STATE].shape == (1068,) and item["task"] == SONGS[0]
    assert ds.meta.features[F.STATE]["names"][0] == "rh_thumb_x"
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=8)))
    assert batch[F.ACTION].shape == (8, 4, 39)
    hf = datasets.load_dataset(
        "parquet",
        data_files=str(dataset / "data" / "*" / "*.parquet"),
        split="train",
        cache_dir=str(dataset.parent / "hf_cache"),
    )
    assert len(hf) == ds.num_frames and len(hf[0][F.OT_ASSIGNMENT]) == 10
