"""Hugging Face Hub helpers: a local Hub-compatible test server and pointing clients at an endpoint.

``huggingface_hub`` and ``datasets`` read ``HF_ENDPOINT`` / ``HF_HUB_OFFLINE`` once, at import time, into
module constants. A subprocess started with ``client_env(endpoint)`` sees them from the start; in the
current process ``use_endpoint(endpoint)`` patches those constants (and restores them on exit), and also
sends ``RepoCard.validate`` (used by ``push_to_hub`` of LeRobot policies and datasets; its URL is hard-coded to
huggingface.co, so a subprocess client cannot push a card) to the endpoint.

    with local_hub(tmp_path / "hub") as endpoint, use_endpoint(endpoint):
        HfApi().create_repo("org/name", repo_type="dataset")
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any

from pianoverse.hub.testserver import _OFFLINE_VARS, DUMMY_TOKEN, client_env, local_hub

__all__ = ["DUMMY_TOKEN", "client_env", "local_hub", "use_endpoint"]


def _validate_card_at(endpoint: str):
    """``RepoCard.validate`` POSTs to a hard-coded https://huggingface.co; send it to ``endpoint`` instead."""
    from huggingface_hub.errors import HfHubHTTPError
    from huggingface_hub.utils import get_session, hf_raise_for_status

    def validate(self, repo_type: str | None = None) -> None:
        body = {"repoType": repo_type or self.repo_type, "content": str(self)}
        response = get_session().post(
            f"{endpoint}/api/validate-yaml", json=body, headers={"Accept": "text/plain"}
        )
        try:
            hf_raise_for_status(response)
        except HfHubHTTPError:
            if response.status_code == 400:
                raise ValueError(response.text) from None
            raise

    return validate


def _patch_targets(endpoint: str) -> list[tuple[Any, str, Any]]:
    """(object, attribute, new value) for every import-time copy of the endpoint and offline flag."""
    import huggingface_hub.constants as hf_constants
    from huggingface_hub import hf_api
    from huggingface_hub.repocard import RepoCard

    targets: list[tuple[Any, str, Any]] = [
        (hf_constants, "ENDPOINT", endpoint),
        (hf_constants, "HUGGINGFACE_CO_URL_TEMPLATE", endpoint + "/{repo_id}/resolve/{revision}/{filename}"),
        (hf_constants, "HF_HUB_OFFLINE", False),
        (hf_constants, "HF_HUB_DISABLE_XET", True),
        (
            hf_api.api,
            "endpoint",
            endpoint,
        ),  # the instance behind huggingface_hub.upload_file, create_repo, ...
        (RepoCard, "validate", _validate_card_at(endpoint)),  # model / dataset cards pushed by LeRobot
    ]
    datasets_config = sys.modules.get("datasets.config")
    if datasets_config is not None:
        targets += [
            (datasets_config, "HF_ENDPOINT", endpoint),
            (datasets_config, "HUB_DATASETS_URL", endpoint + "/datasets/{repo_id}/resolve/{revision}/{path}"),
            (datasets_config, "HF_HUB_OFFLINE", False),
        ]
    return targets


@contextlib.contextmanager
def use_endpoint(endpoint: str, token: str = DUMMY_TOKEN) -> Iterator[str]:
    """Point this process's huggingface_hub (and datasets, if imported) at ``endpoint`` for the block."""
    env = client_env(endpoint, base={})
    env["HF_TOKEN"] = token
    saved_env = {k: os.environ.get(k) for k in (*env, *_OFFLINE_VARS)}
    targets = _patch_targets(endpoint)
    saved = [(mod, name, getattr(mod, name)) for mod, name, _ in targets]
    for var in _OFFLINE_VARS:
        os.environ.pop(var, None)
    os.environ.update(env)
    for mod, name, value in targets:
        setattr(mod, name, value)
    try:
        yield endpoint
    finally:
        for mod, name, value in saved:
            setattr(mod, name, value)
        for key, value in saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
