"""Where ``pianoverse train`` gets its training frames: a name in a recipe -> ``cfg -> (train_set, None)``.

``lerobot`` is LeRobot's own dataset (``lerobot-train`` runs unchanged). ``windowed`` reads the same windows with
:class:`pianoverse.data.loader.WindowedFrames` (one vectorised gather per batch) and trains with
:mod:`pianoverse.train.loop`, since ``lerobot-train`` takes no other dataset. A registered source returns a
dataset that behaves like a ``LeRobotDataset`` to that loop: ``__getitem__`` gives the same tensors (windows +
``*_is_pad``), plus ``meta`` (a ``LeRobotDatasetMetadata``: stats, features, episodes with
``dataset_from_index`` / ``dataset_to_index``), ``episodes``, ``num_frames``, ``num_episodes`` and
``absolute_to_relative_idx`` (the ``EpisodeAwareSampler`` reads them); a ``collate_fn`` attribute (batches
assembled by ``__getitems__``) is used as the DataLoader's collate function.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from pianoverse.errors import InputError

DataSource = Callable[[Any], tuple[Any, Any]]
"""``cfg -> (train_dataset, eval_dataset | None)`` for a ``TrainPipelineConfig``."""
LEROBOT = "lerobot"
# None = LeRobot's own make_train_eval_datasets, inside lerobot-train
DATA_SOURCES: dict[str, DataSource | None] = {LEROBOT: None}


class WindowedTrainSet:
    """:class:`pianoverse.data.loader.WindowedFrames` with the attributes the training loop reads."""

    def __init__(self, frames: Any, meta: Any, episodes: list[int] | None = None):
        from pianoverse.data.loader import passthrough_collate

        self.frames, self.meta = frames, meta
        self.collate_fn = passthrough_collate
        # the EpisodeAwareSampler yields absolute rows: map them onto our items for a subset
        self.episodes = episodes
        rows = frames.rows
        self.absolute_to_relative_idx = None if rows is None else {int(r): i for i, r in enumerate(rows)}
        self.num_frames, self.num_episodes = len(frames), meta.total_episodes

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.frames[i]

    def __getitems__(self, indices: Sequence[int]) -> dict[str, Any]:
        return self.frames.__getitems__(indices)


def windowed_datasets(cfg: Any) -> tuple[WindowedTrainSet, None]:
    """Data source ``windowed``: the policy's windows from WindowedFrames (all or ``dataset.episodes``; no eval split)."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from pianoverse.data.loader import WindowedFrames

    if cfg.dataset.eval_split:
        raise InputError("data_source 'windowed' has no eval split: unset dataset.eval_split")
    meta = LeRobotDatasetMetadata(cfg.dataset.repo_id, root=cfg.dataset.root, revision=cfg.dataset.revision)
    episodes = None if cfg.dataset.episodes is None else sorted({int(e) for e in cfg.dataset.episodes})
    frames = WindowedFrames(
        meta.root, delta_timestamps=resolve_delta_timestamps(cfg.policy, meta), episodes=episodes
    )
    return WindowedTrainSet(frames, meta, episodes), None


DATA_SOURCES["windowed"] = windowed_datasets


def register_data_source(name: str, factory: DataSource) -> None:
    """Make ``data_source: <name>`` in a recipe use ``factory(cfg) -> (train_dataset, eval_dataset | None)``."""
    DATA_SOURCES[name] = factory
