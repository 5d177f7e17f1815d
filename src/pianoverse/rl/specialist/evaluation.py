"""Scoring a specialist's policy: one episode's metrics, a run's evaluation protocol, and the grid of hand offsets.

A run's curve is scored by its :class:`Evaluator`, built once from the config: ``eval_episodes`` episodes of the
evaluation env (seeds disjoint from training), or, with ``eval_offsets: N``, the mean over N fixed hand offsets.
The trainer and every study that scores a run's policy the way its curve does use it, so a curve has one
protocol from its first point (:func:`evaluate_start`) to its last.

Why a grid of offsets: robopianist's ``randomize_hand_positions`` draws each start from U(-5, 5) cm, and a
residual's F1 minus its prior's changes from one offset to the next, so a few random draws leave a paired
difference with a wide standard error, and which offsets were drawn can decide its sign. An evenly spaced grid
(``EnvOptions.hand_offset``) is the same for every run, checkpoint and prior, deterministic, and says *where* a
residual gains: near the start it trained from, or across the whole range robopianist randomises over.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from pianoverse.env.factory import ENV_ID
from pianoverse.env.options import offset_grid
from pianoverse.env.rollout import EpisodeStats, Recorder, Transition, rollout
from pianoverse.errors import InputError
from pianoverse.rl.droq import DroQ
from pianoverse.rl.observation import flatten_obs, obs_dim_of
from pianoverse.rl.specialist.config import SpecialistConfig
from pianoverse.rl.specialist.envs import ActionScaler, make_env, offset_env
from pianoverse.rl.specialist.route import PlainRoute, init_agent, route_for

EVAL_SEED_OFFSET = 1_000_003  # eval episodes use seeds disjoint from training episodes
Policy = Callable[[np.ndarray], np.ndarray]  # flat observation -> env action


def key_metrics(infos: list[dict[str, Any]]) -> dict[str, float]:
    """Per-step key precision / recall / F1 of one episode (averaged over timesteps, RoboPianist's metric),
    sustain F1 and note-onset F1.

    The piano env puts :func:`pianoverse.metrics.episode_metrics` into the last step's info; when a caller
    stopped early, the metrics are recomputed from the per-step key data with the same function. Returns {} for
    envs without key-press data (the small gymnasium envs of the tests).
    """
    if not infos:
        return {}
    m = infos[-1].get("episode_metrics")
    if m is None and "goal_keys" in infos[0]:
        from pianoverse.metrics import RolloutRecorder

        rec = RolloutRecorder()
        for info in infos:
            rec.add_info(info)
        m = rec.compute()
    if m is None:
        return {}
    return {k: float(m[k]) for k in ("precision", "recall", "f1", "sustain_f1", "onset_f1") if k in m}


class InfoLog(Recorder):
    """Every step's info of one episode (what :func:`key_metrics` reads)."""

    def __init__(self) -> None:
        self.infos: list[dict[str, Any]] = []

    def on_step(self, step: Transition) -> None:
        self.infos.append(step.info)


def evaluate(policy: Policy, env, episodes: int, seed: int) -> dict[str, float]:
    """Roll out ``policy`` (flat obs -> env action) for ``episodes`` (:func:`pianoverse.env.rollout.rollout`,
    seeds ``seed``, ``seed + 1``, ...); mean return, length, key P/R/F1 and the episode sums of the unweighted
    reward terms the piano env reports, as ``eval_r_*``.

    Why the terms: a return can rise while key F1 falls (a gain in one term, e.g. fewer forearm contacts, while
    fewer keys are pressed), so every evaluation row says which term its return came from.
    """
    rets, lens, mets = [], [], []
    for k in range(episodes):
        stats, log = EpisodeStats(), InfoLog()
        rollout(env, lambda obs: policy(flatten_obs(obs)), seed + k, [stats, log])
        rets.append(stats.total_reward)
        lens.append(stats.steps)
        mets.append(key_metrics(log.infos) | {f"eval_{t}": v for t, v in stats.reward_terms.items()})
    out = {"eval_return": float(np.mean(rets)), "eval_length": float(np.mean(lens))}
    for name in mets[0]:
        out[name] = float(np.mean([m[name] for m in mets]))
    return out


def evaluate_on_offsets(policy: Policy, envs: Sequence[Any]) -> dict[str, float]:
    """:func:`evaluate` once from each env of ``envs`` (one per hand offset, see :func:`offset_env`), averaged
    over them: the grid's mean F1, return and reward terms."""
    rows = [evaluate(policy, env, 1, 0) for env in envs]
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


def agent_policy(agent: DroQ, scale: ActionScaler) -> Policy:
    """The policy a run's evaluations play: the learner's mean action (the averaged actor when there is one),
    scaled to the env's action bounds."""

    def policy(flat: np.ndarray) -> np.ndarray:
        return scale(agent.act(torch.from_numpy(flat)[None], deterministic=True)[0].numpy())

    return policy


class Evaluator:
    """A run's evaluation protocol (see the module docstring); its envs are built at the first call."""

    def __init__(self, cfg: SpecialistConfig, route: PlainRoute | None = None) -> None:
        self.cfg, self.route = cfg, route or route_for(cfg)
        self._envs: list[Any] = []

    @property
    def envs(self) -> list[Any]:
        """The evaluation envs: one per grid offset, or the one evaluation env."""
        if not self._envs:
            cfg = self.cfg
            if cfg.eval_offsets:
                self._envs = [offset_env(cfg, off, evaluation=True) for off in offset_grid(cfg.eval_offsets)]
            else:
                self._envs = [make_env(cfg, evaluation=True, route=self.route)]
        return self._envs

    def __call__(self, policy: Policy) -> dict[str, float]:
        if self.cfg.eval_offsets:
            return evaluate_on_offsets(policy, self.envs)
        return evaluate(policy, self.envs[0], self.cfg.eval_episodes, EVAL_SEED_OFFSET + self.cfg.seed)

    def close(self) -> None:
        for env in self._envs:
            env.close()
        self._envs = []

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def evaluate_start(cfg: SpecialistConfig) -> dict[str, float]:
    """The evaluation a run of ``cfg`` would make before its first step: :func:`init_agent`'s learner (a
    residual run's: its prior, exactly), scored by the run's :class:`Evaluator`."""
    route = route_for(cfg)
    with Evaluator(cfg, route) as evaluator:
        env = evaluator.envs[0]
        obs_dim, act_dim = obs_dim_of(env.observation_space), int(np.prod(env.action_space.shape))
        agent = init_agent(cfg, obs_dim, act_dim, route)
        return evaluator(agent_policy(agent, ActionScaler(env.action_space.low, env.action_space.high)))


def best_score(evaluation: dict[str, Any]) -> float:
    """What best/ keeps the highest of: key-press F1 on the piano, the eval return on other envs."""
    value = evaluation.get("f1", evaluation.get("eval_return"))
    return float("-inf") if value is None else float(value)


# --- a trained specialist against its prior, over the grid -------------------------------------------------


def evaluate_offsets(
    specialist: Any, offsets: list[float], prior: bool = True, config: SpecialistConfig | None = None
) -> list[dict[str, float]]:
    """One deterministic episode per offset from the specialist's *training* env (robopianist's random offset
    off, ``hand_offset`` set), the mean action; with ``prior`` (a residual specialist) also its prior alone.
    ``config``: the specialist's config with changes (another song); default its own.
    Rows: ``offset``, ``policy`` ("specialist" / "prior") and :func:`evaluate`'s metrics."""
    cfg = config or specialist.config
    if cfg.env_id != ENV_ID:
        raise InputError(f"hand offsets exist only in the piano env ({ENV_ID}), not {cfg.env_id}")
    residual = getattr(specialist, "residual", None)
    if prior and residual is None:
        raise InputError("prior=True needs a residual specialist; a plain specialist has no prior")
    actor = residual if residual is not None else specialist  # a residual's env wraps its prior
    rows: list[dict[str, float]] = []
    for off in offsets:
        env = offset_env(cfg, off)
        try:
            policies = {"specialist": lambda o: actor.act(o, deterministic=True)}
            if prior:
                zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
                policies["prior"] = lambda o, z=zero: z
            for name, policy in policies.items():
                rows.append({"offset": float(off), "policy": name, **evaluate(policy, env, 1, 0)})
        finally:
            env.close()
    return rows


def summarise(rows: list[dict[str, float]], key: str = "f1") -> dict[str, float]:
    """Mean and median of ``key`` per policy over the grid; with a prior, the paired difference (mean, its
    standard error over offsets) and on how many offsets the specialist is above its prior."""
    by = {p: {r["offset"]: r[key] for r in rows if r["policy"] == p} for p in ("specialist", "prior")}
    spec = list(by["specialist"].values())
    out = {"offsets": float(len(spec)), "specialist_mean": statistics.fmean(spec)}
    out["specialist_median"] = statistics.median(spec)
    if by["prior"]:
        diffs = [by["specialist"][o] - by["prior"][o] for o in by["specialist"]]
        out["prior_mean"] = statistics.fmean(by["prior"].values())
        out["prior_median"] = statistics.median(by["prior"].values())
        out["diff_mean"] = statistics.fmean(diffs)
        out["diff_se"] = statistics.stdev(diffs) / len(diffs) ** 0.5 if len(diffs) > 1 else float("nan")
        out["above_prior"] = float(sum(d > 0 for d in diffs))
    return out
