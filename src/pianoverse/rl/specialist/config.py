"""The specialist recipe: one :class:`SpecialistConfig`, read from a recipe YAML, a run's config.json or CLI flags.

Every problem raises :class:`pianoverse.config.ConfigError` naming the file (or flag) and the field.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pianoverse.config import ConfigError, apply_overrides, from_dict, parse_overrides, read_mapping
from pianoverse.env.factory import ENV_ID
from pianoverse.rl.droq import DroQConfig
from pianoverse.rl.residual import ResidualConfig

RP1M_STEPS = 8_000_000  # [RP1M-paper Table 4]
EVAL_INTERVAL = 10_000  # [RP-paper Table 3: eval every 10k steps, 1 episode, mean action]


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
    # Env options that differ in the evaluation env, over `env`. The env is deterministic but chaotic, so one
    # episode is one sample of a policy's score: e.g. {randomize_hand_positions: true} with eval_episodes 5
    # averages over robopianist's own starting offsets. {} = the papers' protocol: one deterministic episode.
    eval_env: dict[str, Any] = field(default_factory=dict)
    # N > 0: each evaluation is the mean over N fixed hand offsets evenly over robopianist's +-5 cm (one
    # deterministic episode each, EnvOptions.hand_offset) instead of `eval_episodes` seeds, so every run and
    # checkpoint is scored on the same starts (pianoverse.rl.specialist.evaluation). 0 = off.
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
    # best/: also keep the weights of the best evaluation. F1 moves from one evaluation of a run to the next, so
    # the final weights are often not the best a run reached; a dataset's expert can use best/ instead.
    keep_best: bool = True

    def env_options(self, evaluation: bool = False) -> dict[str, Any]:
        """The env's options (``env``), with ``eval_env`` over them for the evaluation env."""
        return {**self.env, **self.eval_env} if evaluation else dict(self.env)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["droq"]["hidden_dims"] = list(self.droq.hidden_dims)
        return d


def config_from_dict(data: dict[str, Any], source: str = "config") -> SpecialistConfig:
    """Build a config from a (nested) mapping; unknown or mistyped fields raise ConfigError naming ``source``."""
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}: expected a mapping of SpecialistConfig fields, got {type(data).__name__}"
        )
    cfg = from_dict(SpecialistConfig, data, source, error=ConfigError)
    _check(cfg, source)
    return cfg


def _check(cfg: SpecialistConfig, source: str) -> None:
    """What the field types cannot say: ranges, and option sets checked now rather than at the first evaluation."""
    if cfg.steps < 1 or cfg.eval_interval < 1 or cfg.checkpoint_interval < 1:
        raise ConfigError(f"{source}: steps, eval_interval and checkpoint_interval must be >= 1")
    if cfg.env_id == ENV_ID:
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
