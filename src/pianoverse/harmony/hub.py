"""Chord models from the Hub: a repo holding ``config.json``, ``model.safetensors`` and ``README.md`` (the model
card :mod:`pianoverse.harmony.publish` writes), downloaded like the policies (:mod:`pianoverse.policies.hub`).

A repo without ``model.safetensors`` is refused: pianoverse loads no pickles. Offline, a copy already in the Hub
cache still loads.
"""

from __future__ import annotations

from pathlib import Path

from pianoverse.errors import InputError, WorkFailed

MODEL_FILES = ("config.json", "model.safetensors", "README.md")


def resolve_model_dir(folder_or_repo: str | Path, revision: str | None = None) -> Path:
    """A local folder as given, else the Hub repo ``folder_or_repo`` downloaded (``model.safetensors`` only)."""
    path = Path(folder_or_repo)
    if path.is_dir():
        return path
    text = str(folder_or_repo)
    if path.exists() or text.startswith((".", "/", "~")) or text.count("/") != 1:
        raise InputError(f"{text}: no model folder there, and not a Hub repo id (org/name)")
    return download_model(text, revision=revision)


def download_model(repo_id: str, revision: str | None = None, out: Path | None = None) -> Path:
    """Fetch a chord model's config, safetensors weights and card from the Hub; returns the local folder."""
    from huggingface_hub import HfApi, snapshot_download
    from huggingface_hub.errors import HfHubHTTPError, LocalEntryNotFoundError, RepositoryNotFoundError

    try:
        files = HfApi().list_repo_files(repo_id, revision=revision)
    except (RepositoryNotFoundError, HfHubHTTPError, LocalEntryNotFoundError, OSError) as e:
        try:  # offline: a copy already in the cache still loads
            return Path(snapshot_download(repo_id, revision=revision, allow_patterns=list(MODEL_FILES),
                                          local_files_only=True, local_dir=str(out) if out else None))  # fmt: skip
        except Exception:  # noqa: BLE001 - report the first error, it names the cause
            raise WorkFailed(
                f"{repo_id}@{revision or 'main'}: cannot list the repo ({type(e).__name__}: {e})"
            ) from None
    for needed in ("config.json", "model.safetensors"):
        if needed not in files:
            raise InputError(
                f"{repo_id}@{revision or 'main'}: no {needed}; pianoverse loads safetensors only"
            )
    local = snapshot_download(repo_id, revision=revision, allow_patterns=list(MODEL_FILES),
                              local_dir=str(out) if out else None)  # fmt: skip
    return Path(local)
