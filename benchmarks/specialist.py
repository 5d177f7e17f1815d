"""Specialist training throughput on one core: env alone vs DroQ at UTD 1 and at RP1M's update-every-2.

    .venv/bin/python benchmarks/specialist.py [--song robopianist/CMajorScaleTwoHands] [--steps 300]

Every mode runs in this process with ``torch.set_num_threads(1)``; the env-alone row (random actions) is the
baseline measured in the same run, so ``learner share`` = 1 - (env-only time / training time per step) is the
part of a training step spent in sampling + gradient updates + policy inference. The replay is pre-filled with
random-action steps (not timed), so every timed step after it updates like a run past its warm-up.
Published anchors (GPU learner, docs/references.md §5): RoboPianist ~280 env steps/s (5M in ~5 h, UTD 1),
RP1M ~106 env steps/s (8M in 21 h, update every 2 steps).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from pianoverse.rl.droq import DroQConfig  # noqa: E402
from pianoverse.rl.replay import ReplayBuffer  # noqa: E402
from pianoverse.rl.specialist import SpecialistConfig, flatten_obs, init_agent, make_env, obs_dim_of  # noqa: E402


def _steps(env, n: int, act, on_step=None) -> float:
    """Seconds for n env steps with ``act(obs) -> action``; resets are included (as in training)."""
    obs, _ = env.reset(seed=0)
    obs = flatten_obs(obs)
    t0 = time.perf_counter()
    for i in range(n):
        a = act(obs)
        nxt, r, term, trunc, _ = env.step(a)
        nxt = flatten_obs(nxt)
        if on_step is not None:
            on_step(i, obs, a, float(r), nxt, bool(term or trunc))
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
            obs = flatten_obs(obs)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--song", default="robopianist/CMajorScaleTwoHands")
    ap.add_argument("--steps", type=int, default=300, help="timed env steps per mode")
    ap.add_argument("--batch-size", type=int, default=256)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = SpecialistConfig(song=args.song)
    env = make_env(cfg)
    obs_dim, act_dim = obs_dim_of(env.observation_space), int(np.prod(env.action_space.shape))
    rng = np.random.default_rng(0)

    def random_act(_obs):
        return rng.uniform(-1, 1, act_dim).astype(np.float32)

    rows = []
    env_s = _steps(env, args.steps, random_act)
    rows.append(("env alone (random actions)", "-", env_s))

    for label, interval in (("DroQ UTD 1 (RoboPianist)", 1), ("DroQ update every 2 (RP1M)", 2)):
        dcfg = dataclasses.replace(DroQConfig(), batch_size=args.batch_size, update_interval=interval)
        agent = init_agent(dataclasses.replace(cfg, droq=dcfg), obs_dim, act_dim)  # seed 0, as the trainer
        replay = ReplayBuffer(args.steps * 3 + 10, obs_dim, act_dim)

        def store(i, o, a, r, n, end, replay=replay):
            replay.add(o, a, r, n, False, end)

        _steps(env, args.steps, random_act, store)  # untimed pre-fill (the warm-up)
        agent.update(replay.sample(dcfg.batch_size, rng))  # first update pays one-off lazy imports

        def act(o, agent=agent):
            return agent.act(torch.from_numpy(o)[None], deterministic=False)[0].numpy()

        def learn(i, o, a, r, n, end, agent=agent, replay=replay, dcfg=dcfg):
            replay.add(o, a, r, n, False, end)
            if (i + 1) % dcfg.update_interval == 0:
                agent.update(replay.sample(dcfg.batch_size, rng))

        rows.append((label, f"{dcfg.utd_ratio:g}", _steps(env, args.steps, act, learn)))
    env.close()

    table = Table(
        title=f"Specialist throughput, 1 core, {args.song}, {args.steps} steps/mode, batch {args.batch_size}"
    )
    for col in ("mode", "UTD", "env steps/s", "ms/step", "learner share", "published anchor (GPU)"):
        table.add_column(col, justify="right" if col != "mode" else "left")
    anchors = ["-", "~280 steps/s (RoboPianist)", "~106 steps/s (RP1M)"]
    for (label, utd, secs), anchor in zip(rows, anchors, strict=True):
        share = "-" if label.startswith("env") else f"{100 * (1 - env_s / secs):.0f}%"
        table.add_row(label, utd, f"{args.steps / secs:.1f}", f"{1e3 * secs / args.steps:.1f}", share, anchor)
    Console().print(table)
    load = os.getloadavg()[0]
    Console().print(
        f"load average during the run: {load:.1f} on {os.cpu_count()} CPUs (shared machines inflate ms/step)"
    )


if __name__ == "__main__":
    main()
