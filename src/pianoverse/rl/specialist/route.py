"""How a specialist's learner meets its env, chosen once from the config: plain DroQ, or a residual on a prior.

The trainer, the loader and every study that rebuilds a run's start ask the route, never ``cfg.residual``:

* ``wrap_env``: the env the learner acts in (a residual's wraps the prior around the piano env);
* ``start``: the learner's first weights (a residual's deterministic policy starts as its prior, exactly);
* ``warmup_action``: what the warm-up steps play;
* ``loaded``: the policy a saved actor becomes (a residual's goes back on top of the prior its config names).

What a run saves is the same for both: the actor and critics in model.safetensors and the config (with its
``residual`` block) in config.json, from which :func:`route_for` rebuilds the route.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from pianoverse.rl.droq import DroQ
from pianoverse.rl.residual import (
    ResidualConfig,
    ResidualEnv,
    ResidualSpecialist,
    make_prior,
    zero_residual_start,
)

if TYPE_CHECKING:
    import gymnasium as gym

    from pianoverse.rl.specialist.config import SpecialistConfig


class PlainRoute:
    """RP1M's DroQ: the learner acts on the env directly, from robopianist-rl's init and a uniform warm-up."""

    name = "plain"

    def wrap_env(self, env: gym.Env, env_options: dict[str, Any]) -> gym.Env:
        return env

    def start(self, agent: DroQ) -> None:
        """The learner's first weights: the networks as DroQ initialises them."""

    def warmup_action(self, act_dim: int, rng: np.random.Generator) -> np.ndarray:
        """One warm-up action: uniform in [-1, 1] (a residual route: a uniform residual around the prior)."""
        return rng.uniform(-1.0, 1.0, act_dim).astype(np.float32)

    def loaded(self, specialist: Any, env_options: dict[str, Any]) -> Any:
        """The policy a loaded actor is: the actor itself."""
        return specialist


@dataclass(frozen=True)
class ResidualRoute(PlainRoute):
    """Residual DroQ (:mod:`pianoverse.rl.residual`): the learner's action is a correction of ``residual.prior``."""

    residual: ResidualConfig
    name = "residual"

    def wrap_env(self, env: gym.Env, env_options: dict[str, Any]) -> gym.Env:
        prior = make_prior(self.residual, int(np.prod(env.action_space.shape)), env, env_options)
        return ResidualEnv(env, prior, self.residual.scale, self.residual.penalty)

    def start(self, agent: DroQ) -> None:
        """Zero residual: the deterministic policy at step 0 plays the prior exactly."""
        zero_residual_start(agent)

    def warmup_action(self, act_dim: int, rng: np.random.Generator) -> np.ndarray:
        if self.residual.warmup == "prior":  # the executed action is then the prior's
            return np.zeros(act_dim, np.float32)
        return super().warmup_action(act_dim, rng)

    def loaded(self, specialist: Any, env_options: dict[str, Any]) -> ResidualSpecialist:
        """The loaded residual actor on top of the prior its config names (built for ``env_options``)."""
        prior = make_prior(self.residual, specialist.action_dim, env_options=env_options)
        return ResidualSpecialist(specialist, prior, self.residual.scale)


def route_for(cfg: SpecialistConfig) -> PlainRoute:
    """The route ``cfg`` trains: a residual block makes it residual DroQ."""
    return PlainRoute() if cfg.residual is None else ResidualRoute(cfg.residual)


def init_agent(cfg: SpecialistConfig, obs_dim: int, act_dim: int, route: PlainRoute | None = None) -> DroQ:
    """The learner a run starts from: torch seeded with ``cfg.seed``, then DroQ, then its route's start.

    The trainer and everything that rebuilds a run's untrained policy call this, so they start from the same
    weights (and leave torch's RNG where the trainer's first step finds it).
    """
    torch.manual_seed(cfg.seed)
    agent = DroQ(obs_dim, act_dim, cfg.droq)
    (route or route_for(cfg)).start(agent)
    return agent
