"""Control steps per second of the piano env against plain robopianist and raw MuJoCo, in the same run.

Same song, same physics flags (RP1M options), same action sequence for all three:

(a) raw ``mujoco.mj_step`` x substeps on our env's model and data: the simulator's limit;
(b) plain robopianist ``PianoWithShadowHands`` in a dm_control composer env, with its own reward
    (key press, sustain, energy, forearm) and its own observables;
(c) ``pianoverse/Piano-v0``: OT fingering + the full RP1M reward + the 1144-d observation + gym info.

Then the cost of one OT assignment (distance matrix + ``linear_sum_assignment`` + reward) by number of keys.

    .venv/bin/python benchmarks/env.py [--task robopianist/TwinkleTwinkleRousseau] [--repeats 3]

Goal: (c) >= 0.9 x (b).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402


def _make_plain(task: str, options):
    from mujoco_utils import composer_utils
    from robopianist.suite.tasks.piano_with_shadow_hands import PianoWithShadowHands

    from pianoverse.env import songs

    midi = songs.resolve(task).midi.stretch(options.stretch)
    plain = PianoWithShadowHands(
        midi=midi,
        n_steps_lookahead=options.n_steps_lookahead,
        trim_silence=options.trim_silence,
        disable_fingering_reward=True,
        gravity_compensation=options.gravity_compensation,
        change_color_on_activation=options.change_color_on_activation,
        primitive_fingertip_collisions=options.primitive_fingertip_collisions,
        reduced_action_space=options.reduced_action_space,
    )
    return composer_utils.Environment(
        task=plain,
        random_state=0,
        strip_singleton_obs_buffer_dim=True,
        recompile_physics=False,
        legacy_step=True,
    )


def _time_raw(env, env_actions: np.ndarray) -> float:
    import mujoco

    env.reset(seed=0)
    model, data = env.physics.model.ptr, env.physics.data.ptr
    n_sub = int(round(env.options.control_timestep / env.options.physics_timestep))
    start = time.perf_counter()
    for a in env_actions:
        data.ctrl[: len(a) - 1] = a[:-1]
        for _ in range(n_sub):
            mujoco.mj_step(model, data)
    return len(env_actions) / (time.perf_counter() - start)


def _time_plain(plain, env_actions: np.ndarray) -> float:
    plain.reset()
    start = time.perf_counter()
    n = 0
    for a in env_actions:
        ts = plain.step(a)
        n += 1
        if ts.last():
            break
    return n / (time.perf_counter() - start)


def _time_ours(env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    n = 0
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        n += 1
        if term or trunc:
            break
    return n / (time.perf_counter() - start)


def _time_ot(n_keys: int, reps: int = 3000) -> tuple[float, float]:
    from scipy.optimize import linear_sum_assignment

    from pianoverse.fingering import ot

    rng = np.random.default_rng(n_keys)
    tips = rng.uniform([-0.1, -0.6, 0.05], [0.1, 0.6, 0.15], size=(reps, 10, 3))
    keys = rng.uniform([-0.1, -0.6, 0.05], [0.1, 0.6, 0.1], size=(reps, n_keys, 3))
    ids = np.arange(n_keys)
    start = time.perf_counter()
    for i in range(reps):
        ot.ot_reward(ot.assign(tips[i], keys[i], ids))
    full = (time.perf_counter() - start) / reps * 1e6
    cost = np.linalg.norm(tips[:, :, None] - keys[:, None], axis=-1)
    start = time.perf_counter()
    for i in range(reps):
        linear_sum_assignment(cost[i])
    lsa = (time.perf_counter() - start) / reps * 1e6
    return full, lsa


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="robopianist/TwinkleTwinkleRousseau")
    parser.add_argument(
        "--repeats", type=int, default=3, help="interleaved runs per variant; the best is kept"
    )
    args = parser.parse_args()

    from rich.console import Console
    from rich.table import Table

    from pianoverse.env.gym_env import PianoEnv

    env = PianoEnv(task=args.task, seed=0)
    n = env.max_episode_steps
    actions = np.random.default_rng(0).uniform(-1, 1, size=(n, env.action_space.shape[0])).astype(np.float32)
    env_actions = np.array([env.to_dm_action(a) for a in actions])
    plain = _make_plain(args.task, env.options)

    best = {"raw": 0.0, "plain": 0.0, "ours": 0.0}
    for _ in range(args.repeats):  # interleaved, so background load hits all three alike
        best["raw"] = max(best["raw"], _time_raw(env, env_actions))
        best["plain"] = max(best["plain"], _time_plain(plain, env_actions))
        best["ours"] = max(best["ours"], _time_ours(env, actions))

    table = Table(title=f"control steps/s, {args.task}, {n} steps, best of {args.repeats}")
    for col in ("variant", "steps/s", "x plain robopianist", "x raw mj_step"):
        table.add_column(col, justify="right" if col != "variant" else "left")
    labels = {
        "raw": "(a) raw mujoco.mj_step x10",
        "plain": "(b) plain robopianist (own reward)",
        "ours": "(c) pianoverse/Piano-v0 (OT + RP1M reward + 1144-d obs)",
    }
    for k, label in labels.items():
        table.add_row(
            label, f"{best[k]:.0f}", f"{best[k] / best['plain']:.2f}", f"{best[k] / best['raw']:.2f}"
        )
    console = Console()
    console.print(table)

    ot_table = Table(title="OT fingering per assignment (10 fingertips x k keys)")
    for col in ("keys k", "assign + reward (us)", "linear_sum_assignment only (us)"):
        ot_table.add_column(col, justify="right")
    for k in (1, 2, 4, 6, 10):
        full, lsa = _time_ot(k)
        ot_table.add_row(str(k), f"{full:.1f}", f"{lsa:.1f}")
    console.print(ot_table)
    ratio = best["ours"] / best["plain"]
    console.print(
        f"goal ours >= 0.9 x plain robopianist: {'met' if ratio >= 0.9 else 'NOT met'} ({ratio:.2f})"
    )


if __name__ == "__main__":
    main()
