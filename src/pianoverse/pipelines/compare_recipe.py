"""A comparison recipe (``pianoverse compare RECIPE.yaml``) read into the cells it will run.

Two shapes, both checked here with errors that name the file and the field:

* the matrix: ``dataset: {repo_id, root}`` and every model x every ``train_sizes`` entry, one seed (each
  model recipe's own); cell folders ``cells/<model>__<size>``;
* the study: ``datasets: {NAME: {repo_id, root, kind}}`` and ``cells:``, a list of groups, each
  ``{models, datasets, sizes, seeds}`` standing for every combination of its lists (defaults: every model, the
  first dataset, every size, the model recipe's seed). A cell is (model, dataset, size, seed); a cell named by
  two groups runs once. Its folder is ``cells/<model>[__<dataset>]__<size>[__seed<N>]`` (the dataset part when
  the recipe has several, the seed part when ``seeds`` is given).

A training-set size names its songs by a selector (``train-12``, any :func:`pianoverse.music.select` string),
an explicit ``songs`` list, the songs of a dataset ``card`` (``dataset_cards/<name>``: its build.yaml's
selection, read when the study runs), or the dataset's ``first`` N songs.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pianoverse.config import from_dict, read_mapping
from pianoverse.errors import InputError

RECIPE_KEYS = {"description", "out", "dataset", "datasets", "cells", "models", "train_sizes",
               "train_overrides", "eval", "torch_threads", "baselines", "budget", "parallel"}  # fmt: skip
SIZE_KEYS = {"name", "split", "songs", "card", "first", "budget"}
GROUP_KEYS = {"models", "datasets", "sizes", "seeds"}
DATASET_KINDS = ("rp1m-plus-plus", "rp1m")  # relabelled (RP1M++) or expert rollouts only (RP1M)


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


@dataclass
class TrainSize:
    """One training-set size: a selector (``train-300``), explicit songs, a card's songs, or the first N songs."""

    name: str
    split: str | None = None
    songs: list[str] | None = None
    first: int | None = None
    budget: Budget | None = None  # this size's own budget (else the recipe's)
    card: Path | None = None  # a dataset card folder whose build.yaml selects the songs


@dataclass
class EvalSettings:
    splits: dict[str, str] = field(default_factory=lambda: {"in": "in", "ood": "ood"})  # column -> selector
    episodes: int = 1
    max_steps: int | None = None
    workers: int = 1
    seed: int = 0
    backend: str = "local"
    env: dict[str, Any] = field(default_factory=dict)
    batch_envs: int = 1  # episodes stepped in lockstep per process, one batched policy call per step


@dataclass
class Cell:
    """One (model, dataset, training-set size, seed) of the study and where its files go."""

    model: str
    size: TrainSize
    dir: Path
    budget: dict[str, Any] | None = None  # Budget.resolve(...) for this cell, set by run_compare
    dataset: str = ""  # a name of CompareConfig.datasets
    seed: int | None = None  # the training seed; None: the model recipe's own
    tag: str = ""  # what tells this cell's folder from its siblings' (dataset, seed)

    @property
    def key(self) -> str:
        return f"{self.model}__{self.size.name}{self.tag}"


@dataclass
class CompareConfig:
    path: Path
    out: str
    datasets: dict[str, dict[str, Any]]  # name -> {repo_id, root?, kind?}; the first is the default
    models: dict[str, Path]  # model name -> training recipe file
    train_sizes: list[TrainSize]
    eval: EvalSettings
    cells: list[Cell] = field(default_factory=list)  # in run order; dir relative to ``out``
    # dotted lerobot-train settings applied to every cell (e.g. steps, policy.dim)
    train_overrides: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    # torch intra-op threads for training and eval in this process; 1 on small shared CPUs, where two threads
    # per process oversubscribe the cores
    torch_threads: int | None = None
    # untrained reference rows evaluated on the same splits (pianoverse.eval.policy.BASELINES: zero, random)
    baselines: list[str] = field(default_factory=list)
    budget: Budget | None = None  # every cell's budget unless its train size sets one
    # cells trained and evaluated at once, each in its own process (pianoverse.runners, one torch thread each);
    # its output goes to cells/<cell>/cell.log
    parallel: int = 1

    @property
    def dataset(self) -> dict[str, Any]:
        """The default (first) dataset: the one every cell of a matrix recipe trains on."""
        return next(iter(self.datasets.values()))

    def budget_of(self, size: TrainSize) -> Budget:
        budget = size.budget or self.budget
        assert budget is not None  # load_compare_recipe checks every size has one
        return budget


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


def _size(entry: Any, path: Path) -> TrainSize:
    src = str(path)
    if isinstance(entry, str):
        return TrainSize(name=entry, split=entry)
    if not isinstance(entry, dict) or "name" not in entry:
        raise CompareError(
            f"{src}: each train_sizes entry is a split name or a mapping with 'name', got {entry!r}"
        )
    where = f"{src}: train_sizes[{entry['name']}]"
    unknown = set(entry) - SIZE_KEYS
    if unknown:
        raise CompareError(f"{where} has unknown keys {sorted(unknown)}")
    given = [k for k in ("split", "songs", "card", "first") if entry.get(k) is not None]
    if len(given) != 1:
        raise CompareError(f"{where} needs exactly one of split / songs / first / card")
    songs = entry.get("songs")
    if isinstance(songs, str):
        songs = [s.strip() for s in songs.split(",") if s.strip()]
    first = entry.get("first")
    if first is not None and (not isinstance(first, int) or first < 1):
        raise CompareError(f"{where}.first must be a positive integer")
    card = (path.parent / str(entry["card"])).resolve() if entry.get("card") is not None else None
    budget = _budget(entry["budget"], where) if "budget" in entry else None
    return TrainSize(str(entry["name"]), entry.get("split"), songs, first, budget, card)


def _datasets(raw: dict[str, Any], path: Path) -> dict[str, dict[str, Any]]:
    if (raw.get("dataset") is None) == (raw.get("datasets") is None):
        raise CompareError(
            f"{path}: give exactly one of 'dataset' (one mapping) or 'datasets' (name -> mapping)"
        )
    if raw.get("dataset") is not None:
        one = raw["dataset"]
        if not isinstance(one, dict) or "repo_id" not in one:
            raise CompareError(f"{path}: dataset must be a mapping with repo_id (and optionally root)")
        return {str(one["repo_id"]).rsplit("/", 1)[-1]: dict(one)}
    many = raw["datasets"]
    if not isinstance(many, dict) or not many:
        raise CompareError(f"{path}: datasets must map a name to {{repo_id, root, kind}}")
    out = {}
    for name, d in many.items():
        if not isinstance(d, dict) or "repo_id" not in d or set(d) - {"repo_id", "root", "kind"}:
            raise CompareError(f"{path}: datasets.{name} must be a mapping of repo_id, root and kind")
        if d.get("kind", DATASET_KINDS[0]) not in DATASET_KINDS:
            raise CompareError(f"{path}: datasets.{name}.kind must be one of {list(DATASET_KINDS)}")
        out[str(name)] = dict(d)
    return out


def _names(group: dict[str, Any], key: str, known: list[Any], where: str, default: list[Any]) -> list[Any]:
    value = group.get(key)
    if value is None:
        return list(default)
    value = value if isinstance(value, list) else [value]
    bad = [v for v in value if v not in known]
    if bad or not value:
        raise CompareError(f"{where}.{key}: {bad or 'empty'}: not among {known}")
    return value


def _seeds(group: dict[str, Any], where: str) -> list[int | None]:
    seeds = group.get("seeds")
    if seeds is None:
        return [None]
    seeds = seeds if isinstance(seeds, list) else [seeds]
    if not seeds or any(not isinstance(s, int) or isinstance(s, bool) or s < 0 for s in seeds):
        raise CompareError(f"{where}.seeds must be a list of non-negative integers, got {group['seeds']!r}")
    return seeds


def plan_cells(raw_cells: Any, path: Path, models: list[str], datasets: list[str],
               sizes: list[TrainSize]) -> list[Cell]:  # fmt: skip
    """The cells of a recipe, in order, without repeats (see the module docstring for folder names)."""
    by_name = {s.name: s for s in sizes}
    if raw_cells is None:
        groups: list[dict[str, Any]] = [{}]
    elif isinstance(raw_cells, list) and raw_cells and all(isinstance(g, dict) for g in raw_cells):
        groups = raw_cells
    else:
        raise CompareError(f"{path}: cells must be a list of {{models, datasets, sizes, seeds}} groups")
    cells: dict[tuple[str, str, str, int | None], Cell] = {}
    for i, group in enumerate(groups):
        where = f"{path}: cells[{i}]"
        if set(group) - GROUP_KEYS:
            raise CompareError(
                f"{where} has unknown keys {sorted(set(group) - GROUP_KEYS)}; allowed: {sorted(GROUP_KEYS)}"
            )
        combos = [(m, d, s, seed) for m in _names(group, "models", models, where, models)
                  for d in _names(group, "datasets", datasets, where, datasets[:1])
                  for s in _names(group, "sizes", list(by_name), where, list(by_name))
                  for seed in _seeds(group, where)]  # fmt: skip
        for m, d, s, seed in combos:
            tag = (f"__{d}" if len(datasets) > 1 else "") + ("" if seed is None else f"__seed{seed}")
            cells.setdefault((m, d, s, seed), Cell(m, by_name[s], Path("cells") / f"{m}__{s}{tag}",
                                                   dataset=d, seed=seed, tag=tag))  # fmt: skip
    return list(cells.values())


def load_compare_recipe(path: str | Path) -> CompareConfig:
    """Read and check a comparison recipe; relative paths are relative to the recipe file."""
    path = Path(path)
    raw = read_mapping(
        path, "comparison recipe", CompareError, missing=FileNotFoundError, allowed=RECIPE_KEYS
    )
    for key in ("out", "models", "train_sizes"):
        if not raw.get(key):
            raise CompareError(f"{path}: '{key}' is required")
    datasets = _datasets(raw, path)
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
    sizes = [_size(e, path) for e in raw["train_sizes"]]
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
    if raw.get("cells") is not None and raw.get("datasets") is None:
        raise CompareError(f"{path}: 'cells' goes with 'datasets' (name -> mapping), not with 'dataset'")
    cells = plan_cells(raw.get("cells"), path, list(models), list(datasets), sizes)
    if "seed" in overrides and any(c.seed is not None for c in cells):
        raise CompareError(f"{path}: train_overrides.seed and cells[].seeds both set the seed; keep one")
    return CompareConfig(
        path=path,
        out=str(raw["out"]),
        datasets=datasets,
        models=models,
        train_sizes=sizes,
        eval=settings,
        cells=cells,
        train_overrides=overrides,
        description=str(raw.get("description", "")),
        torch_threads=_threads(raw.get("torch_threads"), path),
        baselines=_baselines(raw.get("baselines"), path),
        budget=budget,
        parallel=_parallel(raw.get("parallel", 1), path),
    )


def select_cells(cfg: CompareConfig, patterns: list[str]) -> CompareConfig:
    """Keep the cells whose key (their folder name under ``cells/``) matches one of ``patterns``, shell globs.

    Why: a part of a study (one seed of every row, say) runs in the study's own folders with its budget and eval,
    so running the whole recipe afterwards skips that part and trains only the rest. Recipe order is kept; a
    pattern that matches no cell is an error naming the recipe and its cells.
    """
    keys = [c.key for c in cfg.cells]
    unmatched = [p for p in patterns if not any(fnmatch.fnmatchcase(k, p) for k in keys)]
    if unmatched:
        raise CompareError(f"{cfg.path}: --cells {unmatched} match(es) no cell; its cells: {keys}")
    cfg.cells = [c for c in cfg.cells if any(fnmatch.fnmatchcase(c.key, p) for p in patterns)]
    return cfg


def _parallel(value: Any, path: Path) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise CompareError(f"{path}: parallel must be a positive integer (cells at once), got {value!r}")
    return value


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
