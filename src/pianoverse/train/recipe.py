"""``pianoverse train RECIPE.yaml``: a recipe file -> one training run, in this process (or under accelerate).

A recipe names a policy preset (``policies/presets/*.json``), the ``lerobot-train`` settings (nested as its
``--a.b=value`` flags) and a data source. The recipe is flattened into those flags; then:

* ``data_source: lerobot`` (default): the run is exactly ``lerobot-train <flags>`` — LeRobot's own ``train()``
  parses them, so checkpoints, resume, logging and Hub push behave as with the console script;
* any other source (``windowed``: :class:`pianoverse.data.loader.WindowedFrames`, or one registered with
  :func:`pianoverse.train.sources.register_data_source`): LeRobot's trainer has no hook for another dataset,
  so the run is ``python -m pianoverse.train.loop --data_source=NAME <flags>``, our loop on LeRobot's
  building blocks (:mod:`pianoverse.train.loop` lists them), with the same flags and checkpoint layout, and
  progress in ``<output_dir>/train_progress.json`` (:mod:`pianoverse.train.progress`).

``pianoverse train RECIPE --dry-run`` prints the command that will run. Several processes (GPUs, or CPU
processes): ``accelerate launch --num_processes N $(which pianoverse) train RECIPE`` (``batch_size`` is per
process).

Recipe keys::

    preset: ../policies/presets/fmt-base.json   # relative to the recipe file; its fields become --policy.*
    data_source: lerobot                        # a name from DATA_SOURCES (pluggable, see register_data_source)
    epochs: 2000                                # optional: train.steps = ceil(epochs * frames / batch_size), frames
                                                # of train.dataset.episodes when given, else of the whole dataset
    train: {dataset: {repo_id: ..., root: ...}, policy: {...}, batch_size: ..., output_dir: ..., ...}
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pianoverse.config import from_dict, parse_overrides, read_mapping
from pianoverse.errors import InputError
from pianoverse.policies.checkpoint import LAST_CHECKPOINT
from pianoverse.train.progress import OnProgress, clear_never_checkpointed, never_checkpointed, read_progress
from pianoverse.train.sources import DATA_SOURCES, LEROBOT

RECIPE_KEYS = {"preset", "data_source", "epochs", "train", "description"}
TRAIN_LOOP_MODULE = "pianoverse.train.loop"


class RecipeError(InputError):
    """A recipe file cannot be used; the message names the file and the problem."""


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
    over = parse_overrides(overrides, RecipeError)
    if resume:
        ckpt = output_dir(recipe, overrides) / LAST_CHECKPOINT / "train_config.json"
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
    out = Path(str(flat["output_dir"]))
    if out.exists() and not never_checkpointed(out):
        raise RecipeError(
            f"{recipe.path}: output_dir {flat['output_dir']} exists; pass --resume to continue it"
        )
    return [f"--{k}={_flag_value(v)}" for k, v in flat.items()]


@contextlib.contextmanager
def _argv(program: str, args: list[str]) -> Iterator[None]:
    """LeRobot's config parser reads ``sys.argv``: set it for the one call."""
    saved = sys.argv
    sys.argv = [program, *args]
    try:
        yield
    finally:
        sys.argv = saved


def _runner(recipe: Recipe) -> list[str]:
    """The program (argv prefix) a recipe runs: lerobot-train, or the train loop with the data source named."""
    if recipe.data_source == LEROBOT:
        return ["lerobot-train"]
    return ["python", "-m", TRAIN_LOOP_MODULE, f"--data_source={recipe.data_source}"]


def output_dir(recipe: Recipe, overrides: Sequence[str] = ()) -> Path:
    """Where the run writes its checkpoints: an ``--output_dir`` override, else the recipe's."""
    return Path(str(parse_overrides(overrides, RecipeError).get("output_dir", recipe.output_dir)))


def run(
    recipe_path: str | Path,
    overrides: Sequence[str] = (),
    resume: bool = False,
    on_progress: OnProgress | None = None,
) -> Path:
    """Train from a recipe (see the module docstring for which loop runs); returns the output directory.

    ``on_progress`` gets the loop's :class:`~pianoverse.train.progress.Progress` at its start, every
    ``log_freq`` steps and at its end; ``lerobot-train`` reports nothing while it runs, so for
    ``data_source: lerobot`` it is called once, after the run, with the last checkpoint's step.
    """
    recipe = load_recipe(recipe_path)
    args = build_args(recipe, overrides, resume)
    out = output_dir(recipe, overrides)
    if not resume:
        clear_never_checkpointed(out)  # a run stopped before its first checkpoint starts again
    from lerobot.utils.import_utils import register_third_party_plugins

    from pianoverse.policies import register_all

    register_third_party_plugins()
    register_all()
    if recipe.data_source == LEROBOT:
        from lerobot.scripts import lerobot_train

        with _argv("lerobot-train", args):
            lerobot_train.train()
        if on_progress is not None and (progress := read_progress(out)) is not None:
            on_progress(progress)
    else:
        from pianoverse.train import loop

        with _argv(TRAIN_LOOP_MODULE, args):
            loop.train(data_source=DATA_SOURCES[recipe.data_source], on_progress=on_progress)
    return out


def command_line(recipe_path: str | Path, overrides: Sequence[str] = (), resume: bool = False) -> str:
    """The command that ``run`` is equivalent to (for --dry-run and docs)."""
    import shlex

    recipe = load_recipe(recipe_path)
    return shlex.join([*_runner(recipe), *build_args(recipe, overrides, resume)])
