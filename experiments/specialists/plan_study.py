"""The plan expert measured against the zero policy and the IK, part by part (``specialists.py --plan``).

Songs: ``specialists-14`` (group ``named``) and HELD_OUT held-out segments (group ``held-out``): the first ones of
``ood-100`` once the segments any option was tuned on are left out (``ood-100[10:26]``: the IK's options were chosen
on them, and the plan's were developed on ``ood-100[10:16]``), i.e. ``ood-100[0:10] + ood-100[26:46]``.

Rows (one deterministic episode per song each, the env of ``pianoverse eval``):

* the zero policy and the IK (``--policy ik``);
* the plan without the slides' lag feed-forward (the whole-song fingering and reference, the slides commanded to
  the planned path itself), iteration 0;
* the plan at each learning iteration (iteration 0: the plan as computed, with the feed-forward), and the plan as
  saved (its best iteration: what ``pianoverse eval --policy DIR`` replays).

Figures: median key F1 and onset F1 per group; the miss breakdown over all goal key-steps of the group (no finger /
not sent down / pressed short, as ``experiments/ik_misses`` sorts them); from random hand offsets (robopianist's
``randomize_hand_positions``, episode seeds 1..START_NOISE), the median over songs of the mean key F1; the plan's
CPU-seconds per song (planning and every iteration); control steps/s of a saved plan on one core beside the IK's
and the env's alone. Every song's figures are cached under ``--out`` (``plans/`` holds the plan specialists).
"""

from __future__ import annotations

import importlib.util
import json
import statistics
import time
from pathlib import Path

import numpy as np

HELD_OUT = 30
TUNED_ON = (10, 26)  # ood-100 segments options were chosen on (see the module docstring)
START_NOISE = 5  # episodes from random hand offsets per song and policy
KINDS = ("no finger", "not sent down", "pressed short")


def songs(n_held_out: int = HELD_OUT) -> list[tuple[str, str]]:
    from pianoverse.music import select

    ood = select("ood-100")
    held = [s for i, s in enumerate(ood) if not TUNED_ON[0] <= i < TUNED_ON[1]][:n_held_out]
    return [("named", s) for s in select("specialists-14")] + [("held-out", s) for s in held]


def _ik_misses():
    """``classify`` of the IK miss study (``experiments/ik_misses/ik_misses.py``), the IK's miss breakdown."""
    path = Path(__file__).resolve().parents[1] / "ik_misses" / "ik_misses.py"
    spec = importlib.util.spec_from_file_location("ik_misses", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.classify


def _episode(song: str, policy, env_options: dict, seed: int) -> dict[str, float]:
    from pianoverse.eval.rollout import episode_metrics, make_env, run_episode

    env = make_env(song, env_options, None)
    try:
        if hasattr(policy, "bind_env"):
            policy.bind_env(env.unwrapped)
        m = episode_metrics(run_episode(env, policy, seed=seed))
    finally:
        env.close()
    return {"f1": float(m["f1"]), "onset_f1": float(m["onset_f1"])}


def song_row(job: tuple[str, str, int, str]) -> dict:
    """Every figure of one song (cached as JSON under ``out``)."""
    group, song, iterations, out = job
    path = Path(out) / "songs" / f"{song.replace('/', '_')}.json"
    if path.is_file():
        return json.loads(path.read_text())
    from pianoverse.atomic import atomic_write_json
    from pianoverse.control.plan.config import PlanConfig
    from pianoverse.control.plan.policy import PlanPolicy
    from pianoverse.control.plan.store import compute
    from pianoverse.eval.policy import PolicySpec, load_policy

    row: dict = {"group": group, "song": song}
    row["zero"] = _episode(song, load_policy(PolicySpec("zero")), {}, 0)
    row["ik"] = _episode(song, load_policy(PolicySpec("ik")), {}, 0)
    ik_counts = _ik_misses()((song, {}))["counts"]
    row["goal_steps"] = int(sum(ik_counts.values()))
    row["ik"]["misses"] = {k: ik_counts[k] / max(row["goal_steps"], 1) for k in KINDS}
    no_ff = compute(song, None, PlanConfig(iterations=0, feedforward=False), {})
    row["plan_no_feedforward"] = no_ff.history[0].to_dict()
    plan_dir = Path(out) / "plans" / song.replace("/", "_")
    saved = compute(song, plan_dir, PlanConfig(iterations=iterations), {})
    row["plan"] = [h.to_dict() for h in saved.history]
    row["plan_best"] = saved.best
    row["plan_cpu_s"] = saved.cpu_s
    noisy = {"randomize_hand_positions": True}
    seeds = range(1, START_NOISE + 1)
    row["start_noise"] = {
        "ik": [_episode(song, load_policy(PolicySpec("ik")), noisy, s)["f1"] for s in seeds],
        "plan": [_episode(song, PlanPolicy(plan_dir), noisy, s)["f1"] for s in seeds],
    }
    atomic_write_json(path, row)
    return row


def step_rate(song: str, plan_dir: Path, steps: int, repeats: int) -> dict[str, float]:
    """Control steps per CPU-second on one core: the env alone, the env with the IK, the env with a saved plan."""
    from pianoverse.control import IKController
    from pianoverse.control.plan.store import load
    from pianoverse.control.plan.tracker import plan_controller
    from pianoverse.eval.rollout import make_env

    env = make_env(song, {}, steps).unwrapped
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    actors = {
        "env": lambda obs: zero,
        "env + IK": IKController.from_env(env).act,
        "env + plan": plan_controller(load(plan_dir).plan, env).act,
    }
    rates: dict[str, list[float]] = {k: [] for k in actors}
    for _ in range(repeats):
        for name, act in actors.items():
            obs, _ = env.reset(seed=0)
            owner = getattr(act, "__self__", None)
            if owner is not None:
                owner.reset(0)
            n, done, c0 = 0, False, time.process_time()
            while not done:
                obs, _, term, trunc, _ = env.step(act(obs))
                n, done = n + 1, term or trunc
            rates[name].append(n / (time.process_time() - c0))
    env.close()
    return {k: statistics.median(v) for k, v in rates.items()}


def _median(xs) -> str:
    xs = [x for x in xs if x is not None]
    return f"{statistics.median(xs):.3f}" if xs else "-"


def _misses(rows: list[dict], pick) -> str:
    total = sum(r["goal_steps"] for r in rows)
    if not total:
        return "- / - / -"
    parts = [sum(pick(r)[k] * r["goal_steps"] for r in rows) / total for k in KINDS]
    return " / ".join(f"{p:.2f}" for p in parts)


def print_table(rows: list[dict], rates: dict[str, float], iterations: int) -> None:
    """The study's one table (markdown)."""
    groups = {g: [r for r in rows if r["group"] == g] for g in ("named", "held-out")}
    n = {g: len(v) for g, v in groups.items()}
    head = (f"| row | key F1, named ({n['named']}) | key F1, held-out ({n['held-out']}) | onset F1, named | "
            "onset F1, held-out | misses (no finger / not sent down / pressed short), all | "
            f"key F1 from {START_NOISE} random starts, named / held-out | CPU-s per song (median, max) | "
            "control steps/s, one core |")  # fmt: skip
    print(head)
    print("|" + "---|" * (head.count("|") - 1))

    def line(name: str, pick, noise=None, cpu: str = "", rate: str = "") -> None:
        cells = [_median(pick(r)["f1"] for r in groups[g]) for g in groups]
        cells += [_median(pick(r)["onset_f1"] for r in groups[g]) for g in groups]
        cells.append(_misses(rows, lambda r: pick(r)["misses"]) if "misses" in pick(rows[0]) else "-")
        if noise is None:
            cells.append("-")
        else:
            cells.append(
                " / ".join(_median(np.mean(r["start_noise"][noise]) for r in groups[g]) for g in groups)
            )
        print(f"| {name} | " + " | ".join([*cells, cpu or "-", rate or "-"]) + " |")

    line("zero policy", lambda r: r["zero"], rate=f"{rates['env']:.0f} (env alone)")
    line("IK", lambda r: r["ik"], noise="ik", rate=f"{rates['env + IK']:.0f}")
    line("plan, no lag feed-forward, iteration 0", lambda r: r["plan_no_feedforward"])
    for k in range(iterations + 1):
        line(f"plan, iteration {k}", lambda r, k=k: r["plan"][min(k, len(r["plan"]) - 1)])
    cpu = [r["plan_cpu_s"] for r in rows]
    line("plan, saved (best iteration)", lambda r: r["plan"][r["plan_best"]], noise="plan",
         cpu=f"{statistics.median(cpu):.0f}, {max(cpu):.0f}", rate=f"{rates['env + plan']:.0f}")  # fmt: skip


def run(out: Path, workers: int, iterations: int, n_held_out: int, rate_song: str, repeats: int) -> None:
    from concurrent.futures import ProcessPoolExecutor

    jobs = [(g, s, iterations, str(out)) for g, s in songs(n_held_out)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(song_row, jobs))
    rates = step_rate(rate_song, out / "plans" / rate_song.replace("/", "_"), 550, repeats)
    print_table(rows, rates, iterations)
    held = [s for g, s in songs(n_held_out) if g == "held-out"]
    print(f"\nheld-out segments: {', '.join(held)}")
    (out / "summary.json").write_text(json.dumps({"rows": rows, "rates": rates}, indent=2))
