"""Merging a build's shards into the LeRobot dataset: frames, the episodes side table, build info, card, checksums."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_write_bytes, atomic_write_json
from pianoverse.data import features as F
from pianoverse.data.episodes import ShardMeta, load_shard, song_shards
from pianoverse.data.report import render_card
from pianoverse.data.spec import BuildSpec, Card
from pianoverse.data.verify import write_checksums
from pianoverse.music.selector import lerobot_task


def iter_episodes(
    work: Path, built: list[dict[str, Any]]
) -> Iterator[tuple[dict[str, np.ndarray], ShardMeta]]:
    for summary in built:
        for path in song_shards(work, summary["song_id"]):
            yield load_shard(path)


def open_writer(root: Path, spec: BuildSpec) -> Any:
    """The one place that decides how frames reach disk: pianoverse.data.writer's batched EpisodeWriter."""
    from pianoverse.data.writer import COMPACT_PARQUET, LEROBOT_PARQUET, EpisodeWriter

    parquet = COMPACT_PARQUET if spec.parquet == "compact" else LEROBOT_PARQUET
    return EpisodeWriter.create(
        root, spec.repo_id, spec.fps, F.dataset_features(), F.ROBOT_TYPE, parquet=parquet
    )


def write_dataset(
    card: Card, root: Path, work: Path, built: list[dict[str, Any]], skipped: list[dict[str, Any]]
) -> None:
    """Merge the shards into ``root``: LeRobot files, the episodes side table, build info, card, checksums."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = []
    with open_writer(root, card.spec) as writer:
        for arrays, meta in iter_episodes(work, built):
            index = writer.add_episode(arrays, task=lerobot_task(meta.song_id))
            rows.append({"episode_index": index, **meta.row()})
    types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string()}
    schema = pa.schema([(c, types[t]) for c, (t, _) in F.EPISODE_COLUMNS.items()])
    table = pa.Table.from_pylist(rows, schema=schema)
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf, compression="zstd")
    atomic_write_bytes(root / F.EPISODES_TABLE, buf.getvalue().to_pybytes())
    atomic_write_json(root / F.BUILD_FILE, build_info(card, built, skipped), sort_keys=True)
    atomic_write_bytes(root / "README.md", render_card(card, root, rows).encode())
    write_checksums(root)


def song_licence(song_id: str) -> str:
    """The licence notice of a song's source (the card must carry every one), or 'unknown'."""
    try:
        if song_id.startswith("robopianist/"):
            from pianoverse.music.builtin import (
                DEBUG_LICENCE,
                ROUSSEAU,
                ROUSSEAU_LICENCE,
                robopianist_version,
            )

            name = song_id.split("/", 1)[1]
            return (ROUSSEAU_LICENCE if name in ROUSSEAU else DEBUG_LICENCE).format(
                version=robopianist_version()
            )
        if song_id.lower().endswith((".mid", ".midi", ".proto")):
            return "unknown (user MIDI file)"
        from pianoverse.music import load_segment

        return load_segment(song_id).licence or "unknown"
    except Exception as e:  # noqa: BLE001 - a missing music module must not stop the build; say so instead
        return f"unknown ({type(e).__name__}: {e})"


def build_info(card: Card, built: list[dict[str, Any]], skipped: list[dict[str, Any]]) -> dict[str, Any]:
    """meta/pianoverse_build.json: what was built from what (deterministic: no times, no paths)."""
    from pianoverse import __version__

    spec = card.spec
    return {
        **spec.identity(),
        "codebase_version": spec.codebase_version,
        "pianoverse_version": __version__,
        "spec": spec.to_dict(),
        "songs": [
            {
                **{k: s[k] for k in ("song_id", "specialist_id", "env", "expert_episodes", "expert_f1")},
                "licence": song_licence(s["song_id"]),
            }
            for s in built
        ],
        "skipped": skipped,
    }
