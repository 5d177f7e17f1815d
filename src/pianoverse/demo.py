"""``pianoverse demo``: the whole pipeline at CPU scale, stage by stage, reusing what is already built.

catalogue -> specialists + RP1M rollouts + DAgger relabelling (RP1M++ tiny card) -> FMT (CPU preset)
-> eval in- and out-of-distribution -> report. Each stage calls the same library function as its own
command (``songs``, ``dataset build``, ``train``, ``eval``), and each stage's output is the next one's input,
so a rerun skips finished stages and resumes a half-finished one.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console

from pianoverse.yamlfile import read_mapping

DEFAULT_RECIPE = Path("recipes/demo.yaml")


class DemoError(ValueError):
    """A demo recipe that cannot run; the message names the file and the field."""


@dataclass(frozen=True)
class DemoConfig:
    out: Path
    workers: int
    dataset_card: Path
    train_recipe: Path
    train_steps: int
    train_batch_size: int
    ood_split: str
    ood_count: int
    episodes: int
    max_steps: int | None

    @classmethod
    def load(cls, path: Path, out: Path | None = None) -> DemoConfig:
        if not path.is_file():
            raise DemoError(f"{path}: demo recipe not found (run from the repo root, or pass --recipe)")
        raw = read_mapping(path, "demo recipe", DemoError)
        try:
            train, ev = raw.get("train", {}), raw.get("eval", {})
            return cls(
                out=Path(out or raw.get("out", "runs/demo")),
                workers=int(raw.get("workers", 2)),
                dataset_card=Path(raw["dataset_card"]),
                train_recipe=Path(train["recipe"]),
                train_steps=int(train.get("steps", 1500)),
                train_batch_size=int(train.get("batch_size", 64)),
                ood_split=str(ev.get("ood_split", "ood")),
                ood_count=int(ev.get("ood_count", 2)),
                episodes=int(ev.get("episodes", 1)),
                max_steps=int(ev["max_steps"]) if ev.get("max_steps") else None,
            )
        except (KeyError, TypeError, ValueError) as e:
            raise DemoError(f"{path}: bad demo recipe ({type(e).__name__}: {e})") from None


def _stage(console: Console, n: int, title: str) -> float:
    console.rule(f"[bold]stage {n}/4 · {title}")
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
    from pianoverse.data.build import build
    from pianoverse.data.spec import load_card

    card = load_card(cfg.dataset_card)
    root = cfg.out / card.spec.name
    if (root / "meta" / "info.json").is_file():
        console.print(f"reusing dataset {root}")
        return root
    report = build(cfg.dataset_card, root, workers=cfg.workers).report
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
    from pianoverse import training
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
    training.run(cfg.train_recipe, overrides if not resume else [], resume=resume)
    return ckpt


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


def stage_reference(console: Console, cfg: DemoConfig, policy: str) -> dict[str, Any]:
    """The zero policy and the IK specialist on the demo's songs: the rows the FMT is read against."""
    from pianoverse.eval.evaluate import EVAL_INFO, evaluate

    out = cfg.out / f"eval_{policy}"
    if (out / EVAL_INFO).is_file():
        return json.loads((out / EVAL_INFO).read_text())
    return evaluate(
        policy,
        demo_songs(cfg),
        out,
        episodes=cfg.episodes,
        workers=cfg.workers,
        max_steps=cfg.max_steps,
        songs_label=f"demo reference: {policy}",
        report=False,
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
    recipe: Path = DEFAULT_RECIPE, out: Path | None = None, console: Console | None = None
) -> dict[str, Any]:
    """Run (or resume) the demo; returns a summary and writes it to ``<out>/demo_summary.json``."""
    console = console or Console()
    cfg = DemoConfig.load(recipe, out)
    cfg.out.mkdir(parents=True, exist_ok=True)
    t_all = time.monotonic()

    t0 = _stage(console, 1, "song catalogue")
    cat = stage_catalogue(console)
    _done(console, t0, "catalogue")

    t0 = _stage(console, 2, f"specialists → RP1M → DAgger → RP1M++ ({cfg.dataset_card})")
    dataset = stage_dataset(console, cfg)
    _done(console, t0, f"dataset at {dataset}")

    t0 = _stage(console, 3, f"FMT training ({cfg.train_recipe}, {cfg.train_steps} steps)")
    policy = stage_train(console, cfg, dataset)
    _done(console, t0, f"policy at {policy}")

    t0 = _stage(console, 4, "eval in- and out-of-distribution")
    info = stage_eval(console, cfg, policy)
    reference = {name: _group_f1(stage_reference(console, cfg, name)) for name in ("zero", "ik")}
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
