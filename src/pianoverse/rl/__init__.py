"""Per-song DroQ specialists (RoboPianist / RP1M): the algorithm, its replay buffer and the train loop.

    from pianoverse.rl import load_recipe, train, load_specialist
    cfg = load_recipe("recipes/specialist_droq.yaml", song="robopianist/CMajorScaleTwoHands", steps=100_000)
    train(cfg, "runs/cmajor")                      # resumable: train(cfg, "runs/cmajor", resume=True)
    sp = load_specialist("runs/cmajor")            # sp.act(obs) -> (39,) action, mean of the policy

Modules: ``droq`` (networks, losses, update: one readable file), ``replay`` (numpy buffer, implicit next obs),
``residual`` (residual DroQ on a prior policy), ``specialist/`` (config, route, envs, the loop, evaluation,
checkpoints, loading, train-many). Torch loads with this package.
"""

from pianoverse.rl.droq import DroQ, DroQConfig
from pianoverse.rl.replay import ReplayBuffer
from pianoverse.rl.specialist import (
    ConfigError,
    Specialist,
    SpecialistConfig,
    config_from_dict,
    evaluate,
    load_recipe,
    load_specialist,
    train,
    train_many,
)

__all__ = [
    "ConfigError",
    "DroQ",
    "DroQConfig",
    "ReplayBuffer",
    "Specialist",
    "SpecialistConfig",
    "config_from_dict",
    "evaluate",
    "load_recipe",
    "load_specialist",
    "train",
    "train_many",
]
