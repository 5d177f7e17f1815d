"""``pianoverse compare RECIPE.yaml``: the OmniPianist scaling study as one resumable recipe.

For every model (a training recipe: DDIM U-Net, FM U-Net, FMT) and every training-set size (a set of songs),
train on the episodes of those songs in the RP1M++ dataset, then evaluate in-distribution and out-of-
distribution. The result is one table (markdown + CSV + JSON) and a plot of F1 against the number of training
songs, the shape of OmniPianist Fig. 8/9 (docs/references.md §3: sizes 12..900, in = ETUDE-12, OOD = 100 new songs).

Layout under ``out``::

    cells/<model>__<size>/train_recipe.yaml   the derived training recipe (a normal ``pianoverse train`` recipe)
    cells/<model>__<size>/train/              the training run's output (its LAST_CHECKPOINT is the policy)
    cells/<model>__<size>/eval_<name>/        eval_info.json + report for each eval split
    cells/<model>__<size>/cell.json           written last: its presence means the cell is done (skipped on rerun)
    compare.md / compare.csv / compare.json / f1_vs_songs.png   (pianoverse.pipelines.compare_table)

Budget: every cell trains for an explicit budget, ``budget: {steps: N}`` (optimiser steps) or ``budget:
{epochs: E}`` (epochs of *the cell's own* frames: steps = ceil(E * cell frames / batch size)), set once for all
cells and optionally per training-set size. A training recipe's own ``epochs`` (counted on the whole dataset)
is never used: it would give a small cell many more epochs of its own data than a large one. Each cell's
``cell.json`` and the table record the steps, batch size, cell frames and epochs of its own data.

Resume: a finished cell is skipped; an interrupted training resumes from its last checkpoint; a finished
evaluation (eval_info.json present) is not rerun.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from pianoverse.atomic import atomic_write_text
from pianoverse.config import from_dict, read_mapping
from pianoverse.errors import InputError
from pianoverse.eval.aggregate import load_eval_info, write_json_atomic
from pianoverse.pipelines.compare_table import CompareResult, write_table
from pianoverse.policies.checkpoint import LAST_CHECKPOINT

RECIPE_KEYS = {
    "description",
    "out",
    "dataset",
    "models",
    "train_sizes",
    "train_overrides",
    "eval",
    "torch_threads",
    "baselines",
    "budget",
}
CELL_FILE = "cell.json"


class CompareError(InputError):
    """A comparison recipe that cannot run; the message names the file and the field."""


@dataclass
class Budget:
    """A cell's training budget: ``steps`` optimiser steps, or ``epochs`` of the cell's own frames."""

    steps: int | None = None
    epochs: float | None = None

    def resolve(self, cell_frames: int, batch_size: int) -> dict[str, Any]:
        """The optimiser steps for this cell, and what they mean in epochs of its own data."""
        if self.steps is not None:
            steps = self.steps
        else:
            assert self.epochs is not None
            steps = max(1, math.ceil(self.epochs * cell_frames / batch_size))
        given = {"steps": self.steps} if self.steps is not None else {"epochs": self.epochs}
        epochs = steps * batch_size / cell_frames if cell_frames else float("nan")
        return {"given": given, "steps": steps, "batch_size": batch_size, "cell_frames": cell_frames,
                "epochs_of_cell_frames": epochs}  # fmt: skip


def _budget(value: Any, where: str) -> Budget:
    if not isinstance(value, dict) or len(value) != 1 or not set(value) <= {"steps", "epochs"}:
        raise CompareError(
            f"{where}: budget must be {{steps: N}} or {{epochs: E}} (epochs of the cell's frames)"
        )
    ((kind, n),) = value.items()
    ok = isinstance(n, int) if kind == "steps" else isinstance(n, int | float)
    if not ok or isinstance(n, bool) or n <= 0:
        raise CompareError(
            f"{where}: budget.{kind} must be a positive {'integer' if kind == 'steps' else 'number'}"
        )
    return Budget(**{kind: n})


@dataclass
class TrainSize:
    """One training-set size: a catalogue split (``train-300``), explicit songs, or the dataset's first N songs."""

    name: str
    split: str | None = None
    songs: list[str] | None = None
    first: int | None = None
    budget: Budget | None = None  # this size's own budget (else the recipe's)


@dataclass
class EvalSettings:
    splits: dict[str, str] = field(default_factory=lambda: {"in": "in", "ood": "ood"})  # column -> selector
    episodes: int = 1
    max_steps: int | None = None
    workers: int = 1
    seed: int = 0
    backend: str = "local"
    env: dict[str, Any] = field(default_factory=dict)


@dataclass
class CompareConfig:
    path: Path
    out: str
    dataset: dict[str, Any]  # {repo_id, root?}: the RP1M++ version every cell trains on
    models: dict[str, Path]  # model name -> training recipe file
    train_sizes: list[TrainSize]
    eval: EvalSettings
    # dotted lerobot-train settings applied to every cell (e.g. steps, policy.dim)
    train_overrides: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    # torch intra-op threads for training and eval in this process; 1 on small shared CPUs, where two threads
    # per process oversubscribe the cores
    torch_threads: int | None = None
    # untrained reference rows evaluated on the same splits (pianoverse.eval.policy.BASELINES: zero, random)
    baselines: list[str] = field(default_factory=list)
    budget: Budget | None = None  # every cell's budget unless its train size sets one

    def budget_of(self, size: TrainSize) -> Budget:
        budget = size.budget or self.budget
        assert budget is not None  # load_compare_recipe checks every size has one
        return budget


@dataclass
class Cell:
    """One (model, training-set size) pair and where its files go."""

    model: str
    size: TrainSize
    dir: Path
    budget: dict[str, Any] | None = None  # Budget.resolve(...) for this cell, set by run_compare

    @property
    def key(self) -> str:
        return f"{self.model}__{self.size.name}"


Trainer = Callable[[Cell, CompareConfig, list[str], list[int]], Path]  # -> checkpoint dir
# (checkpoint, song selector, out dir, settings) -> eval info; must write out/eval_info.json
Evaluator = Callable[[Path, str, Path, EvalSettings], dict[str, Any]]


# ------------------------------------------------------------------ recipe


def _size(entry: Any, src: str) -> TrainSize:
    if isinstance(entry, str):
        return TrainSize(name=entry, split=entry)
    if not isinstance(entry, dict) or "name" not in entry:
        raise CompareError(
            f"{src}: each train_sizes entry is a split name or a mapping with 'name', got {entry!r}"
        )
    unknown = set(entry) - {"name", "split", "songs", "first", "budget"}
    if unknown:
        raise CompareError(f"{src}: train_sizes[{entry['name']}] has unknown keys {sorted(unknown)}")
    given = [k for k in ("split", "songs", "first") if entry.get(k) is not None]
    if len(given) != 1:
        raise CompareError(f"{src}: train_sizes[{entry['name']}] needs exactly one of split / songs / first")
    songs = entry.get("songs")
    if isinstance(songs, str):
        songs = [s.strip() for s in songs.split(",") if s.strip()]
    first = entry.get("first")
    if first is not None and (not isinstance(first, int) or first < 1):
        raise CompareError(f"{src}: train_sizes[{entry['name']}].first must be a positive integer")
    budget = _budget(entry["budget"], f"{src}: train_sizes[{entry['name']}]") if "budget" in entry else None
    return TrainSize(str(entry["name"]), entry.get("split"), songs, first, budget)


def load_compare_recipe(path: str | Path) -> CompareConfig:
    """Read and check a comparison recipe; relative paths are relative to the recipe file."""
    path = Path(path)
    raw = read_mapping(
        path, "comparison recipe", CompareError, missing=FileNotFoundError, allowed=RECIPE_KEYS
    )
    for key in ("out", "dataset", "models", "train_sizes"):
        if not raw.get(key):
            raise CompareError(f"{path}: '{key}' is required")
    dataset = raw["dataset"]
    if not isinstance(dataset, dict) or "repo_id" not in dataset:
        raise CompareError(f"{path}: dataset must be a mapping with repo_id (and optionally root)")
    if not isinstance(raw["models"], dict):
        raise CompareError(f"{path}: models must map a model name to its training recipe")
    models = {}
    for name, recipe in raw["models"].items():
        p = (path.parent / str(recipe)).resolve()
        if not p.is_file():
            raise CompareError(f"{path}: models.{name}: training recipe {recipe!r} not found (looked at {p})")
        models[str(name)] = p
    settings = from_dict(EvalSettings, raw.get("eval"), str(path), error=CompareError, prefix="eval.")
    if not settings.splits:
        raise CompareError(f"{path}: eval.splits must name at least one split (e.g. in: in, ood: ood-100)")
    sizes = [_size(e, str(path)) for e in raw["train_sizes"]]
    names = [s.name for s in sizes]
    if len(set(names)) != len(names):
        raise CompareError(f"{path}: train_sizes names must be unique, got {names}")
    budget = _budget(raw["budget"], str(path)) if raw.get("budget") is not None else None
    unbudgeted = [s.name for s in sizes if s.budget is None and budget is None]
    if unbudgeted:
        raise CompareError(
            f"{path}: no training budget for {unbudgeted}: set budget: {{steps: N}} or {{epochs: E}} (epochs of "
            "each cell's own frames), for all cells or per train size"
        )
    overrides = dict(raw.get("train_overrides") or {})
    if {"steps", "epochs"} & set(overrides):
        raise CompareError(
            f"{path}: train_overrides must not set steps / epochs; give the budget with 'budget'"
        )
    return CompareConfig(
        path=path,
        out=str(raw["out"]),
        dataset=dict(dataset),
        models=models,
        train_sizes=sizes,
        eval=settings,
        train_overrides=overrides,
        description=str(raw.get("description", "")),
        torch_threads=_threads(raw.get("torch_threads"), path),
        baselines=_baselines(raw.get("baselines"), path),
        budget=budget,
    )


def _baselines(value: Any, path: Path) -> list[str]:
    from pianoverse.eval.policy import BASELINES

    names = list(value or [])
    bad = [b for b in names if b not in BASELINES]
    if bad:
        raise CompareError(f"{path}: baselines {bad} are not known; choose from {list(BASELINES)}")
    return names


def _threads(value: Any, path: Path) -> int | None:
    if value is None:
        return None
    if not isinstance(value, int) or value < 1:
        raise CompareError(f"{path}: torch_threads must be a positive integer or null, got {value!r}")
    return value


# ------------------------------------------------------------------ songs -> dataset episodes


def dataset_episodes_by_song(dataset: dict[str, Any]) -> dict[str, list[int]]:
    """Song id (the LeRobot task of an RP1M++ episode, see data/features.py) -> episode indices, in order."""
    return dataset_index(dataset)[0]


def dataset_index(dataset: dict[str, Any]) -> tuple[dict[str, list[int]], dict[int, int]]:
    """(song id -> episode indices, episode index -> frames) from the dataset's LeRobot metadata."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from pianoverse.music.selector import song_id_of_task

    try:
        meta = LeRobotDatasetMetadata(dataset["repo_id"], root=dataset.get("root"))
    except Exception as e:  # missing local dataset, offline Hub miss
        raise CompareError(
            f"dataset {dataset['repo_id']} (root={dataset.get('root')}) cannot be opened: {e}"
        ) from None
    out: dict[str, list[int]] = {}
    frames: dict[int, int] = {}
    for ep in meta.episodes:
        frames[int(ep["episode_index"])] = int(ep["length"])
        for task in ep["tasks"]:
            out.setdefault(song_id_of_task(str(task)), []).append(int(ep["episode_index"]))
    return out, frames


def size_songs(size: TrainSize, by_song: dict[str, list[int]]) -> list[str]:
    """The training songs of one size, checked against the dataset (a song with no episodes is an error)."""
    if size.first is not None:
        songs = list(by_song)[: size.first]
        if len(songs) < size.first:
            raise CompareError(
                f"train size {size.name}: the dataset has only {len(songs)} songs, asked for {size.first}"
            )
        return songs
    if size.songs is not None:
        songs = list(size.songs)
    else:
        from pianoverse.eval.evaluate import resolve_songs

        songs = [t for _, t in resolve_songs(str(size.split))]
    missing = [s for s in songs if s not in by_song]
    if missing:
        raise CompareError(
            f"train size {size.name}: {len(missing)} of {len(songs)} songs have no episodes in the dataset "
            f"(first: {missing[:3]})"
        )
    return songs


# ------------------------------------------------------------------ train / eval (real implementations)


def _deep_set(d: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    d[keys[-1]] = value


def cell_batch_size(cfg: CompareConfig, model: str) -> int:
    """The batch size a cell of ``model`` trains with: train_overrides, else its recipe, else lerobot-train's."""
    if "batch_size" in cfg.train_overrides:
        return int(cfg.train_overrides["batch_size"])
    train = read_mapping(cfg.models[model], "training recipe", CompareError).get("train") or {}
    if "batch_size" in train:
        return int(train["batch_size"])
    from lerobot.configs.train import TrainPipelineConfig

    return int(TrainPipelineConfig.__dataclass_fields__["batch_size"].default)


def write_cell_recipe(cell: Cell, cfg: CompareConfig, episodes: list[int]) -> Path:
    """The model's training recipe, pointed at this cell's dataset slice and output dir, for its budget."""
    if cell.budget is None:
        raise CompareError(f"cell {cell.key}: no resolved budget (run_compare sets it)")
    src = cfg.models[cell.model]
    recipe = read_mapping(src, "training recipe", CompareError)
    recipe.pop("epochs", None)  # epochs of the whole dataset: replaced by the cell's explicit steps
    if recipe.get("preset"):
        recipe["preset"] = str((src.parent / recipe["preset"]).resolve())
    train = recipe.setdefault("train", {})
    train["dataset"] = {**(train.get("dataset") or {}), **cfg.dataset, "episodes": episodes}
    for k, v in cfg.train_overrides.items():
        _deep_set(train, k, v)
    train["steps"] = int(cell.budget["steps"])
    train["output_dir"] = str((cell.dir / "train").resolve())
    recipe["description"] = (
        f"compare cell {cell.key} (from {src.name}): {len(episodes)} episodes, {train['steps']} steps "
        f"= {cell.budget['epochs_of_cell_frames']:.1f} epochs of its {cell.budget['cell_frames']} frames"
    )
    return atomic_write_text(cell.dir / "train_recipe.yaml", yaml.safe_dump(recipe, sort_keys=False))


def lerobot_trainer(cell: Cell, cfg: CompareConfig, songs: list[str], episodes: list[int]) -> Path:
    """Train with :func:`pianoverse.train.recipe.run` (the recipe's loop); resumes an interrupted run."""
    from pianoverse.train.recipe import run

    recipe = write_cell_recipe(cell, cfg, episodes)
    out = cell.dir / "train"
    last = out / LAST_CHECKPOINT / "train_config.json"
    done = cell.dir / "train_done.json"
    if not done.is_file():
        if out.exists() and not last.is_file():
            shutil.rmtree(out)  # started but never checkpointed: nothing to resume
        run(recipe, resume=last.is_file())
        write_json_atomic({"songs": songs, "episodes": len(episodes)}, done)
    ckpt = out / LAST_CHECKPOINT
    if not (ckpt / "config.json").is_file():
        raise CompareError(f"cell {cell.key}: training finished but {ckpt} has no config.json")
    return ckpt


def pianoverse_evaluator(ckpt: Path, selector: str, out: Path, settings: EvalSettings) -> dict[str, Any]:
    from pianoverse.eval.evaluate import evaluate, resolve_songs

    return evaluate(
        policy=str(ckpt),
        songs=resolve_songs(selector),
        out_dir=out,
        episodes=settings.episodes,
        workers=settings.workers,
        max_steps=settings.max_steps,
        seed=settings.seed,
        env_options=settings.env,
        backend=settings.backend,
        songs_label=selector,
    )


# ------------------------------------------------------------------ the cell loop


def _split_summary(info: dict[str, Any]) -> dict[str, Any]:
    piano = info["overall"]["piano"]
    keep = ("f1", "precision", "recall", "onset_f1", "sustain_f1")
    return {"n_songs": info["overall"]["n_songs"], **{k: piano[k] for k in keep}}


def run_cell(cell: Cell, cfg: CompareConfig, songs: list[str], episodes: list[int], trainer: Trainer,
             evaluator: Evaluator) -> dict[str, Any]:  # fmt: skip
    """Train (or resume) one cell, evaluate every split, write cell.json last."""
    t0 = time.perf_counter()
    ckpt = trainer(cell, cfg, songs, episodes)
    train_s = time.perf_counter() - t0
    evals = {}
    for column, selector in cfg.eval.splits.items():
        ev_dir = cell.dir / f"eval_{column}"
        info_path = ev_dir / "eval_info.json"
        info = (
            load_eval_info(info_path) if info_path.is_file() else evaluator(ckpt, selector, ev_dir, cfg.eval)
        )
        evals[column] = {"selector": selector, **_split_summary(info)}
    record = {
        "model": cell.model,
        "train_size": cell.size.name,
        "n_train_songs": len(songs),
        "n_train_episodes": len(episodes),
        "train_songs": songs,
        "checkpoint": str(ckpt),
        "train_s": train_s,
        "budget": cell.budget,
        "eval": evals,
    }
    write_json_atomic(record, cell.dir / CELL_FILE)
    return record


def run_baseline(name: str, cfg: CompareConfig, cell_dir: Path, evaluator: Evaluator) -> dict[str, Any]:
    """An untrained reference ('zero', 'random') on every eval split; a table row with 0 training songs."""
    done = cell_dir / CELL_FILE
    if done.is_file():
        return json.loads(done.read_text())
    evals = {}
    for column, selector in cfg.eval.splits.items():
        ev_dir = cell_dir / f"eval_{column}"
        info_path = ev_dir / "eval_info.json"
        info = (
            load_eval_info(info_path)
            if info_path.is_file()
            else evaluator(Path(name), selector, ev_dir, cfg.eval)
        )
        evals[column] = {"selector": selector, **_split_summary(info)}
    record = {"model": name, "train_size": "none", "n_train_songs": 0, "n_train_episodes": 0, "train_songs": [],
              "checkpoint": name, "train_s": 0.0, "eval": evals}  # fmt: skip
    write_json_atomic(record, done)
    return record


def run_compare(
    cfg: CompareConfig,
    trainer: Trainer = lerobot_trainer,
    evaluator: Evaluator = pianoverse_evaluator,
    by_song: dict[str, list[int]] | None = None,
    frames: dict[int, int] | None = None,
) -> CompareResult:
    """Every (model, size) cell in recipe order, skipping finished ones; then the table and the plot.

    ``by_song`` / ``frames`` (song -> episodes, episode -> frames) default to the dataset's metadata.
    """
    from rich.console import Console

    console = Console(stderr=True)
    if cfg.torch_threads:
        import torch

        torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    if by_song is None or frames is None:
        index = dataset_index(cfg.dataset)
        by_song, frames = by_song or index[0], frames or index[1]
    sizes = {s.name: size_songs(s, by_song) for s in cfg.train_sizes}  # all checked before any training
    records = []
    cells = [Cell(m, s, out / "cells" / f"{m}__{s.name}") for m in cfg.models for s in cfg.train_sizes]
    for i, cell in enumerate(cells, 1):
        done = cell.dir / CELL_FILE
        if done.is_file():
            console.print(f"[{i}/{len(cells)}] {cell.key}: done, skipped")
            records.append(json.loads(done.read_text()))
            continue
        console.print(
            f"[{i}/{len(cells)}] {cell.key}: train on {len(sizes[cell.size.name])} song(s), then eval"
        )
        songs = sizes[cell.size.name]
        episodes = sorted(e for s in songs for e in by_song[s])
        cell_frames = sum(frames[e] for e in episodes)
        cell.budget = cfg.budget_of(cell.size).resolve(cell_frames, cell_batch_size(cfg, cell.model))
        records.append(run_cell(cell, cfg, songs, episodes, trainer, evaluator))
    for name in cfg.baselines:
        records.append(run_baseline(name, cfg, out / "baselines" / name, evaluator))
    return write_table(records, list(cfg.eval.splits), out, title=cfg.description or cfg.path.name)


def config_dict(cfg: CompareConfig) -> dict[str, Any]:
    d = asdict(cfg)
    d["path"] = str(cfg.path)
    d["models"] = {k: str(v) for k, v in cfg.models.items()}
    return d
