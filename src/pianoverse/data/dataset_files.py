"""The files of a dataset being written, each appearing atomically (:mod:`pianoverse.atomic`).

:class:`AtomicParquet` keeps a ``pq.ParquetWriter`` open on a hidden temp name that becomes the real file on
``close()``; :func:`atomic_json` and :func:`atomic_parquet_df` rewrite ``info.json`` / ``stats.json`` /
``tasks.parquet`` whole. :func:`schema_with_fingerprint` is the schema metadata ``datasets`` writes.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pianoverse.atomic import atomic_file


def atomic_json(obj: Any, path: Path) -> None:
    from lerobot.utils.io_utils import write_json

    with atomic_file(path) as tmp:
        write_json(obj, tmp)


def atomic_parquet_df(df: Any, path: Path) -> None:
    with atomic_file(path) as tmp:
        df.to_parquet(tmp)


class AtomicParquet:
    """A ``pq.ParquetWriter`` on :func:`atomic_file`'s temp path, which becomes ``path`` on ``close()``."""

    def __init__(self, path: Path, schema: pa.Schema, **kwargs: Any):
        self.path = path
        self._file = atomic_file(path)
        self.tmp = self._file.__enter__()
        try:
            self.writer = pq.ParquetWriter(self.tmp, schema=schema, **kwargs)
        except BaseException:
            self._file.__exit__(*sys.exc_info())
            raise

    def write_table(self, table: pa.Table) -> None:
        self.writer.write_table(table)

    def size_in_mb(self) -> float:
        return self.tmp.stat().st_size / (1024**2)

    def close(self) -> None:
        self.writer.close()
        self._file.__exit__(None, None, None)


def schema_with_fingerprint(schema: pa.Schema, cols: Mapping[str, np.ndarray]) -> pa.Schema:
    """Schema metadata as ``datasets`` writes it: HF features plus a fingerprint of the file's first episode."""
    import hashlib
    import json

    digest = hashlib.blake2b(digest_size=8)
    for key in sorted(cols):
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(cols[key]).tobytes())
    hf = json.loads(schema.metadata[b"huggingface"])
    hf["fingerprint"] = digest.hexdigest()
    return schema.with_metadata({**schema.metadata, b"huggingface": json.dumps(hf).encode()})
