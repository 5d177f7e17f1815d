"""huggingface_hub's fetch errors as one line a user can act on: no such repo, no such revision, no Hub.

A download meets three failures that are not bugs: the repo does not exist (or is private), the revision does
not, or the Hub cannot be reached (``HF_HUB_OFFLINE`` set, or no network: huggingface_hub raises
``OfflineModeIsEnabled`` or ``httpx.ConnectError`` from an API call, ``LocalEntryNotFoundError`` from a download
that found nothing in the local cache). :func:`fetch_errors` turns each into the caller's error class with a
message that starts with what was asked for (``policy org/name@main: ...``), so every command that fetches from
the Hub says it the same way.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


def unreachable_errors() -> tuple[type[Exception], ...]:
    """The exceptions that mean 'the Hub cannot be reached' (offline mode, no network, nothing cached)."""
    import httpx
    from huggingface_hub.errors import LocalEntryNotFoundError, OfflineModeIsEnabled

    return (OfflineModeIsEnabled, httpx.TransportError, LocalEntryNotFoundError)


def unreachable_message(where: str) -> str:
    from huggingface_hub import constants

    offline = " (HF_HUB_OFFLINE is set)" if constants.HF_HUB_OFFLINE else ""
    return f"{where}: cannot download it: the Hub is not reachable{offline} and it is not in the local cache"


@contextmanager
def fetch_errors(where: str, kind: str, revision: str, error: type[Exception]) -> Iterator[None]:
    """Inside the block, a missing repo / revision or an unreachable Hub raises ``error`` naming ``where``
    (e.g. ``policy org/name@main``); ``kind`` is the repo type in words (``model``, ``dataset``)."""
    from huggingface_hub.errors import HfHubHTTPError, RepositoryNotFoundError, RevisionNotFoundError

    try:
        yield
    except RepositoryNotFoundError:
        raise error(f"{where}: no such {kind} repo on the Hub (or it is private: log in first)") from None
    except RevisionNotFoundError:
        raise error(f"{where}: the repo has no revision {revision!r} (a tag, branch or commit)") from None
    except unreachable_errors():
        raise error(unreachable_message(where)) from None
    except HfHubHTTPError as e:
        raise error(f"{where}: the Hub answered {str(e).splitlines()[0]}") from None
