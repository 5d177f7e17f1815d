"""Residual DroQ: the executed action is ``clip(prior_action + scale * residual)``.

A prior policy that already plays (the OT-guided IK controller, ``pianoverse.control.ik``) does most of the work
and DroQ learns a small correction. Nothing in the learner changes: :class:`ResidualEnv` wraps the env so that

* the *action* DroQ chooses is the residual, in [-1, 1] (its tanh-squashed Gaussian), so every action the env
  executes lies within ``scale`` of the prior's, exploration and warm-up included (warm-up draws uniform
  *residuals*, not uniform actions);
* the *observation* DroQ sees is the env's plus the prior's action (key ``prior_action``, flattened last);
* the actor's mean layer starts at zero (:func:`zero_residual_start`), so tanh(mean) = 0 and the deterministic
  policy at step 0 *is* the prior, exactly.

The trainer meets all of this through one object, ``pianoverse.rl.specialist.route.ResidualRoute``.
The prior is named in the run's config (``residual.prior``, ``residual.prior_options``) and rebuilt from it
when a specialist is loaded (:class:`ResidualSpecialist`), so a pushed residual specialist needs no extra files.
A prior is any object with ``reset(seed)`` and ``act(obs) -> action`` on the env's raw observation; it may keep
state between steps (the IK controller remembers held keys), so it is called once per observation.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from pianoverse.errors import InputError
from pianoverse.rl.observation import flatten_obs

if TYPE_CHECKING:
    from pianoverse.rl.droq import DroQ

PRIOR_KEY = "prior_action"  # observation key of the prior's action (sorts after the piano env's two keys)
BOX_KEY = "observation"  # key of a Box observation once the prior's action is added beside it
# The residual's bound in the env's normalised action units: a tenth of each actuator's half range, about
# 0.08 rad of a finger joint, enough to deepen or lift a press of the ~10 mm key travel.
DEFAULT_SCALE = 0.1
WARMUPS = ("uniform", "prior")  # what a residual run's warm-up steps play (ResidualConfig.warmup)
# Options kept for experiments, off by default; none of them is what the recipes train with.
EXPERIMENTAL = {
    "warmup": '"prior": the warm-up plays the prior itself (residual 0), DAWN\'s data-anchored warm-up [DAWN]',
    "penalty": "each reward loses penalty x the residual's mean square (in units of scale)",
}


class Prior(Protocol):
    """What a residual needs from its prior (the rollout loop's PolicyAdapter has the same shape)."""

    def reset(self, seed: int) -> None: ...

    def act(self, obs: Any) -> np.ndarray: ...


@dataclass
class ResidualConfig:
    """The ``residual`` block of a specialist recipe; absent = a plain DroQ specialist. :data:`EXPERIMENTAL`
    lists the options kept for experiments."""

    prior: str = "ik"  # a name of PRIORS, or "package.module:factory"
    scale: float = DEFAULT_SCALE
    prior_options: dict[str, Any] = field(default_factory=dict)  # keyword arguments of the prior's factory
    # What the warm-up steps play: "uniform" residuals (DroQ's uniform warm-up, within ``scale`` of the prior) or
    # the "prior" itself (residual 0): then the critic first learns the value of the behaviour it is to correct.
    warmup: str = "uniform"
    # Each step's reward loses ``penalty`` x the mean square of the residual (in units of ``scale``), so a
    # correction must earn what it costs. 0 = none: only the critic keeps the residual near zero.
    penalty: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.prior, str) or (self.prior not in PRIORS and ":" not in self.prior):
            raise InputError(
                f"residual.prior must be one of {sorted(PRIORS)} or 'module:factory', got {self.prior!r}"
            )
        if isinstance(self.scale, bool) or not isinstance(self.scale, int | float) or not 0 < self.scale <= 2:
            raise InputError(f"residual.scale must be a number in (0, 2], got {self.scale!r}")
        self.scale = float(self.scale)
        if not isinstance(self.prior_options, dict):
            raise InputError("residual.prior_options must be a mapping")
        if isinstance(self.penalty, bool) or not isinstance(self.penalty, int | float) or self.penalty < 0:
            raise InputError(f"residual.penalty must be a number >= 0, got {self.penalty!r}")
        self.penalty = float(self.penalty)
        if self.warmup not in WARMUPS:
            raise InputError(f"residual.warmup must be one of {list(WARMUPS)}, got {self.warmup!r}")


# --- priors -------------------------------------------------------------------------------------------------


class ZeroPrior:
    """Action 0 (the hands' neutral pose): the prior that makes residual DroQ plain DroQ with a zero start."""

    def __init__(self, action_dim: int) -> None:
        self.action_dim = action_dim

    def reset(self, seed: int) -> None:
        pass

    def act(self, obs: Any) -> np.ndarray:
        return np.zeros(self.action_dim, dtype=np.float32)


def _zero(action_dim: int, env: gym.Env | None, env_options: dict[str, Any], **options: Any) -> Prior:
    if options:
        raise InputError(f"the zero prior takes no prior_options, got {sorted(options)}")
    return ZeroPrior(action_dim)


def _ik(action_dim: int, env: gym.Env | None, env_options: dict[str, Any], **options: Any) -> Prior:
    """The OT-guided IK controller; ``prior_options`` are its IKConfig fields."""
    from pianoverse.control.ik import IKController

    if env is not None:  # reuse the env's scene instead of compiling a second one
        return IKController.from_env(env, options)
    return IKController(env_options, options)


# A prior factory: (action_dim, env or None, the run's env options, **prior_options) -> Prior.
PRIORS: dict[str, Callable[..., Prior]] = {"zero": _zero, "ik": _ik}


def make_prior(
    cfg: ResidualConfig,
    action_dim: int,
    env: gym.Env | None = None,
    env_options: dict[str, Any] | None = None,
) -> Prior:
    """The prior ``cfg`` names, for an env (training) or for the env options a checkpoint records (loading)."""
    if cfg.prior in PRIORS:
        factory = PRIORS[cfg.prior]
    elif ":" in cfg.prior:
        module, _, attr = cfg.prior.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as e:
            raise InputError(f"residual.prior {cfg.prior!r}: cannot import it ({e})") from None
    else:
        raise InputError(
            f"residual.prior {cfg.prior!r}: unknown; use one of {sorted(PRIORS)} or 'module:factory'"
        )
    return factory(action_dim, env, dict(env_options or {}), **cfg.prior_options)


# --- the env the residual learner sees ----------------------------------------------------------------------


def compose(prior_action: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """The executed action: ``clip(prior + scale * residual, -1, 1)``; it stays within ``scale`` of the prior."""
    out = np.asarray(prior_action, np.float32) + np.float32(scale) * np.clip(residual, -1.0, 1.0)
    return np.clip(out, -1.0, 1.0).astype(np.float32)


def with_prior(obs: Any, prior_action: np.ndarray) -> dict[str, np.ndarray]:
    """The residual learner's observation: the env's (a Dict, or a Box under ``observation``) + the prior's action."""
    base = dict(obs) if isinstance(obs, dict) else {BOX_KEY: obs}
    base[PRIOR_KEY] = np.asarray(prior_action, np.float32)
    return base


def _check_action_space(space: gym.Space, where: str) -> None:
    if not (isinstance(space, spaces.Box) and np.all(space.low == -1.0) and np.all(space.high == 1.0)):
        raise InputError(
            f"{where}: a residual needs an action space Box(-1, 1) (the piano env's), got {space}"
        )


class ResidualEnv(gym.Wrapper):
    """Steps the inner env with ``compose(prior(obs), residual)``; observations carry the prior's action.

    ``info`` gets ``prior_action`` and ``executed_action`` of the step, for diagnostics and tests. ``penalty``
    (:attr:`ResidualConfig.penalty`) is taken from each reward, times the mean square of the residual.
    """

    def __init__(self, env: gym.Env, prior: Prior, scale: float, penalty: float = 0.0) -> None:
        super().__init__(env)
        _check_action_space(env.action_space, f"residual on {env.spec.id if env.spec else env}")
        self.prior, self.scale, self.penalty = prior, float(scale), float(penalty)
        shape = env.action_space.shape
        self.action_space = spaces.Box(-1.0, 1.0, shape, np.float32)
        inner = (
            dict(env.observation_space.spaces)
            if isinstance(env.observation_space, spaces.Dict)
            else {BOX_KEY: env.observation_space}
        )
        self.observation_space = spaces.Dict({**inner, PRIOR_KEY: spaces.Box(-1.0, 1.0, shape, np.float32)})
        self._prior_action = np.zeros(shape, np.float32)

    def _observe(self, obs: Any) -> dict[str, np.ndarray]:
        self._prior_action = np.asarray(self.prior.act(obs), np.float32).reshape(self.action_space.shape)
        return with_prior(obs, self._prior_action)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.prior.reset(0 if seed is None else seed)
        return self._observe(obs), info

    def step(self, action: np.ndarray):
        executed = compose(self._prior_action, action, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(executed)
        if self.penalty:
            reward = float(reward) - self.penalty * float(np.mean(np.square(np.clip(action, -1.0, 1.0))))
        info = {**info, PRIOR_KEY: self._prior_action, "executed_action": executed}
        return self._observe(obs), reward, terminated, truncated, info


def zero_residual_start(agent: DroQ) -> None:
    """Zero the DroQ ``agent``'s actor mean layer (its bias is already 0): tanh(mean) = 0, so step 0 acts as the
    prior; its averaged actor (``droq.policy_average_rate``), if any, starts there too."""
    with torch.no_grad():
        agent.actor.mean.weight.zero_()
        agent.actor.mean.bias.zero_()
    agent.sync_average()


# --- a trained residual specialist --------------------------------------------------------------------------


class ResidualSpecialist:
    """Prior + trained residual: ``act(obs)`` on the env's raw observation returns the executed action.

    ``residual`` is the plain :class:`pianoverse.rl.specialist.Specialist` of the residual actor (its input is
    the env observation plus the prior's action). The prior is called once per distinct observation, so a
    caller that asks for a sample and a label of the same state (the dataset builder) does not step a stateful
    prior twice. Call ``reset(seed)`` at every episode start.
    """

    def __init__(self, residual: Any, prior: Prior, scale: float) -> None:
        self.residual, self.prior, self.scale = residual, prior, float(scale)
        self.config = residual.config
        self.obs_dim = residual.obs_dim - residual.action_dim  # what the env gives
        self.action_dim = residual.action_dim
        self._cache: tuple[bytes, np.ndarray] | None = None

    def reset(self, seed: int = 0) -> None:
        self.prior.reset(seed)
        self._cache = None

    def prior_action(self, obs: Any) -> np.ndarray:
        key = flatten_obs(obs).tobytes()
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, np.asarray(self.prior.act(obs), np.float32).reshape(self.action_dim))
        return self._cache[1]

    def act(self, obs: Any, deterministic: bool = True, rng: np.random.Generator | None = None) -> np.ndarray:
        """One observation -> one action (the prior has per-episode state, so batches are refused)."""
        if flatten_obs(obs).ndim != 1:
            raise ValueError(
                "a residual specialist acts on one observation at a time (its prior keeps state)"
            )
        pa = self.prior_action(obs)
        residual = self.residual.act(with_prior(obs, pa), deterministic=deterministic, rng=rng)
        return compose(pa, residual, self.scale)
