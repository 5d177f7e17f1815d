"""A trained specialist from its directory (config.json + model.safetensors): the actor, as its route plays it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pianoverse.config import ConfigError
from pianoverse.errors import InputError
from pianoverse.rl.observation import flatten_obs
from pianoverse.rl.residual import ResidualSpecialist
from pianoverse.rl.specialist.checkpoint import CONFIG_FILE, MODEL_FILE, MODEL_FORMAT, model_header
from pianoverse.rl.specialist.config import SpecialistConfig, config_from_dict
from pianoverse.rl.specialist.envs import ActionScaler
from pianoverse.rl.specialist.route import route_for


class NotASpecialist(InputError, FileNotFoundError):
    """A directory that does not hold a pianoverse DroQ specialist (a missing file, another model format)."""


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
    """Load ``config.json`` + ``model.safetensors`` from a specialist directory; the actor is returned as the
    run's route plays it (a residual one on top of the prior its config names)."""
    from safetensors import safe_open

    from pianoverse.rl.droq import Actor

    path = Path(path)
    for name in (CONFIG_FILE, MODEL_FILE):
        if not (path / name).is_file():
            raise NotASpecialist(f"{path}: not a specialist directory (missing {name})")
    try:
        cfg = config_from_dict(json.loads((path / CONFIG_FILE).read_text()), str(path / CONFIG_FILE))
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path / CONFIG_FILE}: invalid JSON: {e}") from None
    meta = model_header(path / MODEL_FILE)
    if meta.get("format") != MODEL_FORMAT:
        raise NotASpecialist(
            f"{path / MODEL_FILE}: not a pianoverse DroQ specialist (format={meta.get('format')})"
        )
    with safe_open(str(path / MODEL_FILE), framework="pt") as f:
        actor_sd = {k[len("actor.") :]: f.get_tensor(k) for k in f.keys() if k.startswith("actor.")}
    actor = Actor(int(meta["obs_dim"]), int(meta["action_dim"]), cfg.droq)
    actor.load_state_dict(actor_sd)
    low, high = np.array(json.loads(meta["action_low"])), np.array(json.loads(meta["action_high"]))
    return route_for(cfg).loaded(Specialist(cfg, actor, low, high), cfg.env)
