"""DAgger with a trained LeRobot policy as the student and the IK specialist as the labeller.

A policy trained on its experts' states drifts into states no expert visited, where it has no labels. Each round
here:

1. the policy plays ``episodes`` episodes of every song (its own actions executed), with episode seeds from 1000
   up, apart from the evaluation's 0, 1, ...;
2. the IK specialist labels every visited state (:class:`pianoverse.control.IKController`, fed each episode in
   order, as the dataset card's DAgger labeller is), with the options of the dataset's own IK expert (its build
   record), so the labels are the actions of the expert the policy imitates; a dataset built by plan experts is
   labelled by the plan expert of each song (:func:`pianoverse.control.plan.policy.plan_labeller`, planned with
   the card's options);
3. the policy is fine-tuned ``steps`` optimiser steps on batches of half training-dataset windows, half
   relabelled windows (every round so far), with its config's optimiser settings, advancing its EMA of the
   weights as ``lerobot-train`` does.

With ``workers`` > 1 the round's episodes are played in that many spawned processes (one torch thread each), each
loading the round's starting weights from their saved dir and keeping its envs and labellers for the whole run; the
episodes, their seeds and their order are those of the serial loop, so the relabelled data are the same.

Each round's weights are saved as a LeRobot ``pretrained_model`` dir (the source checkpoint's processors and
configs copied beside them) through :func:`pianoverse.atomic.atomic_dir`, so a finished round is always whole.
A rerun with the same start weights and settings reuses the finished run (``run.json`` records them); an
interrupted run, or one from other weights or settings, starts again from round 0. Used by ``pianoverse demo``
(its ``dagger`` block); ``episodes=0`` is the control, the same fine-tuning without relabelled data.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pianoverse.atomic import atomic_dir, atomic_write_json
from pianoverse.env import layout
from pianoverse.env.rollout import Recorder, rollout
from pianoverse.errors import InputError

Batch = dict[str, torch.Tensor]
ROLLOUT_SEED = 1000  # first episode seed of the student's rollouts; the evaluation seeds episodes 0, 1, ...
RUN_KEY = "run.json"  # in the output dir: the start weights and settings the rounds there were made from


def training_windows(root: Path, horizon: int, n_obs: int, cache_dir: Path, n: int | None = None) -> Batch:
    """``n`` evenly spaced training windows (all when None) of a LeRobot dataset: the observation window, the action
    chunk and its padding mask, exactly as the training loader builds them."""
    from pianoverse.data.loader import WindowedFrames
    from pianoverse.policies.common import ACTION_KEY, OBS_KEYS

    deltas = {k: list(range(1 - n_obs, 1)) for k in OBS_KEYS} | {ACTION_KEY: list(range(horizon))}
    frames = WindowedFrames(
        root, delta_indices=deltas, keys=[*OBS_KEYS, ACTION_KEY], cache_dir=cache_dir, return_task=False
    )
    count = len(frames) if n is None else min(n, len(frames))
    idx = np.linspace(0, len(frames) - 1, count).astype(int)
    batch = frames.get_batch(idx.tolist())
    return {k: v for k, v in batch.items() if k in (*OBS_KEYS, ACTION_KEY, f"{ACTION_KEY}_is_pad")}


def labeller_options(dataset: Path) -> dict[str, Any]:
    """The IKConfig options of ``dataset``'s own IK expert (its build record's card), so the student's states are
    labelled as the expert it imitates acts; ``{}`` (the defaults) when its experts were not the IK."""
    from pianoverse.data.build_record import read_build_record, record_ik_options

    return record_ik_options(read_build_record(dataset))


def labeller_plan(dataset: Path) -> dict[str, Any] | None:
    """The PlanConfig options of ``dataset``'s plan expert (its card's ``specialists.plan``); None when its experts
    were not plan experts."""
    from pianoverse.data.build_record import read_build_record

    record = read_build_record(dataset) or {}
    plan = ((record.get("spec") or {}).get("specialists") or {}).get("plan")
    return dict(plan) if isinstance(plan, dict) else None


def labelled_env(
    song: str, max_steps: int, options: dict[str, Any] | None = None, plan: dict[str, Any] | None = None
) -> tuple[Any, Any]:
    """The env of ``song`` and its labeller: the IK (IKConfig ``options``) or, with ``plan`` (PlanConfig options),
    the song's plan expert; built once per song and reused for every episode of every round."""
    from pianoverse.control import IKController
    from pianoverse.eval.rollout import make_env

    env = make_env(song, {}, max_steps)
    if plan is not None:
        from pianoverse.control.plan.policy import plan_labeller

        return env, plan_labeller(song, plan, env)
    return env, IKController.from_env(env.unwrapped, options)


class LabelledStates(Recorder):
    """The states one episode visits and the labeller's action for each (asked before the env steps)."""

    def __init__(self, labeller: Any) -> None:
        self.labeller = labeller
        self.states: list[np.ndarray] = []
        self.envs: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []

    def on_act(self, obs: Any, action: Any) -> None:
        self.states.append(obs[layout.AGENT_POS.key])
        self.envs.append(obs[layout.ENVIRONMENT_STATE.key])
        self.labels.append(self.labeller.act(obs))

    def arrays(self) -> tuple[np.ndarray, ...]:
        return tuple(np.asarray(x, dtype=np.float32) for x in (self.states, self.envs, self.labels))


def relabelled_episode(adapter: Any, env: Any, labeller: Any, seed: int) -> tuple[np.ndarray, ...]:
    """The policy plays one episode of ``env`` (:func:`pianoverse.env.rollout.rollout`); returns its states
    (T, 76), (T, 1068) and the labeller's labels (T, 39)."""
    adapter.reset(seed)
    labeller.reset(seed)
    recorder = LabelledStates(labeller)
    rollout(env, adapter.act, seed, [recorder])
    return recorder.arrays()


# In a rollout worker: its envs and labellers by song, its adapter and the dir of that adapter's weights.
_WORKER: dict[str, Any] = {}


def _worker_episode(
    checkpoint: str, song: str, max_steps: int, options: dict[str, Any], seed: int, plan: dict | None = None
) -> tuple[np.ndarray, ...]:
    """One relabelled episode in a rollout worker: the policy saved at ``checkpoint`` plays ``song``."""
    from pianoverse.eval.policy import load_lerobot

    envs = _WORKER.setdefault("envs", {})
    if song not in envs:
        envs[song] = labelled_env(song, max_steps, options, plan)
    if _WORKER.get("checkpoint") != checkpoint:
        _WORKER["adapter"], _WORKER["checkpoint"] = load_lerobot(Path(checkpoint)), checkpoint
    env, labeller = envs[song]
    return relabelled_episode(_WORKER["adapter"], env, labeller, seed)


def episode_windows(episode: tuple[np.ndarray, ...], n_obs: int, horizon: int) -> Batch:
    """Training windows of one episode, padded as LeRobot pads: the first frame repeats before the start, the last
    action after the end (marked in ``action_is_pad``)."""
    states, envs, labels = episode
    n = len(states)
    t = np.arange(n)[:, None]
    obs_idx = np.clip(t + np.arange(1 - n_obs, 1)[None], 0, n - 1)
    act_idx = t + np.arange(horizon)[None]
    return {
        layout.AGENT_POS.lerobot_key: torch.from_numpy(states[obs_idx]),
        layout.ENVIRONMENT_STATE.lerobot_key: torch.from_numpy(envs[obs_idx]),
        "action": torch.from_numpy(labels[np.minimum(act_idx, n - 1)]),
        "action_is_pad": torch.from_numpy(act_idx >= n),
    }


def concat(parts: Sequence[Batch]) -> Batch:
    return {k: torch.cat([p[k] for p in parts]) for k in parts[0]}


def rows(batch: Batch, idx: torch.Tensor) -> Batch:
    return {k: v[idx] for k, v in batch.items()}


def optimizer_for(policy: Any) -> torch.optim.Optimizer:
    """AdamW with the policy config's optimiser settings (what ``lerobot-train`` builds from its preset)."""
    cfg = policy.config
    return torch.optim.AdamW(
        policy.parameters(),
        lr=cfg.optimizer_lr,
        betas=cfg.optimizer_betas,
        eps=cfg.optimizer_eps,
        weight_decay=cfg.optimizer_weight_decay,
    )


def fine_tune(adapter: Any, base: Batch, new: Batch | None, steps: int, batch_size: int, opt) -> float:
    """``steps`` optimiser steps on half dataset, half relabelled windows (dataset windows only without ``new``);
    returns the last loss."""
    policy = adapter.policy
    policy.train()
    loss = torch.zeros(())
    for _ in range(steps):
        if new is None:
            batch = rows(base, torch.randint(0, len(base["action"]), (batch_size,)))
        else:
            half = batch_size // 2
            batch = concat(
                [
                    rows(base, torch.randint(0, len(base["action"]), (batch_size - half,))),
                    rows(new, torch.randint(0, len(new["action"]), (half,))),
                ]
            )
        loss, _ = policy.forward(adapter.preprocessor(batch))
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), policy.config.optimizer_grad_clip_norm)
        opt.step()
        policy.update()  # the EMA of the weights, which inference uses
    policy.eval()
    return float(loss.detach())


def save_policy(adapter: Any, source: Path, out: Path) -> None:
    """The fine-tuned weights with the source checkpoint's processors and configs, written whole or not at all."""
    with atomic_dir(out) as tmp:
        adapter.policy.save_pretrained(tmp)
        for f in source.iterdir():
            if f.is_file() and not (tmp / f.name).exists():
                shutil.copy(f, tmp / f.name)


def round_dir(out: Path, r: int) -> Path:
    return out / f"round{r}"


def run_key(policy_dir: Path, **settings: Any) -> dict[str, Any]:
    """What a finished run was made from: the start weights' hash and the round settings."""
    digest = hashlib.sha256((policy_dir / "model.safetensors").read_bytes()).hexdigest()
    return {"start_weights_sha256": digest, **settings}


def finished(out: Path, rounds: int, key: dict[str, Any]) -> bool:
    """True when ``out`` holds the last round of a run made from the same start weights and settings."""
    marker = out / RUN_KEY
    return (
        (round_dir(out, rounds - 1) / "model.safetensors").is_file()
        and marker.is_file()
        and json.loads(marker.read_text()) == key
    )


def run_rounds(
    policy_dir: Path,
    dataset: Path,
    songs: Sequence[str],
    out: Path,
    rounds: int,
    steps: int = 500,
    episodes: int = 2,
    batch_size: int = 64,
    max_steps: int = 200,
    seed: int = 0,
    on_round: Callable[[int, dict[str, Any], Path], None] | None = None,
    workers: int = 1,
) -> Path:
    """``rounds`` DAgger rounds from the checkpoint ``policy_dir``; returns the last round's checkpoint dir.

    ``episodes=0`` fine-tunes on the dataset alone (the control). ``on_round(r, stats, checkpoint)`` is called after
    each round (progress, per-round evaluation). ``workers`` > 1 plays each round's episodes in that many processes
    (the same episodes as one).
    """
    from pianoverse.eval.policy import load_lerobot

    if rounds < 1:
        raise InputError(f"DAgger needs rounds >= 1, got {rounds}")
    last = round_dir(out, rounds - 1)
    options, plan = labeller_options(dataset), labeller_plan(dataset)
    key = run_key(
        policy_dir, songs=list(songs), rounds=rounds, steps=steps, episodes=episodes, batch_size=batch_size,
        max_steps=max_steps, seed=seed, labeller=options if plan is None else {"plan": plan},
    )  # fmt: skip
    if finished(out, rounds, key):
        return last
    (out / RUN_KEY).unlink(missing_ok=True)  # rounds from other weights or settings are redone
    adapter = load_lerobot(policy_dir)
    cfg = adapter.policy.config
    base = training_windows(dataset, cfg.horizon, cfg.n_obs_steps, out / "frame_cache")
    opt = optimizer_for(adapter.policy)
    relabelled: list[Batch] = []
    jobs = [(song, k) for song in songs for k in range(episodes)]  # one round's episodes, in their order
    pool = rollout_pool(workers, len(jobs))
    envs = (
        {song: labelled_env(song, max_steps, options, plan) for song in songs}
        if jobs and pool is None
        else {}
    )
    try:
        for r in range(rounds):
            adapter.policy.eval()
            seeds = [ROLLOUT_SEED + 100 * r + k for _, k in jobs]
            if pool is None:
                played = [
                    relabelled_episode(adapter, *envs[song], seed)
                    for (song, _), seed in zip(jobs, seeds, strict=True)
                ]
            else:
                start = str(policy_dir if r == 0 else round_dir(out, r - 1))  # the weights this round plays
                futures = [
                    pool.submit(_worker_episode, start, song, max_steps, options, seed, plan)
                    for (song, _), seed in zip(jobs, seeds, strict=True)
                ]
                played = [f.result() for f in futures]
            relabelled += [episode_windows(e, cfg.n_obs_steps, cfg.horizon) for e in played]
            new = concat(relabelled) if relabelled else None
            # The fine-tuning's draws (batches, flow noise and times) come from the run's seed and the round, not
            # from wherever the rollouts left torch's generator (an episode's reset seeds it), so they are the same
            # whether the episodes were played here or in workers.
            torch.manual_seed(int(np.random.SeedSequence([seed, r]).generate_state(1)[0]))
            loss = fine_tune(adapter, base, new, steps, batch_size, opt)
            save_policy(adapter, policy_dir, round_dir(out, r))
            if on_round is not None:
                stats = {"relabelled_frames": 0 if new is None else len(new["action"]), "loss": loss}
                on_round(r, stats, round_dir(out, r))
    finally:
        for env, _ in envs.values():
            env.close()
        if pool is not None:
            pool.shutdown()
    atomic_write_json(out / RUN_KEY, key)
    return last


def rollout_pool(workers: int, jobs: int) -> Any:
    """A pool of ``min(workers, jobs)`` spawned one-thread processes for the rounds' episodes; None for one."""
    from pianoverse.runners import spawn_pool

    n = min(workers, jobs)
    return spawn_pool(n) if n > 1 else None
