"""How data parquet files are encoded: :class:`ParquetOptions`, LeRobot's defaults and a compact setting.

:data:`LEROBOT_PARQUET` reproduces lerobot's ``snappy`` + dictionary defaults; :data:`COMPACT_PARQUET` (zstd-9,
byte-stream-split floats) is the smallest setting measured that still writes fast (``benchmarks/data_path.py``;
figures in ``docs/results/data_path.md``). Any of them stays readable by ``LeRobotDataset`` and ``datasets``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import pyarrow as pa


@dataclass(frozen=True)
class ParquetOptions:
    """How data parquet files are encoded (the meta/ files always use lerobot's defaults).

    ``dictionary``: ``"all"`` (lerobot), ``"none"``, or ``"non_float"`` (dictionary only for integer columns).
    ``byte_stream_split``: BYTE_STREAM_SPLIT for float columns — the byte planes of smooth trajectories
    and of 0/1 goal rows compress far better under zstd than interleaved floats.
    """

    compression: str = "snappy"
    compression_level: int | None = None
    dictionary: Literal["all", "none", "non_float"] = "all"
    byte_stream_split: bool = False
    data_page_size: int | None = None

    def writer_kwargs(self, schema: pa.Schema) -> dict[str, Any]:
        floats = [_leaf_path(f) for f in schema if _is_float_field(f)]
        non_floats = [_leaf_path(f) for f in schema if not _is_float_field(f)]
        kwargs: dict[str, Any] = {"compression": self.compression}
        if self.compression_level is not None:
            kwargs["compression_level"] = self.compression_level
        if self.dictionary == "all":
            kwargs["use_dictionary"] = True
        elif self.dictionary == "none":
            kwargs["use_dictionary"] = False
        else:
            kwargs["use_dictionary"] = non_floats
        if self.byte_stream_split and floats:
            kwargs["use_byte_stream_split"] = floats
        if self.data_page_size is not None:
            kwargs["data_page_size"] = self.data_page_size
        return kwargs


def _leaf_path(field: pa.Field) -> str:
    """Parquet column path of a (list-nested) Arrow field, e.g. ``action.list.element``."""
    path, t = field.name, field.type
    while pa.types.is_list(t) or pa.types.is_fixed_size_list(t) or pa.types.is_large_list(t):
        path, t = f"{path}.list.element", t.value_type
    return path


def _is_float_field(field: pa.Field) -> bool:
    t = field.type
    while pa.types.is_list(t) or pa.types.is_fixed_size_list(t) or pa.types.is_large_list(t):
        t = t.value_type
    return pa.types.is_floating(t)


LEROBOT_PARQUET = ParquetOptions()  # dataset_writer.py: compression="snappy", use_dictionary=True
# zstd + byte-stream-split floats, dictionary kept for integer columns: the smallest files at a write speed that
# keeps up with the rollouts on RP1M-shaped data (benchmarks/data_path.py, docs/results/data_path.md).
COMPACT_PARQUET = ParquetOptions(
    compression="zstd", compression_level=9, dictionary="non_float", byte_stream_split=True
)
