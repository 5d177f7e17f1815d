"""How much one evaluation episode says: the spread of key F1 over episodes that differ by almost nothing.

The piano env is deterministic: every episode of a deterministic policy is the same one (the reset seed changes
nothing unless ``randomize_hand_positions`` is on), so ``pianoverse eval --episodes N`` repeats one sample N times,
and a specialist's evaluations (one episode each) are one sample too. The simulation is chaotic, though: a change
of the actions far smaller than anything a learner controls moves F1 by several hundredths. Per song, this prints
the deterministic episode's F1, then mean, SD and range over ``--episodes`` episodes under each perturbation:

* **action noise**: the policy's action plus N(0, σ²) per dimension, a new noise seed per episode (σ =
  ``--sigma``, default 0.001 of the normalised action range: 1 % of the residual DroQ's bound of 0.1);
* **hand offset**: robopianist's own ``randomize_hand_positions`` (both hands start shifted along the keys by
  U(-5, 5) cm, one draw per reset seed).

The policy is the IK specialist (``--ik-options``, IKConfig fields as JSON). Read a difference between two
single-episode figures of one song against the SD here; a median over n songs moves by about SD / sqrt(n).

    .venv/bin/python experiments/eval_noise/eval_noise.py --workers 2        # specialists-14
    .venv/bin/python experiments/eval_noise/eval_noise.py --songs seg-e89b9826c040 --ik-options '{"lift_wrong": true}'

The figures are in ``docs/results/eval_noise.md``.
"""

from __future__ import annotations

import argparse
import os
import statistics
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

DEFAULT_SONGS = "specialists-14"  # train-12 + the two robopianist songs (music.selector.SONG_SETS)
MODES = ("none", "action noise", "hand offset")


class NoisyActions:
    """A policy adaptor that adds N(0, sigma^2) to each action of ``inner`` (clipped to the action range)."""

    def __init__(self, inner, sigma: float, seed: int) -> None:
        self.inner, self.sigma, self.rng = inner, sigma, np.random.default_rng(seed)

    def bind_env(self, env) -> None:
        self.inner.bind_env(env)

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)

    def act(self, obs) -> np.ndarray:
        a = self.inner.act(obs)
        return np.clip(a + self.sigma * self.rng.standard_normal(a.shape), -1.0, 1.0).astype(np.float32)


def episode(job: tuple[str, str, int, float, dict]) -> tuple[str, str, float]:
    """One IK episode of ``song`` under perturbation ``mode`` with episode index ``i``: (song, mode, F1)."""
    song, mode, i, sigma, options = job
    from pianoverse.control.policy import IKPolicy
    from pianoverse.eval.rollout import episode_metrics, make_env, run_episode

    env = make_env(song, {"randomize_hand_positions": mode == "hand offset"}, None)
    policy = IKPolicy(options)
    if mode == "action noise":
        policy = NoisyActions(policy, sigma, seed=i)
    policy.bind_env(env.unwrapped)
    trace = run_episode(env, policy, seed=i)
    env.close()
    return song, mode, float(episode_metrics(trace)["f1"])


def spread(xs: list[float]) -> str:
    return f"{statistics.mean(xs):.3f} ± {statistics.stdev(xs):.3f} ({min(xs):.2f}–{max(xs):.2f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--songs", default=DEFAULT_SONGS, help="a song SELECTOR (pianoverse.music.select)")
    ap.add_argument("--episodes", type=int, default=5, help="episodes per song and perturbation (>= 2)")
    ap.add_argument("--sigma", type=float, default=1e-3, help="SD of the action noise, normalised units")
    ap.add_argument("--ik-options", default="{}", help="IKConfig fields as JSON")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from pianoverse.control.ik import options_from_json
    from pianoverse.music.selector import SelectionError, select

    try:
        songs = select(args.songs)
        options = options_from_json(args.ik_options)
    except (SelectionError, ValueError) as e:
        raise SystemExit(f"eval_noise: {e}") from None
    if args.episodes < 2:
        raise SystemExit("eval_noise: --episodes must be at least 2 (an SD needs two episodes)")
    jobs = [(s, "none", 0, args.sigma, options) for s in songs]
    jobs += [(s, m, i, args.sigma, options) for s in songs for m in MODES[1:] for i in range(args.episodes)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(episode, jobs))
    f1: dict[tuple[str, str], list[float]] = defaultdict(list)
    for song, mode, score in results:
        f1[song, mode].append(score)
    print(
        f"IK {options or 'defaults'}; {args.episodes} episodes per perturbation; action noise σ = {args.sigma:g}"
    )
    print("| song | deterministic F1 | action noise: mean ± SD (range) | hand offset: mean ± SD (range) |")
    print("|---|---|---|---|")
    for s in songs:
        print(
            f"| {s} | {f1[s, 'none'][0]:.3f} | {spread(f1[s, 'action noise'])} | {spread(f1[s, 'hand offset'])} |"
        )
    det = [f1[s, "none"][0] for s in songs]
    cells = [f"median {statistics.median(det):.3f}"]
    for m in MODES[1:]:
        means = [statistics.mean(f1[s, m]) for s in songs]
        sds = [statistics.stdev(f1[s, m]) for s in songs]
        cells.append(
            f"median of means {statistics.median(means):.3f}; median SD {statistics.median(sds):.3f}"
        )
    print(f"| **{len(songs)} songs** | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
