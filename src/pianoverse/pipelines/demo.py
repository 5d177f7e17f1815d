"""``pianoverse demo``: the whole pipeline at CPU scale, stage by stage, reusing what is already built.

catalogue -> specialists + RP1M rollouts + DAgger relabelling (RP1M++ tiny card) -> FMT (CPU preset)
-> DAgger rounds with the FMT as the student (IK labels, :mod:`pianoverse.train.dagger`) -> eval in- and
out-of-distribution -> report. Each stage calls the same library function as its own command (``songs``,
``dataset build``, ``train``, ``benchmarks/fmt_dagger.py``, ``eval``), and each stage's output is the next one's
input, so a rerun skips finished stages and resumes a half-finished one.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console

from pianoverse.config import from_dict, read_mapping


class DemoError(ValueError):
    """A demo recipe that cannot run; the message names the file and the field."""


@dataclass
class DemoTrainFields:
    recipe: str
    steps: int = 1500
    batch_size: int = 64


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

    @classmethod
    def load(cls, path: Path, out: Path | None = None) -> DemoConfig:
        """Read a demo recipe; a relative path in it is looked up in the recipe's folder and above (the repo root
        for ``recipes/demo.yaml``, the package data for the installed one), so the demo runs from any directory."""
        path = Path(path)
        if not path.is_file():
            raise DemoError(f"{path}: demo recipe not found")
        f = from_dict(DemoFields, read_mapping(path, "demo recipe", DemoError), str(path), error=DemoError)
        if f.dagger.rounds < 0 or f.dagger.steps < 1 or f.dagger.episodes < 0 or f.dagger.max_steps < 1:
            raise DemoError(
                f"{path}: dagger: need rounds >= 0, steps >= 1, episodes >= 0 and max_steps >= 1, got {f.dagger}"
            )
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
        f"{summary['segments']} two-hand segments · sources {summary['by_source']} · splits {summary['by_split']}"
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
        raise DemoError(f"dataset stage: {e}") from None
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


def _trained_step(ckpt: Path) -> int:
    step_file = ckpt.parent / "training_state" / "training_step.json"
    return int(json.loads(step_file.read_text())["step"]) if step_file.is_file() else -1


def stage_train(console: Console, cfg: DemoConfig, dataset: Path) -> Path:
    from pianoverse.data.spec import load_card

    out = cfg.out / "fmt"
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    if _trained_step(ckpt) >= cfg.train_steps:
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
    ]
    resume = (ckpt / "train_config.json").is_file()
    if out.exists() and not resume:
        raise DemoError(f"{out} exists but holds no checkpoint to resume; remove it and rerun")
    log = cfg.out / "fmt.train.log"
    console.print(f"lerobot-train's config and log: {log}")
    train_logged(cfg.train_recipe, overrides if not resume else [], resume, log, cfg.train_steps, console)
    return ckpt


STEP = re.compile(r"\bstep:(\d+(?:\.\d+)?)([KMB]?)\b")
_SCALE = {"": 1, "K": 1_000, "M": 1_000_000, "B": 1_000_000_000}


def logged_step(line: str) -> int | None:
    """The training step of a lerobot-train log line (``step:1K smpl:...``), else None."""
    m = STEP.search(line)
    return int(float(m.group(1)) * _SCALE[m.group(2)]) if m else None


def train_logged(
    recipe: Path, overrides: list[str], resume: bool, log: Path, steps: int, console: Console
) -> None:
    """``pianoverse train`` in a child process whose output (LeRobot's config dump and log) goes to ``log``;
    the console shows a progress bar over the logged steps. A failed run raises DemoError naming the log."""
    from rich.progress import Progress

    cmd = [sys.executable, "-c", "from pianoverse.cli import app; app()", "train", str(recipe), *overrides]
    if resume:
        cmd.append("--resume")
    with log.open("ab") as fh, Progress(console=console, transient=True) as bar:
        task = bar.add_task("FMT training (steps)", total=steps)
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=quiet_env())
        seen = 0
        while proc.poll() is None:
            time.sleep(2.0)
            seen = _follow(log, seen, lambda step: bar.update(task, completed=step))
        _follow(log, seen, lambda step: bar.update(task, completed=step))
    if proc.returncode != 0:
        tail = "".join(log.read_text(errors="replace").splitlines(keepends=True)[-15:])
        raise DemoError(f"training failed (exit {proc.returncode}); last lines of {log}:\n{tail}")


def _follow(log: Path, offset: int, on_step: Any) -> int:
    """Read ``log`` from ``offset``; report the last step seen; return the new offset."""
    with log.open("rb") as fh:
        fh.seek(offset)
        chunk = fh.read()
    for line in chunk.decode(errors="replace").splitlines():
        if (step := logged_step(line)) is not None:
            on_step(step)
    return offset + len(chunk)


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
    out = cfg.out / "fmt_dagger"
    songs = resolve_songs(load_card(cfg.dataset_card).spec)
    t0 = time.monotonic()

    def progress(r: int, stats: dict[str, Any], checkpoint: Path) -> None:
        console.print(
            f"round {r + 1}/{d.rounds}: {stats['relabelled_frames']} relabelled frames, loss {stats['loss']:.4f} "
            f"({time.monotonic() - t0:.0f} s)"
        )

    return run_rounds(
        policy, dataset, songs, out, d.rounds, steps=d.steps, episodes=d.episodes, max_steps=d.max_steps,
        on_round=progress, workers=cfg.workers,
    )  # fmt: skip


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

    out = cfg.out / "eval"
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
    (out / "policy.txt").write_text(str(policy.resolve()))
    return info


def stage_reference(console: Console, cfg: DemoConfig, policy: str, dataset: Path) -> dict[str, Any]:
    """The zero policy and the IK specialist on the demo's songs: the rows the FMT is read against. The IK row is
    ``dataset``'s own expert, read from its build record as the DAgger labeller reads it (one IK per dataset)."""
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
    recipe: Path | None = None, out: Path | None = None, console: Console | None = None
) -> dict[str, Any]:
    """Run (or resume) the demo (default: the packaged ``recipes/demo.yaml``); returns a summary and writes it to
    ``<out>/demo_summary.json``."""
    from pianoverse.resources import demo_recipe

    console = console or Console()
    filter_known_warnings()
    cfg = DemoConfig.load(recipe or demo_recipe(), out)
    cfg.out.mkdir(parents=True, exist_ok=True)
    t_all = time.monotonic()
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
        t0 = _stage(console, 4, stages, f"DAgger: the FMT plays, the IK labels ({cfg.dagger.rounds} rounds)")
        policy = stage_dagger(console, cfg, dataset, trained)
        _done(console, t0, f"policy at {policy}")

    t0 = _stage(console, stages, stages, "eval in- and out-of-distribution")
    info = stage_eval(console, cfg, policy)
    reference = {name: _group_f1(stage_reference(console, cfg, name, dataset)) for name in ("zero", "ik")}
    _done(console, t0, f"eval at {cfg.out / 'eval'}")

    report = (
        json.loads((dataset / "build_report.json").read_text())
        if (dataset / "build_report.json").is_file()
        else {}
    )
    summary = {
        "catalogue": cat,
        "dataset": str(dataset),
        "dataset_report": str(dataset / "build_report.md"),
        "policy": str(policy),
        "trained_policy": str(trained),
        "dagger_rounds": cfg.dagger.rounds,
        "eval": str(cfg.out / "eval" / "eval_info.json"),
        "report": str(cfg.out / "eval" / "report.md"),
        "f1": _group_f1(info),
        "reference_f1": reference,
        "dataset_episodes": report.get("episodes", {}).get("total"),
        "specialist_f1_median": round(
            report.get("expert_f1", {}).get("per_song", {}).get("median", float("nan")), 4
        ),
        "dataset_frames": report.get("frames"),
        "wall_s": round(time.monotonic() - t_all, 1),
    }
    (cfg.out / "demo_summary.json").write_text(json.dumps(summary, indent=2))
    console.rule("[bold]demo done")
    for key in ("dataset", "dataset_report", "policy", "eval", "report"):
        console.print(f"{key:>15}: {summary[key]}")
    for group, f1 in summary["f1"].items():
        console.print(
            f"{'FMT F1 ' + group:>15}: mean {f1['f1_mean']:.3f} · median {f1['f1_median']:.3f} · "
            f"onset F1 {f1['onset_f1_mean']:.3f} over {f1['n_songs']} songs"
        )
    for group, f1 in summary["f1"].items():
        zero, ik = (reference[n].get(group, {}).get("f1_mean", float("nan")) for n in ("zero", "ik"))
        console.print(
            f"{'F1 ' + group:>15}: zero policy {zero:.3f} · IK specialist {ik:.3f} · FMT {f1['f1_mean']:.3f}"
        )
    console.print(
        f"{'dataset':>15}: {summary['dataset_episodes']} episodes, {summary['dataset_frames']} frames; "
        f"specialist F1 median {summary['specialist_f1_median']}"
    )
    console.print(f"{'wall time':>15}: {summary['wall_s']} s")
    return summary
