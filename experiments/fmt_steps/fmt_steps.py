"""F1 against sampling cost for FMT checkpoints: ODE solver x steps x inference weights, on the same episodes.

Every variant is the same checkpoint with ``ode_solver`` / ``num_inference_steps`` / ``inference_dtype``
changed in a copy of its ``config.json`` (the weights and processor files are linked, not copied), evaluated
by ``pianoverse.eval.evaluate`` on the same songs and episode seeds. Latency is one full control step of the
eval adaptor (LeRobot's preprocess_observation -> preprocessor -> select_action -> postprocessor) at batch 1,
measured on a real env observation in the same run, against the 50 ms budget of 20 Hz control.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/fmt_steps/fmt_steps.py --policy DIR --songs SEL --out runs/fmt_steps

Several ``--policy`` dirs (e.g. a plain flow-matching and a shortcut-trained checkpoint) are each
run through the same variants, songs, episode seeds and dataset windows; their results go to ``OUT/<label>/``
(``--labels``, default: the run directory's name) and the table gets a policy column.

Resumable: a variant whose ``eval_info.json`` exists is read, not re-run. Prints a markdown table and writes
``results.json``. With ``--dataset`` it also measures, on fixed dataset windows and fixed noise, how far each
variant's chunks are from a fine reference solve (Heun, 32 steps) and from the dataset's actions -- a sampler
measure that does not need an expert that plays. The recipes beside this script hold the measured settings
(``fmt_steps.yaml``: solvers and weights; ``sample.yaml``: sample against velocity prediction; ``shortcut.yaml``,
``shortcut_4k.yaml``: the shortcut objective); the figures are in ``docs/results/fmt_steps.md``:

    OMP_NUM_THREADS=1 .venv/bin/python experiments/fmt_steps/fmt_steps.py --recipe experiments/fmt_steps/sample.yaml
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

BUDGET_MS = 50.0  # 20 Hz control [RP1M-paper App. B; docs/references.md]
DEFAULT_GRID = (
    "euler:1",
    "euler:2",
    "euler:4",
    "euler:10",
    "midpoint:1",
    "heun:1",
    "midpoint:2",
    "euler:10:bfloat16",
    "euler:10:float16",
    "euler:10:int8",
)


def parse_variant(text: str) -> tuple[str, int, str]:
    """``solver:steps[:dtype]`` -> (solver, steps, dtype)."""
    parts = text.split(":")
    if len(parts) not in (2, 3) or not parts[1].isdigit():
        raise argparse.ArgumentTypeError(
            f"variant {text!r}: expected solver:steps[:dtype], e.g. heun:1:bfloat16"
        )
    return parts[0], int(parts[1]), parts[2] if len(parts) == 3 else "float32"


def make_variant(policy_dir: Path, out: Path, solver: str, steps: int, dtype: str) -> Path:
    """A policy dir that differs from ``policy_dir`` only in its sampler fields."""
    cfg = json.loads((policy_dir / "config.json").read_text())
    if cfg.get("type") != "fmt":
        raise SystemExit(
            f"{policy_dir / 'config.json'}: type {cfg.get('type')!r}, this benchmark needs an fmt policy"
        )
    out.mkdir(parents=True, exist_ok=True)
    for f in policy_dir.iterdir():
        if f.name != "config.json" and not (out / f.name).exists():
            (out / f.name).symlink_to(f.resolve())
    cfg.update(ode_solver=solver, num_inference_steps=steps, inference_dtype=dtype)
    (out / "config.json").write_text(json.dumps(cfg, indent=2))
    return out


def control_step_ms(policy_dir: Path, obs: dict[str, Any], min_time_s: float = 1.0) -> tuple[float, float]:
    """Median (wall, CPU / threads) ms of one eval-adaptor step at batch 1 (a fresh chunk every step: the queue
    is emptied first). On a loaded machine the CPU time excludes the waits for a core."""
    import torch

    from pianoverse.eval.policy import load_lerobot

    adapter = load_lerobot(policy_dir)
    adapter.reset(seed=0)
    adapter.act(obs)  # warm-up
    wall: list[float] = []
    cpu: list[float] = []
    start = time.perf_counter()
    while not wall or time.perf_counter() - start < min_time_s:
        adapter.policy.reset()  # empty queue: the next act samples a fresh chunk
        w0, c0 = time.perf_counter(), time.process_time()
        adapter.act(obs)
        wall.append(time.perf_counter() - w0)
        cpu.append((time.process_time() - c0) / torch.get_num_threads())
    return 1000 * statistics.median(wall), 1000 * statistics.median(cpu)


def offline_errors(policy_dir: Path, frames: dict[str, Any], noise: Any, reference: Any) -> dict[str, float]:
    """RMS (normalised action units) of the sampled chunks to a fine reference solve and to the dataset's
    actions, on fixed dataset windows and fixed noise: a sampler measure that does not need a good expert."""
    from pianoverse.eval.policy import load_lerobot

    adapter = load_lerobot(policy_dir)
    batch = adapter.preprocessor(dict(frames))
    chunk = adapter.policy.predict_action_chunk(batch, noise=noise)
    real = (~frames["action_is_pad"]).float()[..., None]
    rms = lambda a, b: float((((a - b) ** 2 * real).sum() / (real.sum() * a.shape[-1])).sqrt())  # noqa: E731
    out = {"rms_to_dataset": rms(chunk, batch["action"])}
    if reference is not None:
        out["rms_to_reference"] = rms(chunk, reference)
    return out


def first_observation(task_id: str) -> dict[str, Any]:
    from pianoverse.eval.rollout import make_env

    env = make_env(task_id)
    obs, _ = env.reset(seed=0)
    env.close()
    return obs


def measure_policy(
    policy: Path, out: Path, args: argparse.Namespace, songs: list, obs: dict[str, Any], frames: Any
) -> list[dict[str, Any]]:
    """Every variant of one checkpoint: latency, offline errors on ``frames`` (same noise for every policy),
    F1 on ``songs`` (resumable: an existing ``eval_info.json`` is read)."""
    import torch

    from pianoverse.eval.evaluate import evaluate
    from pianoverse.eval.policy import load_lerobot
    from pianoverse.policies.flow_solvers import EVALS_PER_STEP

    rows: list[dict[str, Any]] = []
    noise = reference = None
    if frames is not None:
        cfg = read_config(policy)
        n = frames["action"].shape[0]
        noise = torch.randn(
            n, cfg["horizon"], frames["action"].shape[-1], generator=torch.Generator().manual_seed(0)
        )
        ref_dir = make_variant(policy, out / "reference-heun-32" / "policy", "heun", 32, "float32")
        ref = load_lerobot(ref_dir)
        reference = ref.policy.predict_action_chunk(ref.preprocessor(dict(frames)), noise=noise)
    for solver, steps, dtype in args.variants:
        name = f"{solver}-{steps}-{dtype}"
        vdir = make_variant(policy, out / name / "policy", solver, steps, dtype)
        ms, cpu_ms = control_step_ms(vdir, obs)
        row: dict[str, Any] = {
            "solver": solver, "steps": steps, "dtype": dtype, "ms": round(ms, 2), "cpu_ms": round(cpu_ms, 2)
        }  # fmt: skip
        row["evals"] = steps * EVALS_PER_STEP[solver]
        if frames is not None:
            row.update(offline_errors(vdir, frames, noise, reference))
        info_path = out / name / "eval" / "eval_info.json"
        if not args.skip_eval:
            if info_path.is_file():
                info = json.loads(info_path.read_text())
            else:
                info = evaluate(
                    str(vdir),
                    songs,
                    out / name / "eval",
                    episodes=args.episodes,
                    workers=args.workers,
                    max_steps=args.max_steps,
                    seed=args.seed,
                    report=False,
                    songs_label=args.songs,
                )
            piano = info["overall"]["piano"]
            row.update(
                f1=piano["f1"]["mean"],
                per_song_f1=[t["metrics"]["f1_mean"] for t in info["per_task"]],
                per_episode_f1=[f for t in info["per_task"] for f in t["metrics"]["f1"]],
                n_episodes=info["overall"]["n_episodes"],
            )
        rows.append(row)
        print(json.dumps({"policy": str(policy), **row}), flush=True)
    return rows


def read_config(policy: Path) -> dict[str, Any]:
    return json.loads((policy / "config.json").read_text())


def run_label(policy: Path) -> str:
    """``runs/NAME/checkpoints/last/pretrained_model`` -> NAME (else the dir's own name)."""
    parts = policy.resolve().parts
    return parts[-4] if len(parts) >= 4 and parts[-3] == "checkpoints" else policy.name


def main() -> None:
    ap, args, labels = parse_args()

    import torch

    from pianoverse.eval.evaluate import resolve_songs

    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    songs = resolve_songs(args.songs)
    obs = first_observation(songs[0][1])
    frames = None
    if args.dataset is not None:
        shapes = {(c["horizon"], c["n_obs_steps"]) for c in map(read_config, args.policy)}
        if len(shapes) != 1:
            ap.error(f"--policy: the checkpoints differ in (horizon, n_obs_steps) {sorted(shapes)}")
        horizon, n_obs = shapes.pop()
        from pianoverse.train.dagger import training_windows

        frames = training_windows(args.dataset, horizon, n_obs, args.out / "cache", args.frames)
    several = len(args.policy) > 1
    rows: list[dict[str, Any]] = []
    for label, policy in zip(labels, args.policy, strict=True):
        out = args.out / label if several else args.out
        rows += [{"policy": label, **r} for r in measure_policy(policy, out, args, songs, obs, frames)]

    load = os.getloadavg()
    print(
        f"\n## FMT F1 against latency ({', '.join(map(str, args.policy))}; songs {args.songs}; "
        f"{args.episodes} episode(s) per song;"
    )
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); load average {load[0]:.2f})\n")
    print_table(rows, several)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps({"load_avg": load, "rows": rows}, indent=2))


def parse_args() -> tuple[argparse.ArgumentParser, argparse.Namespace, list[str]]:
    """The parser, the flags (over ``--recipe`` keys) checked, and one label per policy."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument(
        "--recipe", type=Path, help="YAML with any of the flags below as keys (flags override it)"
    )
    known, _ = pre.parse_known_args()
    defaults = recipe_defaults(pre, known.recipe) if known.recipe is not None else {}
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], parents=[pre])
    ap.add_argument("--policy", type=Path, nargs="+", help="FMT pretrained_model dir(s)")
    ap.add_argument("--labels", nargs="+", help="one name per --policy (default: its run directory's name)")
    ap.add_argument("--songs", help="pianoverse eval song selector (same for every variant)")
    ap.add_argument("--out", type=Path)
    ap.add_argument(
        "--variants", nargs="+", type=parse_variant, default=[parse_variant(v) for v in DEFAULT_GRID]
    )
    ap.add_argument("--episodes", type=int, default=2, help="per song; episode i is seeded with seed + i")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--max-steps", type=int, default=None)
    ap.add_argument("--skip-eval", action="store_true", help="latency (and offline errors) only")
    ap.add_argument("--dataset", type=Path, help="LeRobot dataset dir: also measure offline sampler errors")
    ap.add_argument("--frames", type=int, default=512, help="dataset windows for the offline errors")
    ap.set_defaults(**defaults)
    args = ap.parse_args()
    missing = [k for k in ("policy", "songs", "out") if getattr(args, k) is None]
    if missing:
        ap.error(f"missing --{', --'.join(missing)} (flags or --recipe keys)")
    for policy in args.policy:
        if not (policy / "config.json").is_file():
            ap.error(f"--policy {policy}: no config.json there (expected an FMT pretrained_model dir)")
    labels = args.labels or [run_label(p) for p in args.policy]
    if len(labels) != len(args.policy) or len(set(labels)) != len(labels):
        ap.error(f"--labels {labels}: need one distinct label per --policy ({len(args.policy)})")
    return ap, args, labels


def recipe_defaults(pre: argparse.ArgumentParser, recipe: Path) -> dict[str, Any]:
    """The ``--recipe`` YAML's keys as argparse defaults (paths and variants parsed as the flags would be)."""
    from pianoverse.config import ConfigError, read_mapping

    keys = (
        "policy",
        "labels",
        "songs",
        "out",
        "variants",
        "episodes",
        "seed",
        "workers",
        "max_steps",
        "dataset",
        "frames",
    )
    defaults: dict[str, Any] = {}
    try:
        defaults = read_mapping(recipe, "fmt_steps recipe", allowed=(*keys, "description"))
    except ConfigError as e:
        pre.error(str(e))
    defaults.pop("description", None)
    for key in ("out", "dataset"):
        if key in defaults:
            defaults[key] = Path(defaults[key])
    if "policy" in defaults:
        policies = defaults["policy"]
        defaults["policy"] = [Path(p) for p in (policies if isinstance(policies, list) else [policies])]
    if "variants" in defaults:
        defaults["variants"] = [parse_variant(str(v)) for v in defaults["variants"]]
    return defaults


def print_table(rows: list[dict[str, Any]], with_policy: bool) -> None:
    """Markdown table; "F1 - euler 10" is against the same policy's 10-step Euler row."""

    def ref_f1(policy: str) -> float | None:
        key = (policy, "euler", 10, "float32")
        ref = next((r for r in rows if (r["policy"], r["solver"], r["steps"], r["dtype"]) == key), None)
        return None if ref is None else ref.get("f1")

    head = "| policy " if with_policy else ""
    print(
        f"{head}| solver | steps | velocity evals | weights | ms per control step (CPU) | vs 50 ms (CPU) | F1 | "
        "F1 - euler 10 | RMS to heun-32 | RMS to dataset |"
    )
    print("|---" * (11 if with_policy else 10) + "|")
    for r in rows:
        f1, f1_ref = r.get("f1"), ref_f1(r["policy"])
        delta = "" if f1 is None or f1_ref is None else f"{f1 - f1_ref:+.4f}"
        cell = f"| {r['policy']} " if with_policy else ""
        print(
            f"{cell}| {r['solver']} | {r['steps']} | {r['evals']} | {r['dtype']} | {r['ms']:.1f} ({r['cpu_ms']:.1f}) | "
            f"{r['cpu_ms'] / BUDGET_MS:.2f}x | {'' if f1 is None else f'{f1:.4f}'} | {delta} | "
            f"{r.get('rms_to_reference', float('nan')):.4f} | {r.get('rms_to_dataset', float('nan')):.4f} |"
        )


if __name__ == "__main__":
    main()
