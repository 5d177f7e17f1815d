"""push / pull of a built dataset against the local Hub server; LeRobot and datasets load it by repo id.

In-process: ``fixtures.hub.use_endpoint`` repoints huggingface_hub's and datasets' import-time constants.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from fixtures.hub import local_hub, use_endpoint

from pianoverse.data import features as F
from pianoverse.data.hub import HubError, pull, push
from pianoverse.data.verify import verify
from pianoverse.testing import synthetic_dataset

CARD = Path(__file__).resolve().parents[2] / "dataset_cards" / "rp1m-plus-plus-tiny"
REPO = "pianoverse/rp1m-plus-plus-tiny"
TAG = "rp1m-plus-plus-tiny-v1.6.0"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    songs = ["robopianist/CMajorScaleOneHand", "robopianist/TwinkleTwinkleLittleStar"]
    return synthetic_dataset(tmp_path_factory.mktemp("hubds") / "ds", CARD, songs, episodes=2, frames=30)


def test_push_pull_round_trip(dataset: Path, tmp_path: Path) -> None:
    import datasets  # imported before use_endpoint, which then patches its copies of the endpoint
    from huggingface_hub import HfApi
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    with local_hub(tmp_path / "hub") as endpoint:
        with use_endpoint(endpoint):
            res = push(dataset, REPO)
            assert res["tags"] == ["v3.0", TAG]
            refs = HfApi().list_repo_refs(REPO, repo_type="dataset")
            assert {t.name: t.target_commit for t in refs.tags} == {"v3.0": res["commit"], TAG: res["commit"]}
            assert push(dataset, REPO)["commit"] == res["commit"]  # same data again: nothing new, tags kept

            out = pull(REPO, tmp_path / "pulled", revision=TAG)  # (before the edits below)
            assert verify(out) == []
            assert (out / F.CHECKSUMS_FILE).read_text() == (dataset / F.CHECKSUMS_FILE).read_text()
            assert (out / "README.md").read_text() == (dataset / "README.md").read_text()
            with pytest.raises(HubError, match="already exists"):
                pull(REPO, out)

            edited = tmp_path / "edited"  # same data, new card text: uploaded, version tag unchanged
            shutil.copytree(dataset, edited)
            (edited / "README.md").write_text((edited / "README.md").read_text() + "\nedited\n")
            assert push(edited, REPO)["commit"] != res["commit"]
            tags = {t.name: t.target_commit for t in HfApi().list_repo_refs(REPO, repo_type="dataset").tags}
            assert tags[TAG] == res["commit"] and tags["v3.0"] != res["commit"]

            other = synthetic_dataset(
                tmp_path / "other", CARD, ["robopianist/CMajorScaleOneHand"], episodes=1, frames=20
            )
            with pytest.raises(HubError, match="bump 'version'"):
                push(other, REPO)
            assert HfApi().dataset_info(REPO).sha == tags["v3.0"]  # refused before uploading anything

            broken = tmp_path / "broken"
            shutil.copytree(dataset, broken)
            (broken / F.EPISODES_TABLE).unlink()
            with pytest.raises(HubError, match="fails verification"):
                push(broken, REPO)

            # LeRobot resolves the codebase tag v3.0; datasets reads the card's configs at the version tag.
            ds = LeRobotDataset(
                REPO,
                root=tmp_path / "lerobot",
                delta_timestamps={F.ACTION: [0.0, 0.05, 0.1, 0.15]},
                video_backend="pyav",
            )
            hf = datasets.load_dataset(
                REPO, revision=TAG, split="train", cache_dir=str(tmp_path / "hf_cache")
            )
            got = {
                "revision": ds.revision,
                "frames": ds.num_frames,
                "episodes": ds.num_episodes,
                "chunk": list(ds[0][F.ACTION].shape),
                "task": ds[0]["task"],
                "hf_rows": len(hf),
                "hf_columns": sorted(hf.column_names),
            }
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert got["revision"] == "v3.0" and got["frames"] == info["total_frames"] == got["hf_rows"]
    assert got["episodes"] == info["total_episodes"] and got["chunk"] == [4, 39]
    assert got["task"] == "robopianist/CMajorScaleOneHand"
    assert F.OT_ASSIGNMENT in got["hf_columns"] and F.ENV_STATE in got["hf_columns"]
