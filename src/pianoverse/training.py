"""``pianoverse train RECIPE.yaml``: a recipe file -> the same ``lerobot-train`` run, in this process.

A recipe names a policy preset (``policies/presets/*.json``), the ``lerobot-train`` settings (nested as its
``--a.b=value`` flags) and a data source. Running it is exactly ``lerobot-train <flags>``: the recipe is
flattened into flags and LeRobot's own ``train()`` parses them, so checkpoints, resume, logging and Hub push
behave as with the console script. ``pianoverse train RECIPE --dry-run`` prints that command.

Recipe keys::

    preset: ../policies/presets/fmt-base.json   # relative to the recipe file; its fields become --policy.*
    data_source: lerobot                        # a name from DATA_SOURCES (pluggable, see register_data_source)
    epochs: 2000                                # optional: train.steps = ceil(epochs * frames / batch_size), frames
                                                # of train.dataset.episodes when given, else of the whole dataset
    train: {dataset: {repo_id: ..., root: ...}, policy: {...}, batch_size: ..., output_dir: ..., ...}

Data sources: ``lerobot`` (default) is LeRobot's ``make_train_eval_datasets`` (a ``LeRobotDataset`` with the
policy's delta timestamps). ``windowed`` reads the same windows with :class:`pianoverse.data.loader.WindowedFrames`
(one vectorised gather per batch). Another source is a function ``TrainPipelineConfig -> (train_ds, eval_ds |
None)`` whose dataset behaves like a ``LeRobotDataset`` to ``lerobot_train.train``: ``__getitem__`` gives the
same tensors (windows + ``*_is_pad``), plus ``meta`` (a ``LeRobotDatasetMetadata``: stats, features, episodes
with ``dataset_from_index``/``dataset_to_index``), ``episodes``, ``num_frames``, ``num_episodes`` and
``absolute_to_relative_idx`` (the EpisodeAwareSampler reads them); a dataset with a ``collate_fn`` attribute
(batches assembled by ``__getitems__``) gets that collate function in lerobot-train's DataLoader.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pianoverse.config import from_dict, read_mapping

RECIPE_KEYS = {"preset", "data_source", "epochs", "train", "description"}
DataSource = Callable[[Any], tuple[Any, Any]]
# None = LeRobot's own make_train_eval_datasets
DATA_SOURCES: dict[str, DataSource | None] = {"lerobot": None}


class _MetaWithCollate:
    """LeRobotDatasetMetadata proxy: lerobot-train picks its (patched) ``lerobot_collate_fn`` only when
    ``meta.has_language_columns`` is true, which is how a batch-assembling dataset gets its collate function."""

    def __init__(self, meta: Any):
        self._meta = meta
        self.has_language_columns = True

    def __getattr__(self, name: str) -> Any:
        return getattr(self._meta, name)


class WindowedTrainSet:
    """:class:`pianoverse.data.loader.WindowedFrames` with the attributes lerobot_train.train() reads."""

    def __init__(self, frames: Any, meta: Any, episodes: list[int] | None = None):
        from pianoverse.data.loader import passthrough_collate

        self.frames, self.meta = frames, _MetaWithCollate(meta)
        self.collate_fn = passthrough_collate
        # lerobot-train's EpisodeAwareSampler yields absolute rows: map them onto our items for a subset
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
        raise RecipeError("data_source 'windowed' has no eval split: unset dataset.eval_split")
    meta = LeRobotDatasetMetadata(cfg.dataset.repo_id, root=cfg.dataset.root, revision=cfg.dataset.revision)
    episodes = None if cfg.dataset.episodes is None else sorted({int(e) for e in cfg.dataset.episodes})
    frames = WindowedFrames(
        meta.root, delta_timestamps=resolve_delta_timestamps(cfg.policy, meta), episodes=episodes
    )
    return WindowedTrainSet(frames, meta, episodes), None


DATA_SOURCES["windowed"] = windowed_datasets


class RecipeError(ValueError):
    """A recipe file cannot be used; the message names the file and the problem."""


def register_data_source(name: str, factory: DataSource) -> None:
    """Make ``data_source: <name>`` in a recipe use ``factory(cfg) -> (train_dataset, eval_dataset | None)``."""
    DATA_SOURCES[name] = factory


@dataclass
class RecipeFields:
    """A recipe file's top level, as typed by :func:`pianoverse.config.from_dict`."""

    train: dict[str, Any]
    preset: str | None = None
    data_source: str = "lerobot"
    epochs: float | None = None
    description: str = ""


@dataclass
class Recipe:
    path: Path
    preset: dict[str, Any]
    train: dict[str, Any]
    data_source: str = "lerobot"
    epochs: float | None = None
    description: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def output_dir(self) -> Path:
        return Path(self.train["output_dir"])


def load_recipe(path: str | Path) -> Recipe:
    """Read and check a recipe file; every problem is a :class:`RecipeError` naming the file."""
    path = Path(path)
    raw = read_mapping(path, "recipe file", RecipeError, allowed=RECIPE_KEYS)
    if not isinstance(raw.get("train"), dict):
        raise RecipeError(f"{path}: 'train' must be a mapping of lerobot-train settings")
    fields = from_dict(RecipeFields, raw, str(path), error=RecipeError)
    train = fields.train
    if not train.get("output_dir"):
        raise RecipeError(
            f"{path}: train.output_dir is required (it is where checkpoints go and resume reads)"
        )
    source = fields.data_source
    if source not in DATA_SOURCES:
        raise RecipeError(f"{path}: data_source {source!r} is not registered; known: {sorted(DATA_SOURCES)}")
    preset: dict[str, Any] = {}
    if fields.preset:
        preset_path = (path.parent / fields.preset).resolve()
        if not preset_path.is_file():
            raise RecipeError(f"{path}: preset {fields.preset!r} not found (looked at {preset_path})")
        try:
            preset = {k: v for k, v in json.loads(preset_path.read_text()).items() if not k.startswith("_")}
        except json.JSONDecodeError as e:
            raise RecipeError(f"{preset_path}: preset is not valid JSON ({e})") from e
    epochs = fields.epochs
    if epochs is not None and epochs <= 0:
        raise RecipeError(f"{path}: epochs must be a positive number, got {epochs!r}")
    return Recipe(path, preset, train, source, epochs, fields.description)


def parse_overrides(args: Sequence[str]) -> dict[str, str]:
    """``--steps=10 --policy.dim=64`` (or without the dashes) -> {"steps": "10", "policy.dim": "64"}."""
    out: dict[str, str] = {}
    for a in args:
        key, sep, value = a.lstrip("-").partition("=")
        if not sep or not key:
            raise RecipeError(f"override {a!r} must look like --key=value (e.g. --steps=100)")
        out[key] = value
    return out


def _flag_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list | tuple | dict):
        return json.dumps(v, separators=(",", ":"))
    return str(v)


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flatten(v, key + "."))
        elif v is not None:
            out[key] = v
    return out


def _steps_from_epochs(recipe: Recipe, flat: dict[str, Any]) -> int:
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(flat["dataset.repo_id"], root=flat.get("dataset.root"))
    frames = meta.total_frames
    episodes = flat.get("dataset.episodes")
    if episodes is not None:  # epochs of the episodes trained on, not of the whole dataset
        chosen = {int(e) for e in (json.loads(episodes) if isinstance(episodes, str) else episodes)}
        frames = sum(int(ep["length"]) for ep in meta.episodes if int(ep["episode_index"]) in chosen)
    return max(1, math.ceil(recipe.epochs * frames / int(flat.get("batch_size", 8))))


def build_args(recipe: Recipe, overrides: Sequence[str] = (), resume: bool = False) -> list[str]:
    """The ``lerobot-train`` flags for this recipe (overrides win over the recipe, the recipe over the preset)."""
    over = parse_overrides(overrides)
    if resume:
        ckpt = recipe.output_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        if not ckpt.is_file():
            raise RecipeError(f"{recipe.path}: nothing to resume, {ckpt} does not exist")
        return ["--resume=true", f"--config_path={ckpt}", *(f"--{k}={v}" for k, v in over.items())]
    flat = {f"policy.{k}": v for k, v in recipe.preset.items()}
    flat.update(_flatten(recipe.train))
    flat.update(over)
    if "dataset.repo_id" not in flat:
        raise RecipeError(f"{recipe.path}: train.dataset.repo_id is required")
    if "policy.type" not in flat and "policy.path" not in flat:
        raise RecipeError(f"{recipe.path}: set a preset (with a 'type') or train.policy.type")
    if recipe.epochs is not None and "steps" not in flat:
        flat["steps"] = _steps_from_epochs(recipe, flat)
    if Path(str(flat["output_dir"])).exists():
        raise RecipeError(
            f"{recipe.path}: output_dir {flat['output_dir']} exists; pass --resume to continue it"
        )
    return [f"--{k}={_flag_value(v)}" for k, v in flat.items()]


@contextlib.contextmanager
def _data_source(name: str) -> Iterator[None]:
    """Swap the dataset factory lerobot_train.train() calls, for the duration of one run."""
    factory = DATA_SOURCES[name]
    if factory is None:
        yield
        return
    import lerobot.scripts.lerobot_train as lt

    saved = lt.make_train_eval_datasets, lt.lerobot_collate_fn
    collate: dict[str, Any] = {}

    def make(cfg: Any) -> tuple[Any, Any]:
        train_set, eval_set = factory(cfg)
        collate["fn"] = getattr(train_set, "collate_fn", None)
        return train_set, eval_set

    def collate_fn(batch: Any) -> Any:
        return (collate.get("fn") or saved[1])(batch)

    lt.make_train_eval_datasets, lt.lerobot_collate_fn = make, collate_fn
    try:
        yield
    finally:
        lt.make_train_eval_datasets, lt.lerobot_collate_fn = saved


@contextlib.contextmanager
def _argv(args: list[str]) -> Iterator[None]:
    saved = sys.argv
    sys.argv = ["lerobot-train", *args]
    try:
        yield
    finally:
        sys.argv = saved


def run(recipe_path: str | Path, overrides: Sequence[str] = (), resume: bool = False) -> Path:
    """Train from a recipe with LeRobot's trainer; returns the output directory."""
    recipe = load_recipe(recipe_path)
    args = build_args(recipe, overrides, resume)
    from lerobot.scripts import lerobot_train
    from lerobot.utils.import_utils import register_third_party_plugins

    from pianoverse.policies import register_all

    register_third_party_plugins()
    register_all()
    with _argv(args), _data_source(recipe.data_source):
        lerobot_train.train()
    return recipe.output_dir


def command_line(recipe_path: str | Path, overrides: Sequence[str] = (), resume: bool = False) -> str:
    """The equivalent ``lerobot-train`` command (for --dry-run and docs)."""
    import shlex

    return shlex.join(["lerobot-train", *build_args(load_recipe(recipe_path), overrides, resume)])
