"""``pianoverse demo``: the whole pipeline at CPU scale, stage by stage, reusing what is already built.

catalogue -> specialists + RP1M rollouts + DAgger relabelling (RP1M++ tiny card) -> FMT (CPU preset)
-> DAgger rounds with the FMT as the student (IK labels, :mod:`pianoverse.train.dagger`) -> eval in- and
out-of-distribution -> report. Each stage calls the same library function as its own command (``songs``,
``dataset build``, ``train``, the DAgger rounds, ``eval``), and each stage's output is the next one's input, so
a rerun skips finished stages and resumes a half-finished one.

Training runs as ``pianoverse train`` in a child process (its LeRobot config dump and log go to
``<out>/fmt.train.log``); the progress bar follows the run's own progress channel
(:mod:`pianoverse.train.progress`), not its log.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console

from pianoverse.atomic import atomic_write_json, atomic_write_text
from pianoverse.config import from_dict, read_mapping
from pianoverse.errors import InputError, WorkFailed
from pianoverse.policies.checkpoint import LAST_CHECKPOINT, LAST_TRAINING_STEP
from pianoverse.train.progress import Progress, never_checkpointed, read_progress

POLL_S = 2.0  # how often the demo reads the training run's progress


class DemoError(InputError):
    """A demo recipe or demo folder that cannot be used; the message names the file and the field."""


class DemoFailed(WorkFailed):
    """A stage of the demo failed (training exited with an error); the message says where to look."""


@dataclass
class DemoTrainFields:
    recipe: str
    steps: int = 1500
    batch_size: int = 64
    seed: int | None = None  # the FMT's training (and DAgger) seed; None: the training recipe's own


@dataclass
class DemoDaggerFields:
    """DAgger rounds on the trained FMT (0 = evaluate the FMT as trained)."""

    rounds: int = 0
    steps: int = 500
    episodes: int = 2
    max_steps: int = 200


@dataclass
class DemoEvalFields:
    ood_split: str = "ood"
    ood_count: int = 2
    episodes: int = 1
    max_steps: int | None = None


@dataclass
class DemoFields:
    """``recipes/demo.yaml`` as typed by :func:`pianoverse.config.from_dict`."""

    dataset_card: str
    train: DemoTrainFields
    out: str = "runs/demo"
    workers: int = 2
    dagger: DemoDaggerFields = field(default_factory=DemoDaggerFields)
    eval: DemoEvalFields = field(default_factory=DemoEvalFields)


@dataclass(frozen=True)
class DemoConfig:
    out: Path
    workers: int
    dataset_card: Path
    train_recipe: Path
    train_steps: int
    train_batch_size: int
    dagger: DemoDaggerFields
    ood_split: str
    ood_count: int
    episodes: int
    max_steps: int | None
    seed: int | None = None

    def run_dir(self, name: str) -> Path:
        """``<out>/<name>`` of a seed-dependent stage (training, DAgger, the FMT's eval, the summary);
        ``<out>/<name>_seed<N>`` when a seed is set, so runs of several seeds share the dataset and the reference
        rows but not the FMT."""
        return self.out / (name if self.seed is None else f"{name}_seed{self.seed}")

    @classmethod
    def load(cls, path: Path, out: Path | None = None, seed: int | None = None) -> DemoConfig:
        """Read a demo recipe; a relative path in it is looked up in the recipe's folder and above (the repo root
        for ``recipes/demo.yaml``, the package data for the installed one), so the demo runs from any directory.
        ``seed`` (``pianoverse demo --seed N``) overrides the recipe's ``train.seed``."""
        path = Path(path)
        if not path.is_file():
            raise DemoError(f"{path}: demo recipe not found")
        f = from_dict(DemoFields, read_mapping(path, "demo recipe", DemoError), str(path), error=DemoError)
        if f.dagger.rounds < 0 or f.dagger.steps < 1 or f.dagger.episodes < 0 or f.dagger.max_steps < 1:
            raise DemoError(
                f"{path}: dagger: need rounds >= 0, steps >= 1, episodes >= 0 and max_steps >= 1, got {f.dagger}"
            )
        seed = f.train.seed if seed is None else seed
        if seed is not None and seed < 0:
            raise DemoError(f"{path}: train.seed must be a non-negative integer, got {seed}")
        return cls(
            out=Path(out or f.out),
            workers=f.workers,
            dataset_card=_near(path, f.dataset_card, "dataset_card"),
            train_recipe=_near(path, f.train.recipe, "train.recipe"),
            train_steps=f.train.steps,
            train_batch_size=f.train.batch_size,
            dagger=f.dagger,
            ood_split=f.eval.ood_split,
            ood_count=f.eval.ood_count,
            episodes=f.eval.episodes,
            max_steps=f.eval.max_steps or None,
            seed=seed,
        )


def _near(recipe: Path, value: str, field_name: str) -> Path:
    """``value`` if absolute, else the first of ``<recipe dir or a parent>/value`` that exists."""
    if Path(value).is_absolute():
        return Path(value)
    for d in [recipe.resolve().parent, *recipe.resolve().parents]:
        if (d / value).exists():
            return d / value
    raise DemoError(f"{recipe}: {field_name}: {value!r} not found (looked in {recipe.parent} and above)")


def _stage(console: Console, n: int, total: int, title: str) -> float:
    console.rule(f"[bold]stage {n}/{total} · {title}")
    return time.monotonic()


def _done(console: Console, t0: float, what: str) -> None:
    console.print(f"[green]✓[/green] {what} [dim]({time.monotonic() - t0:.0f} s)[/dim]")


def stage_catalogue(console: Console) -> dict[str, Any]:
    from pianoverse.music import catalog

    cat = catalog()
    counts = cat.counts()
    summary = {
        "segments": len(cat.segments),
        "by_source": dict(counts["source"]),
        "by_split": dict(counts["split"]),
        "subsets": cat.subsets(),
    }
    console.print(
        f"{summary['segments']} segments ({sum(s.hands_used == 2 for s in cat.segments)} two-hand) · sources {summary['by_source']} · splits {summary['by_split']}"
    )
    return summary


def stage_dataset(console: Console, cfg: DemoConfig) -> Path:
    from pianoverse.data.build import BuildError, build
    from pianoverse.data.spec import load_card

    card = load_card(cfg.dataset_card)
    root = cfg.out / card.spec.name
    try:  # build() reuses a finished build of this very spec (its fingerprint) and refuses another one
        result = build(cfg.dataset_card, root, workers=cfg.workers)
    except BuildError as e:
        raise DemoFailed(f"dataset stage: {e}") from None
    if result.already_built:
        console.print(f"reusing dataset {root}")
        return root
    report = result.report
    console.print(
        f"built {root}: {report['episodes']['total']} episodes ({report['episodes']['expert']} expert, "
        f"{report['episodes']['relabel']} relabelled), {report['frames']} frames, "
        f"expert F1 median {report['expert_f1']['per_song']['median']:.3f}"
    )
    return root


def _trained_step(out: Path) -> int:
    step_file = out / LAST_TRAINING_STEP
    return int(json.loads(step_file.read_text())["step"]) if step_file.is_file() else -1


def stage_train(console: Console, cfg: DemoConfig, dataset: Path) -> Path:
    from pianoverse.data.spec import load_card

    out = cfg.run_dir("fmt")
    ckpt = out / LAST_CHECKPOINT
    if _trained_step(out) >= cfg.train_steps:
        console.print(f"reusing policy {ckpt}")
        return ckpt
    repo_id = load_card(cfg.dataset_card).spec.repo_id
    overrides = [
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={dataset}",
        f"--output_dir={out}",
        f"--steps={cfg.train_steps}",
        f"--batch_size={cfg.train_batch_size}",
        f"--save_freq={max(cfg.train_steps // 2, 1)}",
        *([f"--seed={cfg.seed}"] if cfg.seed is not None else []),
    ]
    resume = (ckpt / "train_config.json").is_file()
    if out.exists() and not resume and not never_checkpointed(out):
        raise DemoError(f"{out} exists but holds no checkpoint to resume; remove it and rerun")
    log = cfg.out / f"{cfg.run_dir('fmt').name}.train.log"
    console.print(f"lerobot-train's config and log: {log}")
    train_followed(
        cfg.train_recipe, overrides if not resume else [], resume, out, log, cfg.train_steps, console
    )
    return ckpt


def train_followed(
    recipe: Path, overrides: list[str], resume: bool, out: Path, log: Path, steps: int, console: Console
) -> Progress | None:
    """``pianoverse train`` in a child process whose output (LeRobot's config dump and log) goes to ``log``;
    the console's bar follows the run's progress in ``out``. A failed run raises DemoFailed naming the log."""
    from rich.progress import Progress as Bar

    cmd = [sys.executable, "-c", "from pianoverse.cli import app; app()", "train", str(recipe), *overrides]
    if resume:
        cmd.append("--resume")
    with log.open("ab") as fh, Bar(console=console, transient=True) as bar:
        task = bar.add_task("FMT training (steps)", total=steps)
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=quiet_env())
        last = follow_training(proc, out, lambda p: bar.update(task, completed=p.step))
    if proc.returncode != 0:
        tail = "".join(log.read_text(errors="replace").splitlines(keepends=True)[-15:])
        raise DemoFailed(f"training failed (exit {proc.returncode}); last lines of {log}:\n{tail}")
    return last


def follow_training(
    proc: subprocess.Popen, out: Path, on_progress: Callable[[Progress], None], poll_s: float = POLL_S
) -> Progress | None:
    """Read the progress of the run writing to ``out`` every ``poll_s`` while ``proc`` runs, and once after it
    ends; ``on_progress`` gets every new report. Returns the last one (None if the run reported nothing).

    Our loop reports every ``log_freq`` steps; a ``data_source: lerobot`` run (``lerobot-train`` as is)
    reports only its checkpoints' steps (:func:`pianoverse.train.progress.read_progress`)."""
    last = None
    while True:
        running = proc.poll() is None
        if running:
            time.sleep(poll_s)
        progress = read_progress(out)
        if progress is not None and progress != last:
            on_progress(progress)
            last = progress
        if not running:
            return last


# Third-party warnings every process of the demo would print, all known and harmless here.
KNOWN_WARNINGS = ("ignore:'audioop' is deprecated:DeprecationWarning",)


def quiet_env() -> dict[str, str]:
    """The environment for child processes: the known third-party warnings filtered (PYTHONWARNINGS)."""
    have = os.environ.get("PYTHONWARNINGS", "")
    return {**os.environ, "PYTHONWARNINGS": ",".join(x for x in (have, *KNOWN_WARNINGS) if x)}


def filter_known_warnings() -> None:
    """Filter :data:`KNOWN_WARNINGS` in this process and in every process it starts."""
    os.environ.update({"PYTHONWARNINGS": quiet_env()["PYTHONWARNINGS"]})
    warnings.filterwarnings("ignore", message="'audioop' is deprecated", category=DeprecationWarning)


def stage_dagger(console: Console, cfg: DemoConfig, dataset: Path, policy: Path) -> Path:
    """DAgger rounds with the trained FMT as the student, the IK as the labeller; the last round's checkpoint."""
    from pianoverse.data.build import resolve_songs
    from pianoverse.data.spec import load_card
    from pianoverse.train.dagger import run_rounds

    d = cfg.dagger
    out = cfg.run_dir("fmt_dagger")
    songs = resolve_songs(load_card(cfg.dataset_card).spec)
    t0 = time.monotonic()

    def progress(r: int, stats: dict[str, Any], checkpoint: Path) -> None:
        console.print(
            f"round {r + 1}/{d.rounds}: {stats['relabelled_frames']} relabelled frames, loss {stats['loss']:.4f} "
            f"({time.monotonic() - t0:.0f} s)"
        )

    return run_rounds(
        policy, dataset, songs, out, d.rounds, steps=d.steps, episodes=d.episodes, max_steps=d.max_steps,
        on_round=progress, workers=cfg.workers, seed=dagger_seed(cfg),
    )  # fmt: skip


def dagger_seed(cfg: DemoConfig) -> int:
    """The DAgger rounds' seed: the demo's seed, else the one the training runs on (the training recipe's
    ``train.seed``, or lerobot-train's default when the recipe has none), else 0 (``seed: null``, unseeded); so
    ``pianoverse demo`` and ``pianoverse demo --seed N`` with N the training's seed run the same rounds."""
    if cfg.seed is not None:
        return cfg.seed
    from lerobot.configs.train import TrainPipelineConfig

    from pianoverse.train.recipe import RecipeError, load_recipe

    try:
        train = load_recipe(cfg.train_recipe).train
    except RecipeError as e:
        raise DemoError(str(e)) from None
    seed = train.get("seed", TrainPipelineConfig.__dataclass_fields__["seed"].default)
    return int(seed) if seed is not None else 0


def demo_songs(cfg: DemoConfig) -> list[tuple[str, str]]:
    """(group, task) pairs: every song of the dataset card (in-distribution) and the first OOD segments."""
    from pianoverse.data.build import resolve_songs
    from pianoverse.data.spec import load_card
    from pianoverse.music import catalog

    spec = load_card(cfg.dataset_card).spec
    songs = [("in", s) for s in resolve_songs(spec)]
    ood = sorted(catalog().select(cfg.ood_split), key=lambda s: (s.duration_s, s.id))[: cfg.ood_count]
    return songs + [("ood", s.id) for s in ood]


def stage_eval(console: Console, cfg: DemoConfig, policy: Path) -> dict[str, Any]:
    from pianoverse.eval.evaluate import EVAL_INFO, evaluate

    out = cfg.run_dir("eval")
    if (
        (out / EVAL_INFO).is_file()
        and (out / "policy.txt").is_file()
        and (out / "policy.txt").read_text() == str(policy.resolve())
    ):
        console.print(f"reusing eval {out / EVAL_INFO}")
        return json.loads((out / EVAL_INFO).read_text())
    info = evaluate(
        str(policy),
        demo_songs(cfg),
        out,
        episodes=cfg.episodes,
        workers=cfg.workers,
        max_steps=cfg.max_steps,
        songs_label="demo: in-distribution + ood",
    )
    atomic_write_text(out / "policy.txt", str(policy.resolve()))
    return info


REFERENCES = {"zero": "zero policy", "ik": "IK specialist", "plan": "plan expert"}  # the rows beside the FMT


def stage_reference(console: Console, cfg: DemoConfig, policy: str, dataset: Path) -> dict[str, Any]:
    """The zero policy, the IK specialist and the plan expert on the demo's songs: the rows the FMT is read
    against. The IK row plays ``dataset``'s IK options when its experts were IKs (its build record, as the DAgger
    labeller reads it); the plan row plans each song with the default PlanConfig, the tiny card's expert."""
    from pianoverse.control.ik import IKConfig
    from pianoverse.eval.evaluate import EVAL_INFO, evaluate
    from pianoverse.train.dagger import labeller_options

    out = cfg.out / f"eval_{policy}"
    ik: dict[str, Any] = {}
    if policy == "ik":  # every option spelled out, so a cached row is of this very IK
        ik = IKConfig.from_dict(labeller_options(dataset)).to_dict()
    if (out / EVAL_INFO).is_file():
        info = json.loads((out / EVAL_INFO).read_text())
        if info.get("pianoverse", {}).get("ik_options", {}) == ik:  # else made with another IK: redo it
            return info
    return evaluate(
        policy,
        demo_songs(cfg),
        out,
        episodes=cfg.episodes,
        workers=cfg.workers,
        max_steps=cfg.max_steps,
        songs_label=f"demo reference: {policy}",
        report=False,
        ik_options=ik,
    )


def _group_f1(info: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per split: mean / median key-press F1 over songs, and note-onset F1 (from eval_info's ``piano`` block)."""
    out = {}
    for group, summary in info.get("per_group", {}).items():
        piano = summary["piano"]
        out[group] = {
            "f1_mean": round(piano["f1"]["mean"], 4),
            "f1_median": round(piano["f1"]["median"], 4),
            "onset_f1_mean": round(piano["onset_f1"]["mean"], 4),
            "n_songs": summary.get("n_songs"),
        }
    return out


def run_demo(
    recipe: Path | None = None,
    out: Path | None = None,
    console: Console | None = None,
    seed: int | None = None,
) -> dict[str, Any]:
    """Run (or resume) the demo (default: the packaged ``recipes/demo.yaml``); returns a summary and writes it to
    ``<out>/demo_summary.json`` (``demo_summary_seed<N>.json`` with a ``seed``, see :meth:`DemoConfig.run_dir`)."""
    from pianoverse.resources import demo_recipe

    console = console or Console()
    filter_known_warnings()
    cfg = DemoConfig.load(recipe or demo_recipe(), out, seed=seed)
    cfg.out.mkdir(parents=True, exist_ok=True)
    t_all = time.monotonic()
    results = _run_stages(console, cfg)
    summary = _summary(cfg, results, wall_s=time.monotonic() - t_all)
    atomic_write_json(cfg.out / f"{cfg.run_dir('demo_summary').name}.json", summary)
    _print_summary(console, summary)
    return summary


def _run_stages(console: Console, cfg: DemoConfig) -> dict[str, Any]:
    """Every stage in order, each printed as ``stage n/N``; what the summary is made of."""
    stages = 5 if cfg.dagger.rounds > 0 else 4

    t0 = _stage(console, 1, stages, "song catalogue")
    cat = stage_catalogue(console)
    _done(console, t0, "catalogue")

    t0 = _stage(console, 2, stages, f"specialists → RP1M → DAgger → RP1M++ ({cfg.dataset_card})")
    dataset = stage_dataset(console, cfg)
    _done(console, t0, f"dataset at {dataset}")

    t0 = _stage(console, 3, stages, f"FMT training ({cfg.train_recipe}, {cfg.train_steps} steps)")
    policy = stage_train(console, cfg, dataset)
    _done(console, t0, f"policy at {policy}")

    trained = policy
    if cfg.dagger.rounds > 0:
        t0 = _stage(
            console, 4, stages, f"DAgger: the FMT plays, the expert labels ({cfg.dagger.rounds} rounds)"
        )
        policy = stage_dagger(console, cfg, dataset, trained)
        _done(console, t0, f"policy at {policy}")

    t0 = _stage(console, stages, stages, "eval in- and out-of-distribution")
    info = stage_eval(console, cfg, policy)
    reference = {name: _group_f1(stage_reference(console, cfg, name, dataset)) for name in REFERENCES}
    _done(console, t0, f"eval at {cfg.run_dir('eval')}")
    return {"catalogue": cat, "dataset": dataset, "policy": policy, "trained": trained, "info": info,
            "reference": reference}  # fmt: skip


def _summary(cfg: DemoConfig, results: dict[str, Any], wall_s: float) -> dict[str, Any]:
    """The demo's headline numbers and where its outputs are (``demo_summary.json``)."""
    dataset = results["dataset"]
    report = (
        json.loads((dataset / "build_report.json").read_text())
        if (dataset / "build_report.json").is_file()
        else {}
    )
    return {
        "catalogue": results["catalogue"],
        "dataset": str(dataset),
        "dataset_report": str(dataset / "build_report.md"),
        "policy": str(results["policy"]),
        "trained_policy": str(results["trained"]),
        "dagger_rounds": cfg.dagger.rounds,
        "eval": str(cfg.run_dir("eval") / "eval_info.json"),
        "report": str(cfg.run_dir("eval") / "report.md"),
        "seed": cfg.seed,
        "f1": _group_f1(results["info"]),
        "reference_f1": results["reference"],
        "dataset_episodes": report.get("episodes", {}).get("total"),
        "specialist_f1_median": round(
            report.get("expert_f1", {}).get("per_song", {}).get("median", float("nan")), 4
        ),
        "dataset_frames": report.get("frames"),
        "wall_s": round(wall_s, 1),
    }


def _print_summary(console: Console, summary: dict[str, Any]) -> None:
    console.rule("[bold]demo done")
    for key in ("dataset", "dataset_report", "policy", "eval", "report"):
        console.print(f"{key:>15}: {summary[key]}")
    for group, f1 in summary["f1"].items():
        console.print(
            f"{'FMT F1 ' + group:>15}: mean {f1['f1_mean']:.3f} · median {f1['f1_median']:.3f} · "
            f"onset F1 {f1['onset_f1_mean']:.3f} over {f1['n_songs']} songs"
        )
    reference = summary["reference_f1"]
    for group, f1 in summary["f1"].items():
        row = " · ".join(
            f"{label} {reference[n].get(group, {}).get('f1_mean', float('nan')):.3f}"
            for n, label in REFERENCES.items()
        )
        console.print(f"{'F1 ' + group:>15}: {row} · FMT {f1['f1_mean']:.3f}")
    console.print(
        f"{'dataset':>15}: {summary['dataset_episodes']} episodes, {summary['dataset_frames']} frames; "
        f"specialist F1 median {summary['specialist_f1_median']}"
    )
    console.print(f"{'wall time':>15}: {summary['wall_s']} s")
