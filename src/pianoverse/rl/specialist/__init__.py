"""One DroQ specialist per song: the recipe, the envs, the route, the training loop, evaluation, files, fan-out.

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

Modules, by job: ``config`` (SpecialistConfig, recipes), ``route`` (plain DroQ or a residual on a prior, and
``init_agent``), ``envs`` (the envs a run plays), ``evaluation`` (the protocol a curve is scored by, the offset
grid), ``checkpoint`` (the run directory's files), ``trainer`` (the loop), ``loading`` (a trained specialist),
``fanout`` (many songs).
"""

from pianoverse.config import ConfigError
from pianoverse.rl.observation import OBS_KEYS, flatten_obs, obs_dim_of
from pianoverse.rl.specialist.checkpoint import (
    BEST_DIR,
    CHECKPOINT_DIR,
    CONFIG_FILE,
    FINISHED,
    LATEST,
    METRICS_FILE,
    MODEL_FILE,
    STOPPED,
    best_evaluation,
    is_finished,
    latest_checkpoint,
    run_status,
    save_model,
)
from pianoverse.rl.specialist.config import (
    EVAL_INTERVAL,
    RP1M_STEPS,
    SpecialistConfig,
    config_from_dict,
    load_recipe,
)
from pianoverse.rl.specialist.envs import ActionScaler, episode_seed, make_env, offset_env
from pianoverse.rl.specialist.evaluation import (
    EVAL_SEED_OFFSET,
    Evaluator,
    agent_policy,
    best_score,
    evaluate,
    evaluate_offsets,
    evaluate_on_offsets,
    evaluate_start,
    key_metrics,
    summarise,
)
from pianoverse.rl.specialist.fanout import MANIFEST, song_dirname, train_many, train_song_task
from pianoverse.rl.specialist.loading import NotASpecialist, Specialist, load_specialist
from pianoverse.rl.specialist.route import PlainRoute, ResidualRoute, init_agent, route_for
from pianoverse.rl.specialist.trainer import RunExists, TrainResult, train

__all__ = [
    "BEST_DIR",
    "CHECKPOINT_DIR",
    "CONFIG_FILE",
    "EVAL_INTERVAL",
    "EVAL_SEED_OFFSET",
    "FINISHED",
    "LATEST",
    "MANIFEST",
    "METRICS_FILE",
    "MODEL_FILE",
    "OBS_KEYS",
    "RP1M_STEPS",
    "STOPPED",
    "ActionScaler",
    "ConfigError",
    "Evaluator",
    "NotASpecialist",
    "PlainRoute",
    "ResidualRoute",
    "RunExists",
    "Specialist",
    "SpecialistConfig",
    "TrainResult",
    "agent_policy",
    "best_evaluation",
    "best_score",
    "config_from_dict",
    "episode_seed",
    "evaluate",
    "evaluate_offsets",
    "evaluate_on_offsets",
    "evaluate_start",
    "flatten_obs",
    "init_agent",
    "is_finished",
    "key_metrics",
    "latest_checkpoint",
    "load_recipe",
    "load_specialist",
    "make_env",
    "obs_dim_of",
    "offset_env",
    "route_for",
    "run_status",
    "save_model",
    "song_dirname",
    "summarise",
    "train",
    "train_many",
    "train_song_task",
]
