"""``pianoverse compare RECIPE.yaml``: the OmniPianist scaling study as one resumable recipe.

For every cell (a model's training recipe: DDIM U-Net, FM U-Net, FMT; a dataset; a training-set size, i.e. a
set of songs; a training seed), train on the episodes of those songs in that dataset, then evaluate
in-distribution and out-of-distribution. The result is one table (markdown + CSV + JSON) with a row per (model,
dataset, size), the mean and spread over seeds, and a plot of F1 against the number of training songs, the
shape of OmniPianist Fig. 8/9 (docs/references.md §3: sizes 12..900, in = ETUDE-12, OOD = 100 new songs). The
recipe's two shapes (a models x sizes matrix on one dataset, or a study of cell groups over several datasets and
seeds) are read by :mod:`pianoverse.pipelines.compare_recipe`.

Layout under ``out``::

    cells/<cell>/train_recipe.yaml   the derived training recipe (a normal ``pianoverse train`` recipe)
    cells/<cell>/train/              the training run's output (its LAST_CHECKPOINT is the policy)
    cells/<cell>/eval_<name>/        eval_info.json + report for each eval split
    cells/<cell>/cell.json           written last: its presence means the cell is done (skipped on rerun)
    compare.md / compare.csv / compare.json / f1_vs_songs.png   (pianoverse.pipelines.compare_table)

``<cell>`` is ``<model>__<size>``, plus ``__<dataset>`` when the recipe has several datasets and ``__seed<N>``
when the cell's seed is given.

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
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import yaml

from pianoverse.atomic import atomic_write_text
from pianoverse.config import read_mapping
from pianoverse.errors import WorkFailed
from pianoverse.eval.aggregate import load_eval_info, write_json_atomic
from pianoverse.pipelines.compare_recipe import (
    Budget,
    Cell,
    CompareConfig,
    CompareError,
    EvalSettings,
    TrainSize,
    load_compare_recipe,
    select_cells,
)
from pianoverse.pipelines.compare_table import CompareResult, write_table
from pianoverse.policies.checkpoint import LAST_CHECKPOINT
from pianoverse.train.progress import OnProgress

__all__ = ["Budget", "Cell", "CompareConfig", "CompareError", "EvalSettings", "TrainSize", "load_compare_recipe",
           "run_compare", "select_cells", "size_songs", "write_cell_recipe"]  # fmt: skip
CELL_FILE = "cell.json"
CELL_LOG = "cell.log"


class CompareFailed(WorkFailed):
    """Some cells of a comparison failed; the others are in the table, and a rerun resumes the failed ones."""


Trainer = Callable[[Cell, CompareConfig, list[str], list[int]], Path]  # -> checkpoint dir
# (checkpoint, song selector, out dir, settings) -> eval info; must write out/eval_info.json
Evaluator = Callable[[Path, str, Path, EvalSettings], dict[str, Any]]
Index = tuple[dict[str, list[int]], dict[int, int]]  # (song -> episodes, episode -> frames)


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


def card_songs(card: Path) -> list[str]:
    """The songs a dataset card's build.yaml selects (:func:`pianoverse.data.build.resolve_songs`)."""
    from pianoverse.data.build import resolve_songs
    from pianoverse.data.spec import SpecError, load_card

    try:
        return resolve_songs(load_card(card).spec, str(card / "build.yaml"))
    except SpecError as e:
        raise CompareError(f"train size from card {card}: {e}") from None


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
    elif size.card is not None:
        songs = card_songs(size.card)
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


def cell_dataset(cfg: CompareConfig, cell: Cell) -> dict[str, Any]:
    """The dataset entry a cell trains on (the recipe's first when the cell names none)."""
    return cfg.datasets[cell.dataset] if cell.dataset else cfg.dataset


def model_info(cfg: CompareConfig, model: str) -> dict[str, Any]:
    """The policy type (from the model recipe's preset or train.policy.type) and the seed a cell of it trains
    with when the study gives none (the recipe's, else lerobot-train's default)."""
    from pianoverse.train.recipe import load_recipe

    recipe = load_recipe(cfg.models[model])
    ptype = (recipe.train.get("policy") or {}).get("type") or recipe.preset.get("type")
    seed = recipe.train.get("seed")
    if seed is None:
        from lerobot.configs.train import TrainPipelineConfig

        seed = TrainPipelineConfig.__dataclass_fields__["seed"].default
    return {"policy_type": ptype, "seed": seed}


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
    dataset = {k: v for k, v in cell_dataset(cfg, cell).items() if k != "kind"}
    train["dataset"] = {**(train.get("dataset") or {}), **dataset, "episodes": episodes}
    for k, v in cfg.train_overrides.items():
        _deep_set(train, k, v)
    train["steps"] = int(cell.budget["steps"])
    if cell.seed is not None:
        train["seed"] = cell.seed
    train["output_dir"] = str((cell.dir / "train").resolve())
    recipe["description"] = (
        f"compare cell {cell.key} (from {src.name}): {len(episodes)} episodes, {train['steps']} steps "
        f"= {cell.budget['epochs_of_cell_frames']:.1f} epochs of its {cell.budget['cell_frames']} frames"
    )
    return atomic_write_text(cell.dir / "train_recipe.yaml", yaml.safe_dump(recipe, sort_keys=False))


def lerobot_trainer(cell: Cell, cfg: CompareConfig, songs: list[str], episodes: list[int],
                    on_progress: OnProgress | None = None) -> Path:  # fmt: skip
    """Train with :func:`pianoverse.train.recipe.run` (the recipe's loop); resumes an interrupted run.
    ``on_progress`` gets the loop's progress reports (``functools.partial`` it in to time a cell)."""
    from pianoverse.train.recipe import run

    recipe = write_cell_recipe(cell, cfg, episodes)
    out = cell.dir / "train"
    last = out / LAST_CHECKPOINT / "train_config.json"
    done = cell.dir / "train_done.json"
    if not done.is_file():
        if out.exists() and not last.is_file():
            shutil.rmtree(out)  # started but never checkpointed: nothing to resume
        run(recipe, resume=last.is_file(), on_progress=on_progress)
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
        batch_envs=settings.batch_envs,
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
    info = model_info(cfg, cell.model)
    record = {
        "model": cell.model,
        "policy_type": info["policy_type"],
        "dataset": cell.dataset or next(iter(cfg.datasets)),  # a Cell made by hand names none
        "dataset_kind": cell_dataset(cfg, cell).get("kind", "rp1m-plus-plus"),
        "seed": info["seed"] if cell.seed is None else cell.seed,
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
    record = {"model": name, "policy_type": name, "dataset": "", "seed": None, "train_size": "none",
              "n_train_songs": 0, "n_train_episodes": 0, "train_songs": [], "checkpoint": name, "train_s": 0.0,
              "eval": evals}  # fmt: skip
    write_json_atomic(record, done)
    return record


def run_compare(
    cfg: CompareConfig,
    trainer: Trainer = lerobot_trainer,
    evaluator: Evaluator = pianoverse_evaluator,
    by_song: dict[str, list[int]] | None = None,
    frames: dict[int, int] | None = None,
) -> CompareResult:
    """Every cell in recipe order, skipping finished ones; then the table and the plot.

    ``by_song`` / ``frames`` (song -> episodes, episode -> frames) stand for every dataset's metadata when
    given (tests); by default each dataset's is read.
    """
    from rich.console import Console

    console = Console(stderr=True)
    if cfg.torch_threads:
        import torch

        torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    indexes: dict[str, Index] = {}
    for name in dict.fromkeys(c.dataset for c in cfg.cells):
        given = by_song is not None and frames is not None
        indexes[name] = (by_song, frames) if given else dataset_index(cfg.datasets[name])  # type: ignore[assignment]
    songs_of: dict[tuple[str, str], list[str]] = {}
    for c in cfg.cells:  # every size checked against its datasets before any training
        if (c.dataset, c.size.name) not in songs_of:
            try:
                songs_of[c.dataset, c.size.name] = size_songs(c.size, indexes[c.dataset][0])
            except CompareError as e:
                raise CompareError(f"dataset {c.dataset}: {e}") from None
    records: dict[str, dict[str, Any]] = {}
    pending: list[tuple[Cell, list[str], list[int]]] = []
    for i, cell in enumerate(cfg.cells, 1):
        cell = replace(cell, dir=out / cell.dir)
        done = cell.dir / CELL_FILE
        if done.is_file():
            console.print(f"[{i}/{len(cfg.cells)}] {cell.key}: done, skipped")
            records[cell.key] = json.loads(done.read_text())
            continue
        songs = songs_of[cell.dataset, cell.size.name]
        ep_by_song, ep_frames = indexes[cell.dataset]
        episodes = sorted(e for s in songs for e in ep_by_song[s])
        cell_frames = sum(ep_frames[e] for e in episodes)
        cell.budget = cfg.budget_of(cell.size).resolve(cell_frames, cell_batch_size(cfg, cell.model))
        pending.append((cell, songs, episodes))
    failed = run_pending(pending, cfg, trainer, evaluator, console, records)
    for name in cfg.baselines:
        records[f"baseline {name}"] = run_baseline(name, cfg, out / "baselines" / name, evaluator)
    order = [c.key for c in cfg.cells] + [f"baseline {b}" for b in cfg.baselines]
    result = write_table([records[k] for k in order if k in records], list(cfg.eval.splits), out,
                         title=cfg.description or cfg.path.name, caption_info=table_caption(cfg))  # fmt: skip
    if failed:
        raise CompareFailed(
            f"{len(failed)} cell(s) failed ({'; '.join(failed)}); the table has the others. Rerun the same command: "
            "finished cells are skipped, the failed ones resume from their last checkpoint"
        )
    return result


def run_pending(pending: list[tuple[Cell, list[str], list[int]]], cfg: CompareConfig, trainer: Trainer,
                evaluator: Evaluator, console: Any, records: dict[str, dict[str, Any]]) -> list[str]:  # fmt: skip
    """Run the unfinished cells, one after the other or ``cfg.parallel`` at a time (longest budget first, so the
    slots finish together); fills ``records``; returns '<cell>: <error>' for each cell that failed."""
    if cfg.parallel <= 1 or len(pending) <= 1:
        for i, (cell, songs, episodes) in enumerate(pending, 1):
            console.print(f"[{i}/{len(pending)} to run] {cell.key}: train on {len(songs)} song(s) of "
                          f"{cell.dataset or 'the dataset'}, {cell.budget['steps']} steps, then eval")  # fmt: skip
            records[cell.key] = run_cell(cell, cfg, songs, episodes, trainer, evaluator)
        return []
    from pianoverse.runners import run_tasks

    jobs = sorted(pending, key=lambda p: -int(p[0].budget["steps"]))  # type: ignore[index]
    console.print(
        f"{len(jobs)} cell(s) to run, {cfg.parallel} at a time; each one's log: cells/<cell>/{CELL_LOG}"
    )

    def on_result(res: Any) -> None:
        cell = res.item[0]
        console.print(f"{cell.key}: {'done' if res.ok else 'FAILED: ' + str(res.error).splitlines()[-1]}")

    items = [(cell, cfg, songs, episodes, trainer, evaluator) for cell, songs, episodes in jobs]
    failed = []
    for res in run_tasks(cell_task, items, workers=cfg.parallel, on_result=on_result):
        if res.ok:
            records[res.item[0].key] = res.value
        else:
            failed.append(f"{res.item[0].key}: {str(res.error).strip().splitlines()[-1]}")
    return failed


def cell_task(item: tuple[Cell, CompareConfig, list[str], list[int], Trainer, Evaluator]) -> dict[str, Any]:
    """One cell in a worker process of :func:`run_pending`, its output to ``cells/<cell>/cell.log``."""
    import contextlib
    import logging
    import sys

    cell, cfg, songs, episodes, trainer, evaluator = item
    cell.dir.mkdir(parents=True, exist_ok=True)
    with (
        (cell.dir / CELL_LOG).open("a") as log,
        contextlib.redirect_stdout(log),
        contextlib.redirect_stderr(log),
    ):
        for handler in logging.getLogger().handlers:  # a worker's console handlers from its previous cell
            if type(handler) is logging.StreamHandler:
                with handler.lock:  # not setStream(): it flushes the previous cell's log, closed by now
                    handler.stream = sys.stderr
        if cfg.torch_threads:
            import torch

            torch.set_num_threads(cfg.torch_threads)
        return run_cell(cell, cfg, songs, episodes, trainer, evaluator)


def table_caption(cfg: CompareConfig) -> dict[str, Any]:
    """What the table's caption says about how the figures were made (eval splits, the step cap)."""
    return {"splits": dict(cfg.eval.splits), "max_steps": cfg.eval.max_steps, "episodes": cfg.eval.episodes}


def config_dict(cfg: CompareConfig) -> dict[str, Any]:
    d = asdict(cfg)
    d["path"] = str(cfg.path)
    d["models"] = {k: str(v) for k, v in cfg.models.items()}
    d["cells"] = [c.key for c in cfg.cells]
    return d
