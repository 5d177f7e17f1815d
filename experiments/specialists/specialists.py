"""Specialists that need no learning, measured: per-song key F1 / onset F1 and wall time, zero policy vs IK.

Songs: ``specialists-14``, the 12 segments of ``train-12`` plus ``robopianist/CMajorScaleTwoHands``
and ``robopianist/TwinkleTwinkleRousseau`` (group ``train``), and the first ``--ood`` held-out catalogue segments
of ``ood-100`` (group ``ood``: never used to tune the controller). One deterministic episode per song and
policy, full length unless ``--max-steps``. A second table gives the IK's per-step cost beside the env alone,
measured in the same run on one core.

Learned specialists (plain / residual DroQ) join the table from their ``pianoverse eval`` output dirs::

    .venv/bin/python experiments/specialists/specialists.py --out runs/bench_specialists --workers 2 \\
        --column droq-50k=runs/eval_droq_50k --column residual-50k=runs/eval_residual_50k

(each dir's ``eval_info.json``: its per-song ``f1_mean`` / ``onset_f1_mean``). Results are cached per (policy,
song) under ``--out``, so a rerun only runs what is missing. The recipe: ``experiments/specialists/ik.yaml``;
the figures are in ``docs/results/specialists.md``.

``--plan`` measures the plan expert instead, part by part, on the named songs and 30 held-out segments
(``experiments/specialists/plan_study.py``; recipe ``experiments/specialists/plan.yaml``; figures in
``docs/results/plan_expert.md``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

TRAIN_SONGS = "specialists-14"  # a named song set of pianoverse.music.select
COST_SONG = "robopianist/TwinkleTwinkleRousseau"  # the song of the per-step cost table
POLICIES = ("zero", "ik")


def song_list(n_ood: int) -> list[tuple[str, str]]:
    from pianoverse.music import select

    train = [("train", s) for s in select(TRAIN_SONGS)]
    ood = [("ood", s) for s in select("ood-100")[:n_ood]]
    return train + ood


def run_one(job: tuple[str, str, str, int | None, str]) -> dict:
    """One episode of ``policy`` on ``song``; cached as JSON under ``cache``."""
    policy, group, song, max_steps, cache = job
    path = Path(cache) / f"{policy}__{song.replace('/', '_')}.json"
    if path.is_file():
        return json.loads(path.read_text())
    from pianoverse.eval.policy import PolicySpec, load_policy
    from pianoverse.eval.rollout import episode_metrics, make_env, run_episode

    t0 = time.perf_counter()
    env = make_env(song, {}, max_steps)
    adapter = load_policy(PolicySpec(policy))
    if hasattr(adapter, "bind_env"):
        adapter.bind_env(env.unwrapped)
    trace = run_episode(env, adapter, seed=0)
    env.close()
    m = episode_metrics(trace)
    row = {
        "policy": policy,
        "group": group,
        "song": song,
        "steps": trace.n_steps,
        "f1": float(m["f1"]),
        "onset_f1": float(m["onset_f1"]),
        "wall_s": time.perf_counter() - t0,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(row))
    os.replace(tmp, path)
    return row


def eval_dir_column(path: Path) -> dict[str, tuple[float, float]]:
    """song -> (F1, onset F1) from a ``pianoverse eval`` output dir."""
    info = json.loads((path / "eval_info.json").read_text())
    out = {}
    for task in info["per_task"]:
        m = task["metrics"]
        out[task["task_id"]] = (float(m["f1_mean"]), float(m["onset_f1_mean"]))
    return out


def step_cost(song: str, steps: int) -> dict[str, float]:
    """CPU ms per control step: env alone (zero action) vs env + IK, same song, same process, one thread."""
    from pianoverse.control import IKController
    from pianoverse.eval.rollout import make_env

    env = make_env(song, {}, steps).unwrapped
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    ctrl = IKController.from_env(env)

    def run(use_ik: bool) -> tuple[float, float, float]:
        obs, _ = env.reset(seed=0)
        ctrl.reset(0)
        n, ik_cpu, done = 0, 0.0, False
        c0, w0 = time.process_time(), time.perf_counter()
        while not done:
            if use_ik:
                a0 = time.process_time()
                action = ctrl.act(obs)
                ik_cpu += time.process_time() - a0
            else:
                action = zero
            obs, _, term, trunc, _ = env.step(action)
            n += 1
            done = term or trunc
        return (time.process_time() - c0) / n * 1e3, (time.perf_counter() - w0) / n * 1e3, ik_cpu / n * 1e3

    env_cpu, env_wall, _ = run(False)
    both_cpu, both_wall, ik_cpu = run(True)
    env.close()
    return {
        "env_cpu_ms": env_cpu,
        "env_wall_ms": env_wall,
        "env_ik_cpu_ms": both_cpu,
        "env_ik_wall_ms": both_wall,
        "ik_cpu_ms": ik_cpu,
    }


def _fmt(x: float | None) -> str:
    return "   -  " if x is None else f"{x:6.3f}"


def print_cost(costs: list[dict[str, float]]) -> None:
    """The per-step cost table: env alone beside env + IK (the IK's cost is their difference).

    Each repeat measures both rows back to back in a fresh env; the table gives the median and the range over
    the repeats, because a shared (virtualised) host's speed drifts by tens of percent from minute to minute.
    """
    n = len(costs)
    print(f"\n## Per-step cost, one process, one thread ({COST_SONG}); {n} repeat(s); load {os.getloadavg()}")
    print("| run | CPU ms/step, median | min - max | wall ms/step, median | steps/s (CPU, median) |")
    print("|---|---|---|---|---|")
    for label, cpu, wall in (
        ("env alone (zero action)", "env_cpu_ms", "env_wall_ms"),
        ("env + IK", "env_ik_cpu_ms", "env_ik_wall_ms"),
        ("IK alone (act)", "ik_cpu_ms", None),
    ):
        c = [x[cpu] for x in costs]
        w = "-" if wall is None else f"{statistics.median(x[wall] for x in costs):.2f}"
        print(
            f"| {label} | {statistics.median(c):.2f} | {min(c):.2f} - {max(c):.2f} | {w} | "
            f"{1e3 / statistics.median(c):.0f} |"
        )
    ratio = [x["env_ik_cpu_ms"] / x["env_cpu_ms"] for x in costs]
    print(
        f"\nenv + IK / env alone, per repeat: median {statistics.median(ratio):.2f} ({min(ratio):.2f} - {max(ratio):.2f})"
    )


def step_costs(song: str, steps: int, repeats: int) -> list[dict[str, float]]:
    return [step_cost(song, steps) for _ in range(repeats)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/bench_specialists"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ood", type=int, default=10, help="held-out segments (first N of ood-100)")
    ap.add_argument("--max-steps", type=int, default=None, help="cap each episode (default: the whole song)")
    ap.add_argument("--cost-steps", type=int, default=150, help="steps of the per-step cost measurement")
    ap.add_argument("--cost-repeats", type=int, default=5, help="repeats of the per-step cost measurement")
    ap.add_argument("--column", action="append", default=[], help="NAME=EVAL_DIR: a learned specialist")
    ap.add_argument("--recipe", type=Path, default=None, help="experiments/specialists/ik.yaml: the defaults")
    ap.add_argument(
        "--cost-only", action="store_true", help="only the per-step cost table (seconds, not minutes)"
    )
    ap.add_argument("--plan", action="store_true", help="the plan expert's table (plan_study.py)")
    ap.add_argument("--iterations", type=int, default=3, help="with --plan: the plan's learning iterations")
    ap.add_argument("--held-out", type=int, default=30, help="with --plan: held-out segments")
    args = ap.parse_args()
    if args.recipe is not None:  # the recipe sets the defaults; flags given on the command line still win
        from pianoverse.config import read_mapping

        recipe = read_mapping(args.recipe, "specialists recipe", ValueError)
        columns = recipe.pop("columns", None) or {}
        unknown = sorted(k for k in recipe if not hasattr(args, k))
        if unknown:
            raise SystemExit(f"{args.recipe}: unknown key(s) {unknown}")
        ap.set_defaults(**{k: Path(v) if k == "out" else v for k, v in recipe.items()})
        args = ap.parse_args()
        args.column += [f"{k}={v}" for k, v in columns.items()]

    if args.cost_only:
        print_cost(step_costs(COST_SONG, args.cost_steps, args.cost_repeats))
        return
    if args.plan:
        import plan_study

        plan_study.run(args.out, args.workers, args.iterations, args.held_out, COST_SONG, args.cost_repeats)
        return
    songs = song_list(args.ood)
    cache = args.out / "episodes"
    jobs = [(p, g, s, args.max_steps, str(cache)) for p in POLICIES for g, s in songs]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_one, jobs))
    wall = time.perf_counter() - t0
    by = {(r["policy"], r["song"]): r for r in rows}
    extra = {}
    for spec in args.column:
        name, _, d = spec.partition("=")
        extra[name] = eval_dir_column(Path(d))

    cols = list(POLICIES) + list(extra)
    print(f"\n## Per-song key F1 / onset F1 (one episode each; wall s per run); load {os.getloadavg()}")
    head = "| group | song | steps | " + " | ".join(f"{c} F1 | {c} onset F1" for c in cols) + " | IK wall s |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    summary: dict[tuple[str, str], list[float]] = {}
    for g, s in songs:
        cells = []
        for c in cols:
            if c in POLICIES:
                r = by[(c, s)]
                f1, on = r["f1"], r["onset_f1"]
            else:
                f1, on = extra[c].get(s, (None, None))
            if f1 is not None:
                summary.setdefault((g, c), []).append(f1)
            cells += [_fmt(f1), _fmt(on)]
        ik = by[("ik", s)]
        print(f"| {g} | {s} | {ik['steps']} | " + " | ".join(cells) + f" | {ik['wall_s']:.1f} |")
    print("\n| group | " + " | ".join(f"{c} median F1" for c in cols) + " |")
    print("|---|" + "---|" * len(cols))
    for g in ("train", "ood"):
        vals = [summary.get((g, c)) for c in cols]
        print(f"| {g} | " + " | ".join(_fmt(statistics.median(v)) if v else "   -  " for v in vals) + " |")
    print(f"\nall episodes: {wall:.0f} s wall with {args.workers} workers")

    costs = step_costs(COST_SONG, args.cost_steps, args.cost_repeats)
    print_cost(costs)
    (args.out / "summary.json").write_text(json.dumps({"rows": rows, "cost": costs}, indent=2))


if __name__ == "__main__":
    main()
