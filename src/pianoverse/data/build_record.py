"""The one reader of a dataset's build record, ``meta/pianoverse_build.json`` (what was built from what).

The build writes it (:func:`pianoverse.data.merge.build_info`); the build's resume check, the build report, the
Hub push and the DAgger labeller read it here, so a damaged record gets the same error everywhere, naming the
file, instead of a JSON traceback::

    record = read_build_record(root)               # None: no record (not a pianoverse build, or not finished)
    record = read_build_record(root, required=True, error=HubError)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pianoverse.data.features import BUILD_FILE
from pianoverse.errors import InputError


class BuildRecordError(InputError):
    """A build record that is missing where it must exist, or is not a JSON object; the message names the file."""


def read_build_record(
    root: str | Path, *, required: bool = False, error: type[Exception] = BuildRecordError
) -> dict[str, Any] | None:
    """The build record of the dataset at ``root``; None when it has none (``required``: raise ``error``)."""
    path = Path(root) / BUILD_FILE
    if not path.is_file():
        if required:
            raise error(f"{path}: build record not found (which spec built this dataset)")
        return None
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise error(f"{path}: build record is not valid JSON ({e})") from None
    if not isinstance(record, dict):
        raise error(f"{path}: build record must be a JSON object, got {type(record).__name__}")
    return record


def record_ik_options(record: dict[str, Any] | None) -> dict[str, Any]:
    """The IKConfig options of the record's IK expert (``spec.specialists.ik``); ``{}`` when it had none."""
    ik = (((record or {}).get("spec") or {}).get("specialists") or {}).get("ik")
    return dict(ik) if isinstance(ik, dict) else {}
