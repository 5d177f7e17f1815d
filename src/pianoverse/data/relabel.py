"""RP1M++ relabelling: DAgger with a freshly initialised BC student per song (OmniPianist; docs/references.md).

Per song, round ``r = 0, 1, ...``: the current student rolls out (``episodes_per_round`` episodes, its own
actions executed, with seeded Gaussian action noise and the env's seeded start), the song's specialist labels
every visited state with its mean action, and those episodes (``label_source = "relabel"``: student states,
expert actions) are stored. If the student's mean return reached ``stop_return_fraction`` of the expert's, or
``rounds`` rounds are done, stop; otherwise train the student on the union (the expert rollouts if ``train_on_expert``, plus every relabelled round so far) and go on.

Why: RP1M's 500 rollouts per song are nearly identical; the student's mistakes visit states the expert never
does, so the union covers more of the state space. Resumable and deterministic like the rest of the build: each
episode is a shard, each trained student a checkpoint, every seed derived from (relabel.seed, song, round, k), apart from the expert rollouts' seeds.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from pianoverse.atomic import atomic_write_bytes
from pianoverse.data import features as F
from pianoverse.data.episodes import (
    Expert,
    ShardMeta,
    derive_seed,
    load_shard,
    run_episode,
    save_shard,
    song_key,
)
from pianoverse.data.spec import BuildSpec, StudentSpec

# Tags the student rollouts' seeds: SeedSequence ignores trailing zero words, so (seed, song, r, 0) would equal
# the expert rollout seed (seed, song, r) and give the student the very start and noise of expert rollout r.
RELABEL_STREAM = 0x5E1AB
_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "gelu": nn.GELU, "tanh": nn.Tanh}
# Input normalisation: a dimension whose training-set std is below this floor (a key never pressed, a goal
# row never lit) is centred but not scaled, so a value the student never saw cannot be amplified beyond 1/floor.
_STD_FLOOR = 1e-3


class Student(nn.Module):
    """BC MLP: normalised flat observation -> tanh action in [-1, 1] (RP1M's BC baseline: LayerNorm + ELU)."""

    def __init__(self, cfg: StudentSpec, obs_dim: int, act_dim: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim
        for h in cfg.hidden_dims:
            layers += [nn.Linear(width, h)]
            if cfg.layer_norm:
                layers += [nn.LayerNorm(h)]
            layers += [_ACTIVATIONS[cfg.activation]()]
            width = h
        layers += [nn.Linear(width, act_dim), nn.Tanh()]
        self.net = nn.Sequential(*layers)
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net((obs - self.obs_mean) / self.obs_std)

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self(torch.from_numpy(flat_obs(obs))[None])[0].numpy()


def flat_obs(obs: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate(
        [np.asarray(obs["agent_pos"], np.float32), np.asarray(obs["environment_state"], np.float32)]
    )


def new_student(cfg: StudentSpec, seed: int) -> Student:
    torch.manual_seed(seed)
    return Student(
        cfg,
        F.dataset_features()[F.STATE]["shape"][0] + F.dataset_features()[F.ENV_STATE]["shape"][0],
        F.dataset_features()[F.ACTION]["shape"][0],
    )


def input_scale(std: np.ndarray) -> np.ndarray:
    """The student's per-dimension divisor: the std, or 1 where the dimension (nearly) never moved in training."""
    return np.where(std < _STD_FLOOR, 1.0, std).astype(np.float32)


def train_student(
    student: Student, obs: np.ndarray, actions: np.ndarray, cfg: StudentSpec, seed: int
) -> float:
    """``train_steps`` Adam steps of MSE on (obs, expert action); returns the mean loss of the last 10% steps."""
    student.obs_mean.copy_(torch.from_numpy(obs.mean(0)))
    student.obs_std.copy_(torch.from_numpy(input_scale(obs.std(0))))
    opt = torch.optim.Adam(student.net.parameters(), lr=cfg.lr)
    rng = np.random.default_rng(seed)
    x_all, y_all = torch.from_numpy(obs), torch.from_numpy(actions)
    losses = []
    student.train()
    for _ in range(cfg.train_steps):
        idx = torch.from_numpy(rng.integers(0, len(obs), min(cfg.batch_size, len(obs))))
        loss = nn.functional.mse_loss(student(x_all[idx]), y_all[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    student.eval()
    tail = losses[-max(1, len(losses) // 10) :]
    return float(np.mean(tail))


def _save_student(path: Path, student: Student, loss: float) -> None:
    buf = io.BytesIO()
    torch.save({"state_dict": student.state_dict(), "train_loss": loss}, buf)
    atomic_write_bytes(path, buf.getvalue())


def _load_student(path: Path, cfg: StudentSpec) -> tuple[Student, float]:
    st = torch.load(path, weights_only=True)
    student = new_student(cfg, 0)
    student.load_state_dict(st["state_dict"])
    return student.eval(), float(st["train_loss"])


def _training_set(paths: list[Path]) -> tuple[np.ndarray, np.ndarray]:
    obs, act = [], []
    for p in paths:
        arrays, _ = load_shard(p)
        obs.append(np.concatenate([arrays[F.STATE], arrays[F.ENV_STATE]], axis=1))
        act.append(arrays[F.ACTION])
    return np.concatenate(obs).astype(np.float32), np.concatenate(act).astype(np.float32)


def _policy(student: Student):
    """The student as a build Policy (deterministic: its rollouts differ by the action noise and the start)."""
    return lambda obs, _rng: student.act(obs)


def relabel_noise(spec: BuildSpec) -> float:
    """Std of the Gaussian noise on the student's executed actions: ``relabel.action_noise``, else the expert
    rollouts' ``rollouts.action_noise``. The student is deterministic, so without noise (or a randomised start)
    the rollouts of one round would be copies of each other."""
    rl = spec.relabel
    return spec.rollouts.action_noise if rl.action_noise is None else rl.action_noise


def return_threshold(expert_return: float, fraction: float) -> float:
    """``fraction`` x expert return, measured from below also when the return is negative."""
    return expert_return - (1.0 - fraction) * abs(expert_return)


def relabel_song(
    spec: BuildSpec, song: str, sdir: Path, env: Any, expert: Expert, expert_return: float
) -> dict[str, Any]:
    """Run (or resume) the DAgger rounds of one song; returns the per-round summary for song.json."""
    rl = spec.relabel
    base = (rl.seed, song_key(song))
    frac = rl.stop_return_fraction
    threshold = return_threshold(expert_return, frac) if frac is not None else float("inf")
    student = new_student(rl.student, derive_seed(*base, 0xC0FFEE))
    noise = relabel_noise(spec)
    rounds: list[dict[str, Any]] = []
    stop_reason = "rounds"
    for r in range(rl.rounds):
        ckpt = sdir / "students" / f"r{r:02d}.pt"
        loss = float("nan")
        if r > 0:
            if ckpt.is_file():
                student, loss = _load_student(ckpt, rl.student)
            else:
                paths = sorted((sdir / "expert").glob("ep-*.npz")) if rl.train_on_expert else []
                paths += [
                    p for q in range(r) for p in sorted((sdir / "relabel" / f"r{q:02d}").glob("ep-*.npz"))
                ]
                obs, act = _training_set(paths)
                loss = train_student(student, obs, act, rl.student, derive_seed(*base, r, 0x7A1))
                _save_student(ckpt, student, loss)
        returns, f1s = [], []
        for k in range(rl.episodes_per_round):
            path = sdir / "relabel" / f"r{r:02d}" / f"ep-{k:05d}.npz"
            if path.is_file():
                m = load_shard(path)[1].metrics
            else:
                seed = derive_seed(*base, RELABEL_STREAM, r, k)
                arrays, m = run_episode(env, _policy(student), seed, noise, label=expert.label)
                meta = ShardMeta(
                    song_id=song,
                    specialist_id=expert.specialist_id,
                    label_source="relabel",
                    relabel_round=r,
                    rollout_index=k,
                    rollout_seed=seed,
                    action_noise=noise,
                    metrics=m,
                )
                save_shard(path, arrays, meta)
            returns.append(m["return"])
            f1s.append(m.get("f1", float("nan")))
        mean_ret = float(np.mean(returns))
        rounds.append(
            {
                "round": r,
                "episodes": len(returns),
                "student_return": mean_ret,
                "return_fraction": mean_ret / expert_return if expert_return else float("nan"),
                "student_f1": float(np.nanmean(f1s)),
                "train_loss": loss,
            }
        )
        if mean_ret >= threshold:
            stop_reason = "student_return"
            break
    return {
        "rounds": rounds,
        "stop_reason": stop_reason,
        "episodes": sum(x["episodes"] for x in rounds),
        "expert_return": expert_return,
        "threshold": threshold if frac is not None else None,
    }
