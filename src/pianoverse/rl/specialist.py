"""One DroQ specialist per song: config, the train / evaluate / checkpoint / resume loop, save and load.

A run directory holds::

    config.json          the SpecialistConfig (loadable as a recipe)
    model.safetensors    actor + critics, with the observation/action sizes in the header metadata
    curve.json/.csv      steps -> training return, eval return, eval key P/R/F1
    metrics.json         final metrics, written last, with ``status``: "finished" (all ``steps`` done) or
                         "stopped" (``max_wall_time_s`` ran out; ``--resume`` continues it). Only a finished
                         run counts as done (:func:`is_finished`) unless the caller accepts stopped ones.
    checkpoints/         step_<n>/{state.pt, replay.npz} + LATEST, written atomically at episode ends
    best/                config.json + model.safetensors of the evaluation that scored highest so far (key F1;
                         the eval return on envs without keys), a specialist directory of its own; its model
                         header's "evaluation" is that curve row (``keep_best``; :func:`best_evaluation`)

Exact resume: checkpoints are taken only at episode boundaries and every episode resets the env with a seed
derived from (run seed, episode index), so the state of a run at a checkpoint is its networks, optimisers,
temperature, replay buffer, torch and numpy RNG states and counters, all of which are saved. Evaluation uses
the mean action on a separate env and touches neither RNG, so a resumed CPU run reproduces an uninterrupted one
bit for bit.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pianoverse import config
from pianoverse.atomic import atomic_write_json, atomic_write_text
from pianoverse.config import apply_overrides, from_dict, parse_overrides, read_mapping
from pianoverse.env.factory import ENV_ID
from pianoverse.env.options import offset_grid
from pianoverse.rl.droq import DroQ, DroQConfig
from pianoverse.rl.observation import OBS_KEYS, flatten_obs, obs_dim_of  # noqa: F401 (re-exported)
from pianoverse.rl.replay import ReplayBuffer
from pianoverse.rl.residual import (
    ResidualConfig,
    ResidualEnv,
    ResidualSpecialist,
    check_prior_version,
    make_prior,
    resumed_prior,
    warmup_action,
    zero_residual_start,
)

RP1M_STEPS = 8_000_000  # [RP1M-paper Table 4]
EVAL_INTERVAL = 10_000  # [RP-paper Table 3: eval every 10k steps, 1 episode, mean action]
EVAL_SEED_OFFSET = 1_000_003  # eval episodes use seeds disjoint from training episodes
CHECKPOINT_DIR, LATEST = "checkpoints", "LATEST"
BEST_DIR = "best"
METRICS_FILE = "metrics.json"
FINISHED, STOPPED = "finished", "stopped"


class ConfigError(config.ConfigError):
    """A recipe / config.json that does not match :class:`SpecialistConfig` (message names file and field)."""


@dataclass
class SpecialistConfig:
    """Everything one specialist run needs; a recipe YAML, config.json and CLI flags set these fields."""

    song: str = ""  # segment id, "robopianist/<Piece>" or a .mid path; "" for envs without a task
    env_id: str = ENV_ID
    env: dict[str, Any] = field(
        default_factory=dict
    )  # pianoverse.env.make options (EnvOptions fields); keyword arguments of gymnasium.make for other ids
    steps: int = RP1M_STEPS
    seed: int = 0
    droq: DroQConfig = field(default_factory=DroQConfig)
    eval_interval: int = EVAL_INTERVAL
    eval_episodes: int = 1
    # Env options that differ in the evaluation env, over `env`. The env is deterministic and chaotic: one
    # episode is one sample (F1 SD 0.02-0.07 per song, benchmarks/eval_noise.py), so e.g.
    # {randomize_hand_positions: true} with eval_episodes 5 averages robopianist's own starting offsets.
    # {} = the papers' protocol: one deterministic episode.
    eval_env: dict[str, Any] = field(default_factory=dict)
    # N > 0: each evaluation is the mean over N fixed hand offsets evenly over robopianist's +-5 cm (one
    # deterministic episode each, EnvOptions.hand_offset), instead of `eval_episodes` seeds: every run and
    # checkpoint is scored on the same starts (pianoverse.rl.offset_eval says why). 0 = off.
    eval_offsets: int = 0
    checkpoint_interval: int = 100_000  # a checkpoint at the first episode end after this many steps
    keep_checkpoints: int = 1
    max_wall_time_s: float = (
        0.0  # > 0: checkpoint and stop at the first episode end after this many s (per call)
    )
    torch_threads: int = 1
    # The piano env reports the song's end as `terminated`, but dm_control gives that step discount 1 and
    # robopianist-rl bootstraps through it (it is a time limit, not an absorbing failure). True = do the same.
    # Must be False when `terminated` means failure (env option wrong_press_termination, most gymnasium envs).
    bootstrap_terminal: bool = True
    # Residual DroQ (pianoverse.rl.residual): action = clip(prior + scale * residual). None = plain DroQ.
    residual: ResidualConfig | None = None
    # best/: also keep the weights of the best evaluation. F1 moves by +-0.1 between evaluations of one run, so
    # the final weights are often not the best a run reached; a dataset's expert can use best/ instead.
    keep_best: bool = True

    def env_options(self, evaluation: bool = False) -> dict[str, Any]:
        """The env's options (``env``), with ``eval_env`` over them for the evaluation env."""
        return {**self.env, **self.eval_env} if evaluation else dict(self.env)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["droq"]["hidden_dims"] = list(self.droq.hidden_dims)
        if self.residual is None:
            del d["residual"]  # a plain run's config.json stays what it was before residuals existed
        return d


def config_from_dict(data: dict[str, Any], source: str = "config") -> SpecialistConfig:
    """Build a config from a (nested) mapping; unknown or mistyped fields raise ConfigError naming ``source``."""
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}: expected a mapping of SpecialistConfig fields, got {type(data).__name__}"
        )
    cfg = from_dict(SpecialistConfig, data, source, error=ConfigError)
    if cfg.steps < 1 or cfg.eval_interval < 1 or cfg.checkpoint_interval < 1:
        raise ConfigError(f"{source}: steps, eval_interval and checkpoint_interval must be >= 1")
    if cfg.env_id == ENV_ID:  # both option sets now, not at the first evaluation thousands of steps later
        from pianoverse.env.options import EnvOptions

        for name, evaluation in (("env", False), ("eval_env", True)):
            try:
                EnvOptions.from_dict(cfg.env_options(evaluation))
            except (TypeError, ValueError) as e:
                raise ConfigError(f"{source}: {name}: {e}") from None
    if cfg.eval_offsets < 0:
        raise ConfigError(f"{source}: eval_offsets must be >= 0, got {cfg.eval_offsets}")
    if cfg.eval_offsets and cfg.env_id != ENV_ID:
        raise ConfigError(f"{source}: eval_offsets needs the piano env ({ENV_ID}), not {cfg.env_id}")
    if cfg.eval_offsets and cfg.env_options(evaluation=True).get("randomize_hand_positions"):
        raise ConfigError(f"{source}: eval_offsets sets each evaluation start; drop randomize_hand_positions")
    if cfg.bootstrap_terminal and cfg.env.get("wrong_press_termination"):
        raise ConfigError(
            f"{source}: wrong_press_termination makes `terminated` a failure; set bootstrap_terminal: false"
        )
    return cfg


def load_recipe(path: str | Path | None, sets: Sequence[str] = (), **overrides: Any) -> SpecialistConfig:
    """Read a YAML recipe (or config.json; None: the defaults), then apply ``sets``, LeRobot-style field flags
    (``--residual.scale=0.03``, ``--droq.batch_size=256``), then the non-None top-level ``overrides`` (the
    commands' named flags: song, steps, seed). Any problem raises ConfigError naming the file and the flag."""
    if path is None:
        data, source = SpecialistConfig().to_dict(), "the default config"
    else:
        data, source = read_mapping(Path(path), "recipe file", ConfigError), str(path)
    if sets:
        source = f"{source} with {' '.join(sets)}"
        data = apply_overrides(data, parse_overrides(sets, ConfigError), source, ConfigError)
    data.update({k: v for k, v in overrides.items() if v is not None})
    return config_from_dict(data, source)


# --- env helpers --------------------------------------------------------------------------------------------


def make_env(cfg: SpecialistConfig, evaluation: bool = False):
    """The piano env through :func:`pianoverse.env.make` (``cfg.env`` = its options); any other gymnasium id
    through ``gymnasium.make(env_id, **env)`` (tests use small classic-control envs). ``evaluation``: the
    evaluation env, ``cfg.env`` updated by ``cfg.eval_env``. A residual run's env is wrapped in
    :class:`ResidualEnv`: its actions are residuals around the prior's.
    """
    import gymnasium as gym

    from pianoverse.env import ENV_ID, make

    options = cfg.env_options(evaluation)
    if cfg.env_id == ENV_ID:
        env = make(cfg.song, options=options, render_mode="rgb_array")
    else:
        kwargs = dict(options)
        if cfg.song:
            kwargs["task"] = cfg.song
        env = gym.make(cfg.env_id, **kwargs)
    if cfg.residual is not None:
        prior = make_prior(cfg.residual, int(np.prod(env.action_space.shape)), env, options)
        env = ResidualEnv(env, prior, cfg.residual.scale, cfg.residual.penalty)
    return env


def episode_seed(seed: int, episode: int) -> int:
    """A distinct, reproducible reset seed per training episode (what makes resume exact)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


class ActionScaler:
    """Maps the actor's [-1, 1] output onto the env's Box bounds (identity for the piano env)."""

    def __init__(self, low: np.ndarray, high: np.ndarray) -> None:
        self.low, self.high = np.asarray(low, np.float32), np.asarray(high, np.float32)

    def __call__(self, a: np.ndarray) -> np.ndarray:
        return self.low + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (self.high - self.low)


# --- evaluation ---------------------------------------------------------------------------------------------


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


def reward_term_sums(infos: list[dict[str, Any]]) -> dict[str, float]:
    """Episode sums of the unweighted reward terms the piano env reports (``info["r_ot"]``, ...) as ``eval_r_*``.

    Why: a return can rise while key F1 falls (docs/references.md §8: a residual's gain can be the forearm-contact
    term alone), so every evaluation row says which term its return came from.
    """
    sums: dict[str, float] = {}
    for info in infos:
        for k, v in info.items():
            if k.startswith("r_"):
                sums[f"eval_{k}"] = sums.get(f"eval_{k}", 0.0) + float(v)
    return sums


def evaluate(policy: Callable[[np.ndarray], np.ndarray], env, episodes: int, seed: int) -> dict[str, float]:
    """Roll out ``policy`` (flat obs -> env action) for ``episodes``; mean return, length, key P/R/F1 and the
    episode sums of the reward terms (:func:`reward_term_sums`)."""
    rets, lens, mets = [], [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        infos, ret, done = [], 0.0, False
        while not done:
            obs, r, term, trunc, info = env.step(policy(flatten_obs(obs)))
            ret += float(r)
            infos.append(info)
            done = term or trunc
        rets.append(ret)
        lens.append(len(infos))
        mets.append(key_metrics(infos) | reward_term_sums(infos))
    out = {"eval_return": float(np.mean(rets)), "eval_length": float(np.mean(lens))}
    for name in mets[0]:
        out[name] = float(np.mean([m[name] for m in mets]))
    return out


def evaluate_on_offsets(policy: Callable[[np.ndarray], np.ndarray], envs: Sequence[Any]) -> dict[str, float]:
    """:func:`evaluate` once from each env of ``envs`` (one per hand offset, see :func:`offset_env`), averaged
    over them: the grid's mean F1, return and reward terms."""
    rows = [evaluate(policy, env, 1, 0) for env in envs]
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


def offset_env(cfg: SpecialistConfig, offset: float, evaluation: bool = False):
    """The run's env (``evaluation``: its evaluation env) started from the fixed hand offset ``offset`` (m),
    robopianist's random offset off: what the offset grid plays (``eval_offsets``, ``rl.offset_eval``)."""
    options = {**cfg.env_options(evaluation), "randomize_hand_positions": False, "hand_offset": float(offset)}
    return make_env(dataclasses.replace(cfg, env=options, eval_env={}))


# --- files --------------------------------------------------------------------------------------------------


def _write_curve(out: Path, curve: list[dict[str, float]]) -> None:
    atomic_write_json(out / "curve.json", curve)
    cols: list[str] = []
    for row in curve:
        cols += [c for c in row if c not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows(curve)
    atomic_write_text(out / "curve.csv", buf.getvalue())


def save_model(
    out: Path, agent: DroQ, low: np.ndarray, high: np.ndarray, evaluation: dict[str, Any] | None = None
) -> None:
    """model.safetensors: actor.* and critic.* tensors; sizes, action bounds (and ``evaluation``) in the header.

    The header carries the evaluation so that best/ names its step in the same atomic write as its weights.
    """
    from safetensors.torch import save_file

    # the actor a deterministic policy uses (the averaged one when droq.policy_average_rate > 0): what was evaluated
    tensors = {f"actor.{k}": v.contiguous() for k, v in agent.policy_actor.state_dict().items()}
    tensors |= {f"critic.{k}": v.contiguous() for k, v in agent.critic.state_dict().items()}
    tensors["log_alpha"] = agent.log_alpha.detach().clone().reshape(1)
    meta = {
        "format": "pianoverse-droq-specialist/1",
        "obs_dim": str(agent.obs_dim),
        "action_dim": str(agent.act_dim),
        "action_low": json.dumps([float(x) for x in low]),
        "action_high": json.dumps([float(x) for x in high]),
    }
    if evaluation is not None:
        meta["evaluation"] = json.dumps(evaluation)
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".model.safetensors.")
    os.close(fd)
    save_file(tensors, tmp, metadata=meta)
    os.chmod(tmp, 0o644)
    os.replace(tmp, out / "model.safetensors")


def best_score(evaluation: dict[str, Any]) -> float:
    """What best/ keeps the highest of: key-press F1 on the piano, the eval return on other envs."""
    value = evaluation.get("f1", evaluation.get("eval_return"))
    return float("-inf") if value is None else float(value)


def best_evaluation(path: str | Path) -> dict[str, Any] | None:
    """The curve row a best/ directory (or any run's model) was saved at; None if it has none or no model."""
    from safetensors import safe_open

    model = Path(path) / "model.safetensors"
    if not model.is_file():
        return None
    with safe_open(str(model), framework="pt") as f:
        raw = (f.metadata() or {}).get("evaluation")
    return None if raw is None else json.loads(raw)


def _save_best(out: Path, cfg: SpecialistConfig, agent: DroQ, space, evaluation: dict[str, Any]) -> None:
    best = out / BEST_DIR
    best.mkdir(exist_ok=True)
    atomic_write_json(best / "config.json", cfg.to_dict())
    save_model(best, agent, space.low, space.high, evaluation)


def latest_checkpoint(out: Path) -> Path | None:
    marker = out / CHECKPOINT_DIR / LATEST
    if not marker.is_file():
        return None
    ckpt = out / CHECKPOINT_DIR / marker.read_text().strip()
    return ckpt if (ckpt / "state.pt").is_file() else None


def _save_checkpoint(out: Path, state: dict[str, Any], replay: ReplayBuffer, keep: int) -> Path:
    """Write checkpoints/step_<n> via a temp dir + os.replace, then point LATEST at it, then prune."""
    root = out / CHECKPOINT_DIR
    root.mkdir(parents=True, exist_ok=True)
    name = f"step_{state['step']:010d}"
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{name}."))
    torch.save(state, tmp / "state.pt")
    np.savez(tmp / "replay.npz", **replay.state_dict())
    final = root / name
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    atomic_write_text(root / LATEST, name + "\n")
    done = sorted(p for p in root.glob("step_*") if p.is_dir())
    for old in done[: max(len(done) - max(keep, 1), 0)]:
        shutil.rmtree(old, ignore_errors=True)
    return final


# --- training -----------------------------------------------------------------------------------------------


@dataclass
class TrainResult:
    out: Path
    step: int
    metrics: dict[str, Any]


def run_status(out: str | Path) -> str | None:
    """ "finished", "stopped" (by ``max_wall_time_s``) or None (no metrics.json: never ended, or still running).

    A metrics.json written before the field existed says it through ``stop_reason``.
    """
    path = Path(out) / METRICS_FILE
    if not path.is_file():
        return None
    m = json.loads(path.read_text())
    return m.get("status") or (STOPPED if m.get("stop_reason") == "max_wall_time_s" else FINISHED)


def is_finished(out: str | Path) -> bool:
    """True only for a run that did all its steps (a wall-time-stopped run is not finished)."""
    return run_status(out) == FINISHED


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
    if cfg.residual is not None:  # config.json names the exact prior (full options, behaviour version)
        saved = _saved_residual(out) if ckpt is not None else None
        cfg = dataclasses.replace(cfg, residual=resumed_prior(cfg.residual, saved))
    if resume and (out / "metrics.json").exists():
        # A finished run: resume means "make sure it is done", unless more steps were asked for.
        done = json.loads((out / "metrics.json").read_text())
        if done.get("step", 0) >= cfg.steps:
            return TrainResult(out, done["step"], done)
    if not resume and latest_checkpoint(out) is not None:
        raise FileExistsError(f"{out} already holds a run (checkpoints/); pass --resume or use another --out")

    env = make_env(cfg)
    obs_dim, act_dim = obs_dim_of(env.observation_space), int(np.prod(env.action_space.shape))
    scale = ActionScaler(env.action_space.low, env.action_space.high)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    agent = DroQ(obs_dim, act_dim, cfg.droq)
    if cfg.residual is not None:  # residual DroQ: the deterministic policy starts as the prior, exactly
        zero_residual_start(agent)
    # np.zeros pages are only committed when written, so a 1M buffer costs memory as it fills.
    replay = ReplayBuffer(cfg.droq.replay_size, obs_dim, act_dim, cfg.droq.obs_dtype)
    step, episode, wall_before = 0, 0, 0.0
    curve: list[dict[str, float]] = []
    pending_returns: list[float] = []
    last_ckpt_step = 0
    last_eval: dict[str, float] = {}

    if ckpt is not None:
        st = torch.load(ckpt / "state.pt", weights_only=True)
        old = config_from_dict(st["config"], str(ckpt / "state.pt")).to_dict()  # fields added since: defaults
        for key in ("droq", "env_id", "env", "song", "seed", "residual"):
            if old.get(key) != cfg.to_dict().get(key):
                raise ConfigError(f"{ckpt}: cannot resume, '{key}' differs from the checkpoint's config")
        agent.load_training_state(st["agent"])
        with np.load(ckpt / "replay.npz") as z:
            replay.load_state_dict({k: z[k] for k in z.files})
        torch.set_rng_state(st["torch_rng"])
        rng.bit_generator.state = st["numpy_rng"]
        step, episode, wall_before = st["step"], st["episode"], st["wall_s"]
        curve, pending_returns, last_eval = st["curve"], st["pending_returns"], st["last_eval"]
        last_ckpt_step = step
    atomic_write_json(out / "config.json", cfg.to_dict())

    # On resume, best/ may hold an evaluation made after the checkpoint; the replayed run repeats it exactly.
    best = best_evaluation(out / BEST_DIR) if ckpt is not None else None
    eval_env = None
    eval_envs: list[Any] = []
    t0 = time.monotonic()
    start_step = step
    target = cfg.steps if stop_after_steps is None else min(cfg.steps, stop_after_steps)
    bar = _Progress(cfg.steps, step, enabled=progress, song=cfg.song or cfg.env_id)

    def policy(flat: np.ndarray) -> np.ndarray:
        a = agent.act(torch.from_numpy(flat)[None], deterministic=True)[0].numpy()
        return scale(a)

    stop_reason = "steps"
    with bar:
        while step < target:
            obs, _ = env.reset(seed=episode_seed(cfg.seed, episode))
            obs = flatten_obs(obs)
            ep_ret, done = 0.0, False
            while not done:
                if step < cfg.droq.warmup_steps:
                    a = warmup_action(cfg.residual, act_dim, rng)
                else:
                    a = agent.act(torch.from_numpy(obs)[None], deterministic=False)[0].numpy()
                next_obs, r, term, trunc, _info = env.step(scale(a))
                next_obs = flatten_obs(next_obs)
                step += 1
                done = bool(term or trunc) or step >= cfg.steps
                replay.add(obs, a, float(r), next_obs, bool(term) and not cfg.bootstrap_terminal, done)
                obs, ep_ret = next_obs, ep_ret + float(r)
                if step >= cfg.droq.warmup_steps and step % cfg.droq.update_interval == 0:
                    for _ in range(cfg.droq.updates_per_interval):
                        agent.update(replay.sample(cfg.droq.batch_size, rng))
                if step % cfg.eval_interval == 0 or step == cfg.steps:
                    if cfg.eval_offsets:
                        eval_envs = eval_envs or [
                            offset_env(cfg, off, evaluation=True) for off in offset_grid(cfg.eval_offsets)
                        ]
                        last_eval = evaluate_on_offsets(policy, eval_envs)
                    else:
                        eval_env = eval_env or make_env(cfg, evaluation=True)
                        last_eval = evaluate(policy, eval_env, cfg.eval_episodes, EVAL_SEED_OFFSET + cfg.seed)
                    row = {"step": step, "train_return": _mean(pending_returns), **last_eval}
                    row |= {"temperature": agent.alpha.item(), "wall_s": wall_before + time.monotonic() - t0}
                    curve.append(row)
                    if cfg.keep_best and (best is None or best_score(row) > best_score(best)):
                        best = row
                        _save_best(out, cfg, agent, env.action_space, row)
                    pending_returns = []
                    _write_curve(out, curve)
                    bar.log(row)
                bar.update(
                    step, ep_ret, last_eval.get("f1"), (step - start_step) / (time.monotonic() - t0 + 1e-9)
                )
            episode += 1
            pending_returns.append(ep_ret)
            wall = wall_before + time.monotonic() - t0
            # The limit is per invocation, so `--resume` of a wall-time-stopped run gets a fresh budget.
            out_of_time = cfg.max_wall_time_s > 0 and time.monotonic() - t0 >= cfg.max_wall_time_s
            if out_of_time:
                stop_reason = "max_wall_time_s"
            if step - last_ckpt_step >= cfg.checkpoint_interval or step >= target or out_of_time:
                state = {
                    "config": cfg.to_dict(),
                    "agent": agent.training_state(),
                    "torch_rng": torch.get_rng_state(),
                    "numpy_rng": rng.bit_generator.state,
                    "step": step,
                    "episode": episode,
                    "wall_s": wall,
                    "curve": curve,
                    "pending_returns": pending_returns,
                    "last_eval": last_eval,
                }
                _save_checkpoint(out, state, replay, cfg.keep_checkpoints)
                save_model(out, agent, env.action_space.low, env.action_space.high)
                last_ckpt_step = step
            if out_of_time:
                break
    env.close()
    for e in [eval_env, *eval_envs]:
        if e is not None:
            e.close()

    metrics = {
        "song": cfg.song,
        "step": step,
        "episodes": episode,
        "wall_s": wall_before + time.monotonic() - t0,
        "steps_per_s": (step - start_step) / max(time.monotonic() - t0, 1e-9),
        "stop_reason": stop_reason,
        "status": FINISHED if step >= cfg.steps else STOPPED,
        **last_eval,
    }
    if step >= cfg.steps or stop_reason == "max_wall_time_s":
        atomic_write_json(out / "metrics.json", metrics)
    return TrainResult(out, step, metrics)


def _mean(xs: list[float]) -> float | None:
    return float(np.mean(xs)) if xs else None  # None, not NaN: curve.json stays strict JSON


class _Progress:
    """A rich progress bar with steps/s, last episode return and last eval F1 (no-op when disabled)."""

    def __init__(self, total: int, done: int, enabled: bool, song: str) -> None:
        self.enabled = enabled
        if not enabled:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.p = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn(
                "{task.fields[sps]:>6.1f} steps/s  return {task.fields[ret]:>8.2f}  F1 {task.fields[f1]}"
            ),
            TimeRemainingColumn(),
            refresh_per_second=2,
        )
        self.task = self.p.add_task(song, total=total, completed=done, sps=0.0, ret=0.0, f1="-")
        self._last = 0.0

    def __enter__(self) -> _Progress:
        if self.enabled:
            self.p.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.p.__exit__(*exc)

    def log(self, row: dict[str, float]) -> None:
        """One line per evaluation (shown above the bar; the only output when stdout is not a terminal)."""
        if self.enabled:
            self.p.console.print(
                " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items())
            )

    def update(self, step: int, ret: float, f1: float | None, sps: float) -> None:
        if not self.enabled or time.monotonic() - self._last < 0.5:
            return
        self._last = time.monotonic()
        self.p.update(self.task, completed=step, sps=sps, ret=ret, f1="-" if f1 is None else f"{f1:.3f}")


# --- loading a trained specialist ---------------------------------------------------------------------------


class Specialist:
    """A trained specialist's actor: ``act(obs)`` maps one (or a batch of) env observation(s) to env actions."""

    def __init__(
        self, config: SpecialistConfig, actor: torch.nn.Module, low: np.ndarray, high: np.ndarray
    ) -> None:
        self.config, self.actor = config, actor.eval()
        self.scale = ActionScaler(low, high)
        self.obs_dim, self.action_dim = actor.trunk[0].in_features, actor.mean.out_features

    @torch.no_grad()
    def act(self, obs: Any, deterministic: bool = True, rng: np.random.Generator | None = None) -> np.ndarray:
        """Mean action (``deterministic``) or a sample; ``rng`` makes sampling reproducible per rollout."""
        flat = flatten_obs(obs)
        single = flat.ndim == 1
        x = torch.from_numpy(np.atleast_2d(flat))
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has {x.shape[-1]} dims, this specialist expects {self.obs_dim}")
        if deterministic:
            a = self.actor.mode(x)
        elif rng is None:
            a = self.actor.sample(x)[0]
        else:
            h = self.actor.trunk(x)
            std = self.actor.log_std(h).clamp(self.actor.log_std_min, self.actor.log_std_max).exp()
            noise = torch.from_numpy(rng.standard_normal(std.shape).astype(np.float32))
            a = torch.tanh(self.actor.mean(h) + std * noise)
        a = self.scale(a.numpy())
        return a[0] if single else a


def load_specialist(path: str | Path) -> Specialist | ResidualSpecialist:
    """Load ``config.json`` + ``model.safetensors`` from a specialist directory (a residual one with its prior)."""
    from safetensors import safe_open

    from pianoverse.rl.droq import Actor

    path = Path(path)
    for name in ("config.json", "model.safetensors"):
        if not (path / name).is_file():
            raise FileNotFoundError(f"{path}: not a specialist directory (missing {name})")
    try:
        cfg = config_from_dict(json.loads((path / "config.json").read_text()), str(path / "config.json"))
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path / 'config.json'}: invalid JSON: {e}") from None
    with safe_open(str(path / "model.safetensors"), framework="pt") as f:
        meta = f.metadata() or {}
        if meta.get("format") != "pianoverse-droq-specialist/1":
            raise ValueError(
                f"{path / 'model.safetensors'}: not a pianoverse DroQ specialist (format={meta.get('format')})"
            )
        actor_sd = {k[len("actor.") :]: f.get_tensor(k) for k in f.keys() if k.startswith("actor.")}
    actor = Actor(int(meta["obs_dim"]), int(meta["action_dim"]), cfg.droq)
    actor.load_state_dict(actor_sd)
    sp = Specialist(
        cfg, actor, np.array(json.loads(meta["action_low"])), np.array(json.loads(meta["action_high"]))
    )
    if cfg.residual is not None:  # the actor is a residual: put it back on top of the prior the config names
        check_prior_version(cfg.residual, str(path / "config.json"))
        return ResidualSpecialist(
            sp, make_prior(cfg.residual, sp.action_dim, env_options=cfg.env), cfg.residual.scale
        )
    return sp


def _saved_residual(out: Path) -> dict[str, Any] | None:
    """The residual block of the config.json a run in ``out`` wrote (None if there is none)."""
    path = out / "config.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text()).get("residual")


def song_dirname(song: str) -> str:
    """A filesystem-safe subdirectory name for a song id ("robopianist/X" -> "robopianist__X")."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in song.replace("/", "__"))
    return safe.strip(".") or "song"


def train_song_task(task: dict[str, Any]) -> dict[str, Any]:
    """Picklable per-song job for :func:`pianoverse.runners.run_tasks`: resumes if a checkpoint exists."""
    torch.set_num_threads(1)
    cfg = config_from_dict(task["config"], f"train-many config for {task['config'].get('song')!r}")
    out = Path(task["out"])
    res = train(cfg, out, resume=latest_checkpoint(out) is not None, progress=False)
    return res.metrics


# --- many songs ---------------------------------------------------------------------------------------------

MANIFEST = "manifest.json"


def _read_manifest(out: Path) -> dict[str, Any]:
    path = out / MANIFEST
    if not path.exists():
        return {"songs": {}}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ConfigError(
            f"{path}: corrupt manifest ({e}); move it away to rebuild it from the song dirs"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("songs"), dict):
        raise ConfigError(f"{path}: not a train-many manifest (no 'songs' mapping)")
    return data


def train_many(
    songs: list[str],
    cfg: SpecialistConfig,
    out: str | Path,
    workers: int = 1,
    backend: str = "local",
    retries: int = 1,
    address: str | None = None,
    fn: Callable[[dict[str, Any]], Any] = train_song_task,
    progress: bool = True,
    accept_stopped: bool = False,
) -> dict[str, Any]:
    """Train one specialist per song into ``out/<song_dirname>``, recording each outcome in ``manifest.json``.

    Songs whose run is finished (:func:`is_finished`) are skipped; unfinished ones -- including runs stopped by
    ``max_wall_time_s`` -- resume from their checkpoint, unless ``accept_stopped``: then a stopped run counts as
    done too (status "stopped" in the manifest). A failing song is retried ``retries`` times, then marked ``failed`` with its error; the
    others go on. Returns the manifest.
    """
    from pianoverse.runners import run_tasks

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = _read_manifest(out)
    entries: dict[str, Any] = manifest["songs"]
    todo = []
    for song in dict.fromkeys(songs):  # de-duplicate, keep order
        d = out / song_dirname(song)
        status = run_status(d)
        if status == FINISHED or (status == STOPPED and accept_stopped):
            prev = entries.get(song, {})
            entries[song] = {
                **prev,
                "dir": d.name,
                "status": "done" if status == FINISHED else STOPPED,
                "metrics": json.loads((d / METRICS_FILE).read_text()),
            }
            continue
        song_cfg = dataclasses.replace(cfg, song=song)
        entries[song] = {
            "dir": d.name,
            "status": "pending",
            "attempts": entries.get(song, {}).get("attempts", 0),
        }
        todo.append({"song": song, "out": str(d), "config": song_cfg.to_dict()})
    atomic_write_json(out / MANIFEST, manifest)

    from rich.progress import Progress

    with Progress(disable=not progress) as bar:
        task = bar.add_task(f"{len(todo)} songs ({len(songs) - len(todo)} already done)", total=len(todo))

        def on_attempt_failed(res) -> None:
            e = entries[res.item["song"]]
            e.update(status="retrying", attempts=e.get("attempts", 0) + 1, error=res.error)
            atomic_write_json(out / MANIFEST, manifest)

        def on_result(res) -> None:
            e = entries[res.item["song"]]
            e["attempts"] = e.get("attempts", 0) + 1
            if res.ok:
                finished = (res.value or {}).get("status", FINISHED) == FINISHED
                e.update(status="done" if finished else STOPPED, metrics=res.value)
                e.pop("error", None)
            else:
                e.update(status="failed", error=res.error)
            atomic_write_json(out / MANIFEST, manifest)
            bar.advance(task)

        run_tasks(
            fn,
            todo,
            workers=workers,
            backend=backend,
            retries=retries,
            address=address,
            on_result=on_result,
            on_attempt_failed=on_attempt_failed,
        )
    return manifest
