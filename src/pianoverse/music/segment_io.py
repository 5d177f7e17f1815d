"""Segments as rows and parquet files: what the catalogue cache, the shipped builds and the user index store.

A row holds a segment's metadata and its note arrays as lists (JSON-ready, for the user index and for the
build workers to return); a catalogue parquet file is one row per segment with the build report in the schema
metadata. Reading avoids ``pyarrow.dataset`` and pandas, so a cached catalogue loads without their import time.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.music._io import atomic_write_bytes
from pianoverse.music.segments import Segment

META_FIELDS = (
    "id", "song_id", "source", "title", "start_s", "duration_s", "n_notes", "split", "licence",
    "collection", "composer", "hands_used", "path", "stretch",
)  # fmt: skip
ARRAY_FIELDS = {
    "pitch": np.int16, "onset": np.float64, "offset": np.float64, "velocity": np.int16,
    "fingering": np.int8, "left": bool,
}  # fmt: skip


def segment_to_row(seg: Segment) -> dict[str, Any]:
    row: dict[str, Any] = {k: getattr(seg, k) for k in META_FIELDS}
    for k in ARRAY_FIELDS:
        row[k] = getattr(seg, k).tolist()
    row["left"] = [int(x) for x in seg.left]  # stored as int8 (a bool column reads back through pandas)
    row["sustain_on"] = seg.sustain_arr[:, 0].tolist()
    row["sustain_off"] = seg.sustain_arr[:, 1].tolist()
    return row


def row_to_segment(row: dict[str, Any]) -> Segment:
    arrays = {k: np.asarray(row[k], dtype=t) for k, t in ARRAY_FIELDS.items()}
    ped = np.stack([np.asarray(row["sustain_on"], float), np.asarray(row["sustain_off"], float)], axis=1)
    # A user index written before catalogue version 3 has no stretch: those windows were cut unstretched.
    meta = {k: row.get(k, 1.0) if k == "stretch" else row[k] for k in META_FIELDS}
    return Segment(**meta, **arrays, sustain_arr=ped.reshape(-1, 2))


def write_parquet(path: Path, segments: Sequence[Segment], report: dict[str, Any]) -> None:
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [segment_to_row(s) for s in segments]
    list_types = {
        "pitch": pa.list_(pa.int16()), "onset": pa.list_(pa.float64()), "offset": pa.list_(pa.float64()),
        "velocity": pa.list_(pa.int16()), "fingering": pa.list_(pa.int8()), "left": pa.list_(pa.int8()),
        "sustain_on": pa.list_(pa.float64()), "sustain_off": pa.list_(pa.float64()),
    }  # fmt: skip
    meta_types = {k: pa.string() for k in META_FIELDS}
    meta_types.update(start_s=pa.float64(), duration_s=pa.float64(), n_notes=pa.int32(), hands_used=pa.int8(),
                      stretch=pa.float64())  # fmt: skip
    schema = pa.schema([(k, meta_types[k]) for k in META_FIELDS] + list(list_types.items()))
    schema = schema.with_metadata({"pianoverse": json.dumps(report, sort_keys=True)})
    table = pa.Table.from_pylist(rows, schema=schema)
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    atomic_write_bytes(path, buf.getvalue())


def _arrow_np(arr: Any) -> np.ndarray:
    """A null-free numeric Arrow array as numpy, straight from its buffer (pyarrow's own to_numpy
    imports pandas, which would dominate the load of robopianist's demo segments)."""
    dtype = _ARROW_NP[str(arr.type)]
    if len(arr) == 0:
        return np.empty(0, dtype)
    return np.frombuffer(arr.buffers()[1], dtype=dtype)[arr.offset : arr.offset + len(arr)]


_ARROW_NP = {"int8": np.int8, "int16": np.int16, "int32": np.int32, "int64": np.int64, "double": np.float64}


def read_parquet(path: Path) -> tuple[list[Segment], dict[str, Any]]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.ParquetFile(path).read()  # not read_table: that imports pyarrow.dataset and pandas
    report = json.loads((table.schema.metadata or {}).get(b"pianoverse", b"{}"))
    names = set(table.schema.names)  # a pre-version-3 file has no stretch (cut unstretched)
    cols = {k: table.column(k).to_pylist() if k in names else [1.0] * table.num_rows for k in META_FIELDS}
    lists = {}
    for k in list(ARRAY_FIELDS) + ["sustain_on", "sustain_off"]:
        col = table.column(k).combine_chunks()
        vals = col.values
        if pa.types.is_boolean(vals.type):
            vals = vals.cast(pa.int8())
        lists[k] = (_arrow_np(col.offsets), _arrow_np(vals))
    segs = []
    for i in range(table.num_rows):
        arr = {}
        for k, (off, vals) in lists.items():
            arr[k] = vals[off[i] : off[i + 1]]
        ped = (
            np.stack([arr.pop("sustain_on"), arr.pop("sustain_off")], axis=1)
            .astype(np.float64)
            .reshape(-1, 2)
        )
        for k, t in ARRAY_FIELDS.items():
            arr[k] = np.asarray(arr[k], dtype=t)
        segs.append(Segment(**{k: cols[k][i] for k in META_FIELDS}, **arr, sustain_arr=ped))
    return segs, report
