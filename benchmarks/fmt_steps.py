"""F1 against sampling cost for one FMT checkpoint: ODE solver x steps x inference weights, on the same episodes.

Every variant is the same checkpoint with ``ode_solver`` / ``num_inference_steps`` / ``inference_dtype``
changed in a copy of its ``config.json`` (the weights and processor files are linked, not copied), evaluated
by ``pianoverse.eval.evaluate`` on the same songs and episode seeds. Latency is one full control step of the
eval adaptor (LeRobot's preprocess_observation -> preprocessor -> select_action -> postprocessor) at batch 1,
measured on a real env observation in the same run, against the 50 ms budget of 20 Hz control.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/fmt_steps.py --policy DIR --songs SELECTOR --out runs/fmt_steps

Resumable: a variant whose ``eval_info.json`` exists is read, not re-run. Prints a markdown table and writes
``results.json``. The recipe that produced the numbers in the README is ``recipes/fmt_steps.yaml``.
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


def control_step_ms(policy_dir: Path, obs: dict[str, Any], min_time_s: float = 1.0) -> float:
    """Median wall time of one eval-adaptor step at batch 1 (every step samples a chunk: n_action_steps=1)."""
    from pianoverse.eval.policy import load_lerobot

    adapter = load_lerobot(policy_dir)
    adapter.reset(seed=0)
    adapter.act(obs)  # warm-up
    times: list[float] = []
    start = time.perf_counter()
    while not times or time.perf_counter() - start < min_time_s:
        adapter.policy.reset()  # empty queue: the next act samples a fresh chunk
        t0 = time.perf_counter()
        adapter.act(obs)
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def first_observation(task_group: str, task_id: str) -> dict[str, Any]:
    from pianoverse.eval.rollout import make_env

    env = make_env(task_group, task_id)
    obs, _ = env.reset(seed=0)
    env.close()
    return obs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, required=True, help="FMT pretrained_model dir")
    ap.add_argument("--songs", required=True, help="pianoverse eval song selector (same for every variant)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument(
        "--variants", nargs="+", type=parse_variant, default=[parse_variant(v) for v in DEFAULT_GRID]
    )
    ap.add_argument("--episodes", type=int, default=2, help="per song; episode i is seeded with seed + i")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--max-steps", type=int, default=None)
    ap.add_argument("--skip-eval", action="store_true", help="latency only")
    args = ap.parse_args()

    import torch

    from pianoverse.eval.evaluate import evaluate, resolve_songs

    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    songs = resolve_songs(args.songs)
    obs = first_observation(*songs[0])
    rows: list[dict[str, Any]] = []
    for solver, steps, dtype in args.variants:
        name = f"{solver}-{steps}-{dtype}"
        vdir = make_variant(args.policy, args.out / name / "policy", solver, steps, dtype)
        ms = control_step_ms(vdir, obs)
        row: dict[str, Any] = {"solver": solver, "steps": steps, "dtype": dtype, "ms": round(ms, 2)}
        from pianoverse.policies.flow_solvers import EVALS_PER_STEP

        row["evals"] = steps * EVALS_PER_STEP[solver]
        info_path = args.out / name / "eval" / "eval_info.json"
        if not args.skip_eval:
            if info_path.is_file():
                info = json.loads(info_path.read_text())
            else:
                info = evaluate(
                    str(vdir),
                    songs,
                    args.out / name / "eval",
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
        print(json.dumps(row), flush=True)

    load = os.getloadavg()
    ref = next((r for r in rows if (r["solver"], r["steps"], r["dtype"]) == ("euler", 10, "float32")), None)
    print(
        f"\n## FMT F1 against latency ({args.policy}; songs {args.songs}; {args.episodes} episode(s) per song;"
    )
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); load average {load[0]:.2f})\n")
    print(
        "| solver | steps | velocity evals | weights | ms per control step | vs 50 ms | F1 | F1 - euler 10 |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        f1 = r.get("f1")
        delta = "" if f1 is None or ref is None or ref.get("f1") is None else f"{f1 - ref['f1']:+.4f}"
        print(
            f"| {r['solver']} | {r['steps']} | {r['evals']} | {r['dtype']} | {r['ms']:.1f} | "
            f"{r['ms'] / BUDGET_MS:.2f}x | {'' if f1 is None else f'{f1:.4f}'} | {delta} |"
        )
    (args.out / "results.json").write_text(json.dumps({"load_avg": load, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
