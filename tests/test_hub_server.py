"""The local Hub-compatible server (olah + write routes): huggingface_hub's write and read paths against it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from fixtures.hub import local_hub, use_endpoint


@pytest.fixture(scope="module")
def endpoint(tmp_path_factory: pytest.TempPathFactory):
    with local_hub(tmp_path_factory.mktemp("hub")) as ep:
        yield ep


def test_write_tag_branch_and_read_back(endpoint: str, tmp_path: Path) -> None:
    from huggingface_hub import HfApi, hf_hub_download, snapshot_download
    from huggingface_hub.errors import (
        EntryNotFoundError,
        HfHubHTTPError,
        RepositoryNotFoundError,
        RevisionNotFoundError,
    )

    folder = tmp_path / "up"
    (folder / "data").mkdir(parents=True)
    (folder / "README.md").write_text("---\nlicense: apache-2.0\n---\n# test\n")
    big = os.urandom(300_000) + b"\0"  # binary -> LFS
    (folder / "data" / "blob.bin").write_bytes(big)
    (folder / "data" / "notes.txt").write_text("regular file")
    with use_endpoint(endpoint):
        api = HfApi()
        api.create_repo("org/things", repo_type="dataset")
        api.create_repo("org/things", repo_type="dataset", exist_ok=True)
        with pytest.raises(HfHubHTTPError):
            api.create_repo("org/things", repo_type="dataset")
        first = api.upload_folder(
            folder_path=folder, repo_id="org/things", repo_type="dataset", commit_message="v1"
        )
        api.create_tag("org/things", tag="v3.0", repo_type="dataset")
        (folder / "data" / "notes.txt").write_text("changed")
        second = api.upload_folder(
            folder_path=folder, repo_id="org/things", repo_type="dataset", commit_message="v2"
        )
        assert first.oid != second.oid
        api.create_branch("org/things", branch="dev", revision=first.oid, repo_type="dataset")

        refs = api.list_repo_refs("org/things", repo_type="dataset")
        assert {t.name: t.target_commit for t in refs.tags} == {"v3.0": first.oid}
        assert {b.name for b in refs.branches} == {"main", "dev"}
        assert [c.title for c in api.list_repo_commits("org/things", repo_type="dataset")] == [
            "v2",
            "v1",
            "initial commit",
        ]
        assert api.dataset_info("org/things").sha == second.oid
        files = api.list_repo_files("org/things", repo_type="dataset", revision="v3.0")
        assert sorted(files) == [".gitattributes", "README.md", "data/blob.bin", "data/notes.txt"]

        snap = Path(
            snapshot_download("org/things", repo_type="dataset", revision="v3.0", cache_dir=tmp_path / "c")
        )
        assert (snap / "data" / "blob.bin").read_bytes() == big
        assert (snap / "data" / "notes.txt").read_text() == "regular file"
        latest = hf_hub_download(
            "org/things", "data/notes.txt", repo_type="dataset", cache_dir=tmp_path / "c"
        )
        assert Path(latest).read_text() == "changed"
        with pytest.raises(EntryNotFoundError):
            hf_hub_download("org/things", "nope.txt", repo_type="dataset", cache_dir=tmp_path / "c")
        with pytest.raises(RevisionNotFoundError):
            api.list_repo_files("org/things", repo_type="dataset", revision="no-such-tag")

        api.delete_tag("org/things", tag="v3.0", repo_type="dataset")
        api.create_tag("org/things", tag="v3.0", revision=second.oid, repo_type="dataset")
        assert api.list_repo_refs("org/things", repo_type="dataset").tags[0].target_commit == second.oid
        api.delete_file("data/notes.txt", repo_id="org/things", repo_type="dataset")
        assert "data/notes.txt" not in api.list_repo_files("org/things", repo_type="dataset")

        api.delete_repo("org/things", repo_type="dataset")
        with pytest.raises(RepositoryNotFoundError):
            api.list_repo_refs("org/things", repo_type="dataset")


def test_model_repos_work_too(endpoint: str, tmp_path: Path) -> None:
    """Policies and specialists live in model repos (no type prefix in the URLs)."""
    from huggingface_hub import HfApi, snapshot_download

    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "config.json").write_text('{"type": "fmt"}')
    (tmp_path / "m" / "model.safetensors").write_bytes(b"\0" * 2048)
    with use_endpoint(endpoint):
        api = HfApi()
        api.create_repo("org/policy")
        api.upload_folder(folder_path=tmp_path / "m", repo_id="org/policy")
        api.create_tag("org/policy", tag="v1")
        snap = Path(snapshot_download("org/policy", revision="v1", cache_dir=tmp_path / "c"))
        assert (snap / "model.safetensors").read_bytes() == b"\0" * 2048
        assert api.model_info("org/policy").sha is not None


def test_card_push_validates_against_the_local_server(endpoint: str) -> None:
    """RepoCard.push_to_hub (LeRobot's push_to_hub uses it) validates at a hard-coded huggingface.co URL."""
    from huggingface_hub import DatasetCard, HfApi, RepoCard

    original = RepoCard.validate
    with use_endpoint(endpoint):
        HfApi().create_repo("org/carded", repo_type="dataset")
        DatasetCard("---\nlicense: apache-2.0\n---\n# card\n").push_to_hub("org/carded", repo_type="dataset")
        assert "README.md" in HfApi().list_repo_files("org/carded", repo_type="dataset")
    assert RepoCard.validate is original
