"""Publish and fetch built datasets: ``pianoverse dataset push`` / ``pull``.

A push uploads the whole dataset folder (data, meta, the card README, the build report) in one commit, then
sets two tags on that commit: the LeRobot codebase tag ``v3.0`` (``LeRobotDataset(repo_id)`` resolves it,
LeRobot 0.6 dataset v3.0 format) and the dataset version tag ``<name>-v<version>`` from
``meta/pianoverse_build.json``. A version tag is immutable: pushing different data (another checksums
manifest) under an existing version tag is refused before anything is uploaded (bump ``version`` in
build.yaml); a new card text or build report over the same data is uploaded and leaves the version tag where
it is. Only verified datasets are pushed, and a pull is verified before it appears (atomically) at ``--out``.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

from pianoverse.atomic import atomic_dir
from pianoverse.data import features as F
from pianoverse.data.build_record import read_build_record
from pianoverse.errors import WorkFailed

CODEBASE_TAG = F.CODEBASE_VERSION


class HubError(WorkFailed):
    """A push or pull that cannot be done; the message says why."""


def _api(endpoint: str | None, token: str | None):
    from huggingface_hub import HfApi

    return HfApi(endpoint=endpoint, token=token)


def _remote_checksums(api: Any, repo_id: str, revision: str) -> dict[str, Any] | None:
    """The checksums manifest at ``revision`` (what identifies a version's data), or None."""
    from huggingface_hub.errors import EntryNotFoundError

    with tempfile.TemporaryDirectory() as tmp:  # keep the user's Hub cache out of it
        try:
            path = api.hf_hub_download(
                repo_id, F.CHECKSUMS_FILE, repo_type="dataset", revision=revision, cache_dir=tmp
            )
        except EntryNotFoundError:
            return None
        return json.loads(Path(path).read_text())


def push(
    root: str | Path,
    repo_id: str,
    *,
    private: bool = False,
    branch: str | None = None,
    endpoint: str | None = None,
    token: str | None = None,
) -> dict[str, Any]:
    """Verify ``root``, upload it to the dataset repo ``repo_id`` and tag the commit; returns commit and tags."""
    from pianoverse.data.verify import verify

    root = Path(root)
    problems = verify(root)
    if problems:
        raise HubError(
            f"{root}: refusing to push a dataset that fails verification:\n  " + "\n  ".join(problems)
        )
    build = read_build_record(root, required=True, error=HubError)
    version_tag = build["version_tag"]
    api = _api(endpoint, token)
    api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
    refs = api.list_repo_refs(repo_id, repo_type="dataset")
    tags = {t.name: t.target_commit for t in refs.tags}
    if version_tag in tags:  # checked before uploading: a refused push changes nothing on the Hub
        if _remote_checksums(api, repo_id, tags[version_tag]) != json.loads(
            (root / F.CHECKSUMS_FILE).read_text()
        ):
            raise HubError(
                f"{repo_id}: tag {version_tag} already holds different data (commit {tags[version_tag][:12]}); "
                "bump 'version' in build.yaml to publish it"
            )
        # same data (only the card text or the build report changed): the version tag stays where it is
    if branch:
        api.create_branch(repo_id, branch=branch, repo_type="dataset", exist_ok=True)
    info = api.upload_folder(
        folder_path=str(root),
        repo_id=repo_id,
        repo_type="dataset",
        revision=branch,
        commit_message=f"{build['name']} {build['version']} ({build['fingerprint'][:12]})",
        ignore_patterns=[".cache/**"],
    )
    commit = info.oid
    if version_tag not in tags:
        api.create_tag(repo_id, tag=version_tag, revision=commit, repo_type="dataset")
    if CODEBASE_TAG in tags:  # like LeRobotDataset.push_to_hub: the codebase tag follows the newest upload
        api.delete_tag(repo_id, tag=CODEBASE_TAG, repo_type="dataset")
    api.create_tag(repo_id, tag=CODEBASE_TAG, revision=commit, repo_type="dataset")
    return {
        "repo_id": repo_id,
        "commit": commit,
        "tags": [CODEBASE_TAG, version_tag],
        "url": str(info.commit_url),
    }


def pull(
    repo_id: str,
    out: str | Path,
    *,
    revision: str | None = None,
    endpoint: str | None = None,
    token: str | None = None,
) -> Path:
    """Download ``repo_id`` at ``revision`` (default: the ``v3.0`` tag), verify it, move it to ``out`` atomically."""
    from pianoverse.data.verify import verify

    out = Path(out).resolve()
    if out.exists():
        raise HubError(f"{out} already exists; choose another --out")
    with atomic_dir(out, replace=False) as tmp:  # nothing appears at out unless verified
        _download(repo_id, revision or CODEBASE_TAG, tmp, endpoint, token)
        shutil.rmtree(tmp / ".cache", ignore_errors=True)
        problems = verify(tmp)
        if problems:
            raise HubError(
                f"{repo_id}@{revision or CODEBASE_TAG}: downloaded dataset fails verification:\n  "
                + "\n  ".join(problems)
            )
    return out


def _download(repo_id: str, revision: str, local_dir: Path, endpoint: str | None, token: str | None) -> None:
    """``snapshot_download``; a missing repo / revision or no network is a :class:`HubError` saying which."""
    from huggingface_hub import constants, snapshot_download
    from huggingface_hub.errors import (
        HfHubHTTPError,
        LocalEntryNotFoundError,
        RepositoryNotFoundError,
        RevisionNotFoundError,
    )

    where = f"dataset {repo_id}@{revision}"
    try:
        snapshot_download(
            repo_id,
            repo_type="dataset",
            revision=revision,
            local_dir=str(local_dir),
            endpoint=endpoint,
            token=token,
        )
    except RepositoryNotFoundError:
        raise HubError(f"{where}: no such dataset repo on the Hub (or it is private: log in first)") from None
    except RevisionNotFoundError:
        raise HubError(f"{where}: the repo has no revision {revision!r} (a tag, branch or commit)") from None
    except LocalEntryNotFoundError:
        offline = " (HF_HUB_OFFLINE is set)" if constants.HF_HUB_OFFLINE else ""
        raise HubError(
            f"{where}: cannot download it: the Hub is not reachable{offline} and it is not in the local cache"
        ) from None
    except HfHubHTTPError as e:
        raise HubError(f"{where}: the Hub answered {str(e).splitlines()[0]}") from None
