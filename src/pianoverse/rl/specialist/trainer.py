"""The specialist's training loop, CleanRL style: set up, then act / store / update / evaluate / checkpoint.

Exact resume: checkpoints are taken only at episode boundaries and every episode resets the env with a seed
derived from (run seed, episode index), so the state of a run at a checkpoint is its networks, optimisers,
temperature, replay buffer, torch and numpy RNG states and counters, all of which are saved. Evaluation uses
the mean action on separate envs and touches neither RNG, so a resumed CPU run reproduces an uninterrupted one
bit for bit. Plain and residual DroQ differ only in their route (:mod:`pianoverse.rl.specialist.route`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pianoverse.atomic import atomic_write_json
from pianoverse.env.rollout import Rollout
from pianoverse.errors import InputError
from pianoverse.rl.observation import flatten_obs, obs_dim_of
from pianoverse.rl.replay import ReplayBuffer
from pianoverse.rl.specialist.checkpoint import (
    BEST_DIR,
    CONFIG_FILE,
    FINISHED,
    METRICS_FILE,
    STOPPED,
    RunState,
    best_evaluation,
    latest_checkpoint,
    restore_checkpoint,
    run_metrics,
    save_best,
    save_checkpoint,
    save_model,
    write_curve,
)
from pianoverse.rl.specialist.config import SpecialistConfig
from pianoverse.rl.specialist.envs import ActionScaler, episode_seed, make_env
from pianoverse.rl.specialist.evaluation import Evaluator, agent_policy, best_score
from pianoverse.rl.specialist.progress import ProgressBar
from pianoverse.rl.specialist.route import init_agent, route_for


class RunExists(InputError, FileExistsError):
    """``out`` already holds a run and the caller did not ask to resume it."""


@dataclass
class TrainResult:
    out: Path
    step: int
    metrics: dict[str, Any]


def train(
    cfg: SpecialistConfig,
    out: str | Path,
    resume: bool = False,
    progress: bool = True,
    stop_after_steps: int | None = None,
) -> TrainResult:
    """Train one specialist into ``out``; ``resume`` continues from its last checkpoint.

    ``stop_after_steps`` ends the process-local loop early at the first episode end after that many steps
    (it is how tests and wall-time limits simulate a killed run); the result is then not marked done.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(cfg.torch_threads, 1))
    ckpt = latest_checkpoint(out) if resume else None
    done = run_metrics(out) if resume else None
    if done is not None and done.get("step", 0) >= cfg.steps:  # resume of a finished run: it is done
        return TrainResult(out, done["step"], done)
    if not resume and latest_checkpoint(out) is not None:
        raise RunExists(f"{out} already holds a run (checkpoints/); pass --resume or use another --out")

    run = _Run(cfg, out, ckpt, progress)
    target = cfg.steps if stop_after_steps is None else min(cfg.steps, stop_after_steps)
    stop_reason = "steps"
    with run.bar:
        while run.state.step < target:
            ep_ret = run.play_episode()
            st = run.state
            st.episode += 1
            st.pending_returns.append(ep_ret)
            # The limit is per invocation, so `--resume` of a wall-time-stopped run gets a fresh budget.
            out_of_time = cfg.max_wall_time_s > 0 and run.elapsed() >= cfg.max_wall_time_s
            if out_of_time:
                stop_reason = "max_wall_time_s"
            if st.step - st.last_ckpt_step >= cfg.checkpoint_interval or st.step >= target or out_of_time:
                run.checkpoint()
            if out_of_time:
                break
    return run.finish(stop_reason)


class _Run:
    """One call of :func:`train`: the env, the learner, its replay and RNG, the evaluator and the run's state."""

    def __init__(self, cfg: SpecialistConfig, out: Path, ckpt: Path | None, progress: bool) -> None:
        self.cfg, self.out = cfg, out
        self.route = route_for(cfg)
        self.env = make_env(cfg, route=self.route)
        space = self.env.action_space
        obs_dim, self.act_dim = obs_dim_of(self.env.observation_space), int(np.prod(space.shape))
        self.scale = ActionScaler(space.low, space.high)
        self.agent = init_agent(cfg, obs_dim, self.act_dim, self.route)
        self.rng = np.random.default_rng(cfg.seed)
        # np.zeros pages are only committed when written, so a 1M buffer costs memory as it fills.
        self.replay = ReplayBuffer(cfg.droq.replay_size, obs_dim, self.act_dim, cfg.droq.obs_dtype)
        self.state = RunState()
        if ckpt is not None:
            self.state = restore_checkpoint(ckpt, cfg, self.agent, self.replay, self.rng)
        atomic_write_json(out / CONFIG_FILE, cfg.to_dict())
        # On resume, best/ may hold an evaluation made after the checkpoint; the replayed run repeats it exactly.
        self.best = best_evaluation(out / BEST_DIR) if ckpt is not None else None
        self.evaluator = Evaluator(cfg, self.route)
        self.policy = agent_policy(self.agent, self.scale)
        self.bar = ProgressBar(cfg.steps, self.state.step, enabled=progress, song=cfg.song or cfg.env_id)
        self.t0, self.start_step = time.monotonic(), self.state.step

    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def play_episode(self) -> float:
        """One training episode: act (warm-up actions first), store, update, evaluate on schedule; its return.

        The episode is a :class:`pianoverse.env.rollout.Rollout` stepped here, since updates and evaluations
        run between its steps and the run's step budget can end it early."""
        cfg, st, droq = self.cfg, self.state, self.cfg.droq
        run = Rollout(self.env)
        obs = flatten_obs(run.reset(episode_seed(cfg.seed, st.episode)))
        ep_ret, done = 0.0, False
        while not done:
            if st.step < droq.warmup_steps:
                a = self.route.warmup_action(self.act_dim, self.rng)
            else:
                a = self.agent.act(torch.from_numpy(obs)[None], deterministic=False)[0].numpy()
            moved = run.step(self.scale(a))
            next_obs, r = flatten_obs(moved.next_obs), moved.reward
            st.step += 1
            done = moved.done or st.step >= cfg.steps
            self.replay.add(obs, a, float(r), next_obs, moved.terminated and not cfg.bootstrap_terminal, done)
            obs, ep_ret = next_obs, ep_ret + float(r)
            if st.step >= droq.warmup_steps and st.step % droq.update_interval == 0:
                for _ in range(droq.updates_per_interval):
                    self.agent.update(self.replay.sample(droq.batch_size, self.rng))
            if st.step % cfg.eval_interval == 0 or st.step == cfg.steps:
                self.evaluate()
            sps = (st.step - self.start_step) / (self.elapsed() + 1e-9)
            self.bar.update(st.step, ep_ret, st.last_eval.get("f1"), sps)
        return ep_ret

    def evaluate(self) -> None:
        """One point of the curve: the evaluator's scores, the training returns since the last point, best/."""
        st = self.state
        st.last_eval = self.evaluator(self.policy)
        row = {"step": st.step, "train_return": _mean(st.pending_returns), **st.last_eval}
        row |= {"temperature": self.agent.alpha.item(), "wall_s": st.wall_s + self.elapsed()}
        st.curve.append(row)
        if self.cfg.keep_best and (self.best is None or best_score(row) > best_score(self.best)):
            self.best = row
            save_best(self.out, self.cfg, self.agent, self.env.action_space, row)
        st.pending_returns = []
        write_curve(self.out, st.curve)
        self.bar.log(row)

    def checkpoint(self) -> None:
        """A checkpoint (at an episode end) and the model of the weights it holds."""
        saved = RunState(**{**vars(self.state), "wall_s": self.state.wall_s + self.elapsed()})
        save_checkpoint(self.out, self.cfg, self.agent, self.replay, self.rng, saved)
        space = self.env.action_space
        save_model(self.out, self.agent, space.low, space.high)
        self.state.last_ckpt_step = self.state.step

    def finish(self, stop_reason: str) -> TrainResult:
        """Close the envs; write metrics.json when the run is done or was stopped by its wall-time limit."""
        self.env.close()
        self.evaluator.close()
        st, elapsed = self.state, self.elapsed()
        metrics = {
            "song": self.cfg.song,
            "step": st.step,
            "episodes": st.episode,
            "wall_s": st.wall_s + elapsed,
            "steps_per_s": (st.step - self.start_step) / max(elapsed, 1e-9),
            "stop_reason": stop_reason,
            "status": FINISHED if st.step >= self.cfg.steps else STOPPED,
            **st.last_eval,
        }
        if st.step >= self.cfg.steps or stop_reason == "max_wall_time_s":
            atomic_write_json(self.out / METRICS_FILE, metrics)
        return TrainResult(self.out, st.step, metrics)


def _mean(xs: list[float]) -> float | None:
    return float(np.mean(xs)) if xs else None  # None, not NaN: curve.json stays strict JSON
